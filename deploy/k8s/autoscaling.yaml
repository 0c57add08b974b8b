# Scale the plan/render workers on the length of their Redis queues (Celery keeps a queue as a Redis list
# named after it). Needs KEDA (keda.sh); without it, use `kubectl scale deployment depthgrasp-worker`.
apiVersion: keda.sh/v1alpha1
kind: ScaledObject
metadata:
  name: depthgrasp-worker
  labels: {app.kubernetes.io/name: depthgrasp, app.kubernetes.io/component: worker}
spec:
  scaleTargetRef: {name: depthgrasp-worker}
  minReplicaCount: 1
  maxReplicaCount: 32
  cooldownPeriod: 300
  triggers:
    - type: redis
      metadata: {address: "redis:6379", listName: generate, listLength: "8", databaseIndex: "0"}
    - type: redis
      metadata: {address: "redis:6379", listName: plan, listLength: "8", databaseIndex: "0"}
