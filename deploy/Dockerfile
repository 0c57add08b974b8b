# One image for the API, the generation workers and the training worker.
FROM python:3.11-slim
RUN apt-get update && apt-get install -y --no-install-recommends build-essential && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY pyproject.toml constraints.txt README.md ./
COPY shared ./shared
COPY training ./training
COPY workers ./workers
COPY services ./services
RUN pip install --no-cache-dir --extra-index-url https://download.pytorch.org/whl/cpu -c constraints.txt .
ENV DEPTHGRASP_HOME=/data/depthgrasp
EXPOSE 8000
CMD ["depthgrasp", "serve", "--host", "0.0.0.0", "--port", "8000"]
