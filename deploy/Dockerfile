# One image for the API (`depthgrasp serve`), the plan/render workers and the training worker
# (`depthgrasp worker --queues ...`). Runs as the unprivileged user `depthgrasp` (uid 10001; numeric USER
# so that runAsNonRoot can verify it without the image's passwd file).
FROM python:3.11-slim
RUN apt-get update && apt-get install -y --no-install-recommends build-essential && rm -rf /var/lib/apt/lists/* \
    && useradd --create-home --uid 10001 --user-group depthgrasp \
    && mkdir -p /data/depthgrasp && chown depthgrasp:depthgrasp /data/depthgrasp
WORKDIR /app
COPY pyproject.toml constraints.txt README.md ./
COPY shared ./shared
COPY training ./training
COPY workers ./workers
COPY services ./services
RUN pip install --no-cache-dir --extra-index-url https://download.pytorch.org/whl/cpu -c constraints.txt .
ENV DEPTHGRASP_HOME=/data/depthgrasp
USER 10001:10001
EXPOSE 8000
# without DEPTHGRASP_API_KEY, serve refuses to bind beyond loopback: set it (compose and k8s do)
CMD ["depthgrasp", "serve", "--host", "0.0.0.0", "--port", "8000"]
