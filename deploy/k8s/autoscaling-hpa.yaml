# Alternative to autoscaling.yaml where KEDA is not installed (use one of the two): scale on CPU, which the
# render workers keep busy while their queue is not empty.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: depthgrasp-worker
  labels: {app.kubernetes.io/name: depthgrasp, app.kubernetes.io/component: worker}
spec:
  scaleTargetRef: {apiVersion: apps/v1, kind: Deployment, name: depthgrasp-worker}
  minReplicas: 1
  maxReplicas: 32
  metrics:
    - type: Resource
      resource: {name: cpu, target: {type: Utilization, averageUtilization: 70}}
  behavior:
    scaleDown: {stabilizationWindowSeconds: 300}
