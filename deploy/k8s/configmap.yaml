# Settings shared by the API and the workers (names: shared/generation/settings.py, services/api/settings.py,
# shared/store/location.py). Redis and the S3 store are external services here.
apiVersion: v1
kind: ConfigMap
metadata:
  name: depthgrasp
  labels: {app.kubernetes.io/name: depthgrasp}
data:
  DEPTHGRASP_HOME: /data/depthgrasp
  DEPTHGRASP_BROKER_URL: redis://redis:6379/0
  DEPTHGRASP_STORE_ROOT: s3://depthgrasp/stores
  DEPTHGRASP_S3_ENDPOINT: http://s3:8333
  DEPTHGRASP_STALE_AFTER_S: "600"
  DEPTHGRASP_LONGEST_TASK_S: "14400"
  DEPTHGRASP_API_BROKER_URL: redis://redis:6379/0
