# Replace the values (or create it with: kubectl create secret generic depthgrasp --from-literal=...).
apiVersion: v1
kind: Secret
metadata:
  name: depthgrasp
  labels: {app.kubernetes.io/name: depthgrasp}
type: Opaque
stringData:
  DEPTHGRASP_API_KEY: change-me
  DEPTHGRASP_S3_KEY: change-me
  DEPTHGRASP_S3_SECRET: change-me
