# The generation service on one host: Redis (append-only), SeaweedFS S3, the API, scalable plan/render workers
# and a training worker. Every setting is an environment variable of depthgrasp (shared/generation/settings.py,
# services/api/settings.py, shared/store/location.py).
#
#   export DEPTHGRASP_API_KEY=$(openssl rand -hex 24) S3_KEY=dg S3_SECRET=$(openssl rand -hex 24)
#   docker compose up -d --scale worker=8
#   depthgrasp datasets create --api http://127.0.0.1:8000 --objects train --samples-per-object 100 --follow
#
# Redis and S3 publish no host port (add one under `ports:` to reach them from outside).
x-depthgrasp: &depthgrasp
  build: { context: ., dockerfile: deploy/Dockerfile }
  image: depthgrasp:local
  volumes: ["home:/data/depthgrasp"]
  environment: &env
    DEPTHGRASP_HOME: /data/depthgrasp
    DEPTHGRASP_BROKER_URL: redis://redis:6379/0
    DEPTHGRASP_STORE_ROOT: s3://depthgrasp/stores
    DEPTHGRASP_S3_ENDPOINT: http://s3:8333
    DEPTHGRASP_S3_KEY: ${S3_KEY:?set S3_KEY}
    DEPTHGRASP_S3_SECRET: ${S3_SECRET:?set S3_SECRET}
    DEPTHGRASP_STALE_AFTER_S: "600"
    DEPTHGRASP_LONGEST_TASK_S: "14400"
  depends_on:
    redis: { condition: service_healthy }
    s3-bucket: { condition: service_completed_successfully }

services:
  redis:
    image: redis:7.4.1
    command: ["redis-server", "--appendonly", "yes", "--appendfsync", "everysec"]
    volumes: ["redis:/data"]
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 10

  s3:
    image: chrislusf/seaweedfs:3.80
    environment:
      S3_KEY: ${S3_KEY:?set S3_KEY}
      S3_SECRET: ${S3_SECRET:?set S3_SECRET}
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        printf '{"identities":[{"name":"depthgrasp","credentials":[{"accessKey":"%s","secretKey":"%s"}],
        "actions":["Admin","Read","Write","List","Tagging"]}]}' "$$S3_KEY" "$$S3_SECRET" > /data/s3-identities.json &&
        exec weed server -dir=/data -ip.bind=0.0.0.0 -s3 -s3.port=8333 -s3.config=/data/s3-identities.json
    volumes: ["s3data:/data"]
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:9333/cluster/status"]
      interval: 5s
      timeout: 3s
      retries: 20

  s3-bucket:  # one-shot: creates the bucket of DEPTHGRASP_STORE_ROOT, then exits 0
    <<: *depthgrasp
    command: ["python", "-c", "from shared.store.location import StoreLocation as S; l = S.parse('s3://depthgrasp/stores'); fs = l.filesystem(); fs.exists(l.bucket) or fs.mkdir(l.bucket)"]
    depends_on:
      s3: { condition: service_healthy }
    restart: on-failure

  api:
    <<: *depthgrasp
    command: ["depthgrasp", "serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "0"]
    environment:
      <<: *env
      DEPTHGRASP_API_KEY: ${DEPTHGRASP_API_KEY:?set DEPTHGRASP_API_KEY (the API refuses to serve beyond loopback without it)}
      DEPTHGRASP_API_BROKER_URL: redis://redis:6379/0
    ports: ["127.0.0.1:8000:8000"]
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request as u; u.urlopen('http://127.0.0.1:8000/healthz', timeout=3)"]
      interval: 10s
      timeout: 5s
      retries: 10

  worker:  # docker compose up --scale worker=8
    <<: *depthgrasp
    command: ["depthgrasp", "worker", "--queues", "plan,render", "--concurrency", "2", "--name", "dg@%h"]
    healthcheck:
      test: ["CMD-SHELL", "celery -A workers.celery_app inspect ping -d dg@$$HOSTNAME --timeout 5"]
      interval: 30s
      timeout: 15s
      retries: 5

  trainer:
    <<: *depthgrasp
    command: ["depthgrasp", "worker", "--queues", "train", "--concurrency", "1", "--name", "train@%h"]
    healthcheck:
      test: ["CMD-SHELL", "celery -A workers.celery_app inspect ping -d train@$$HOSTNAME --timeout 5"]
      interval: 30s
      timeout: 15s
      retries: 5

volumes:
  home: {}
  redis: {}
  s3data: {}
