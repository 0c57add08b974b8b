# Local stack: API, Redis broker, generation/planning workers and a training worker.
# Scale generation horizontally with:  docker compose up --scale worker=4
# (or start `celery -A workers.celery_app worker -Q generate,plan` on more machines pointing at the same broker).
services:
  redis:
    image: redis:7
    command: ["redis-server", "--save", "", "--appendonly", "no"]
    ports: ["6379:6379"]

  s3:
    image: chrislusf/seaweedfs:latest
    command: ["server", "-dir=/data", "-s3", "-s3.port=8333", "-ip.bind=0.0.0.0"]
    ports: ["8333:8333"]
    volumes: ["s3data:/data"]

  api:
    build: { context: ., dockerfile: deploy/Dockerfile }
    command: ["depthgrasp", "serve", "--host", "0.0.0.0", "--port", "8000"]
    environment:
      DEPTHGRASP_HOME: /data/depthgrasp
      DEPTHGRASP_API_BROKER_URL: redis://redis:6379/0
    ports: ["8000:8000"]
    volumes: ["home:/data/depthgrasp"]
    # the API reads DEPTHGRASP_API_* (readiness checks the broker when set); POST /grasp never needs it
    depends_on: [redis]

  worker:
    build: { context: ., dockerfile: deploy/Dockerfile }
    environment: &env
      DEPTHGRASP_HOME: /data/depthgrasp
      DEPTHGRASP_BROKER_URL: redis://redis:6379/0
      DEPTHGRASP_RESULT_BACKEND: redis://redis:6379/1
      DEPTHGRASP_S3_ENDPOINT: http://s3:8333
    command: ["celery", "-A", "workers.celery_app", "worker", "-Q", "generate,plan",
              "--concurrency", "2", "--prefetch-multiplier", "1", "--loglevel", "INFO"]
    volumes: ["home:/data/depthgrasp"]
    depends_on: [redis]

  trainer:
    build: { context: ., dockerfile: deploy/Dockerfile }
    command: ["celery", "-A", "workers.celery_app", "worker", "-Q", "train", "--pool", "solo", "--loglevel", "INFO"]
    environment: *env
    volumes: ["home:/data/depthgrasp"]
    depends_on: [redis]

volumes:
  home: {}
  s3data: {}
