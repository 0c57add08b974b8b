# One image for the API, the generation workers and the training worker.
# It runs as the unprivileged user depthgrasp (uid/gid 10001), never as root; only /data/depthgrasp
# (DEPTHGRASP_HOME: catalogue, caches, models) is writable by it. The image publishes only the API port:
# Redis and the S3 store are reached on the compose / cluster network and never published on every
# interface (bind them to 127.0.0.1 on a host, or leave them unpublished).
FROM python:3.11-slim
RUN apt-get update && apt-get install -y --no-install-recommends build-essential && rm -rf /var/lib/apt/lists/*
RUN groupadd --system --gid 10001 depthgrasp \
    && useradd --system --uid 10001 --gid depthgrasp --home-dir /data/depthgrasp --no-create-home \
       --shell /usr/sbin/nologin depthgrasp
WORKDIR /app
COPY pyproject.toml constraints.txt README.md ./
COPY shared ./shared
COPY training ./training
COPY workers ./workers
COPY services ./services
RUN pip install --no-cache-dir --extra-index-url https://download.pytorch.org/whl/cpu -c constraints.txt .
ENV DEPTHGRASP_HOME=/data/depthgrasp HOME=/data/depthgrasp
RUN mkdir -p /data/depthgrasp && chown depthgrasp:depthgrasp /data/depthgrasp && chmod 0750 /data/depthgrasp
# numeric, so that Kubernetes' runAsNonRoot can check it
USER 10001:10001
EXPOSE 8000
CMD ["depthgrasp", "serve", "--host", "0.0.0.0", "--port", "8000"]
