# Plan/render workers (scaled on queue length by autoscaling.yaml) and one training worker.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: depthgrasp-worker
  labels: {app.kubernetes.io/name: depthgrasp, app.kubernetes.io/component: worker}
spec:
  replicas: 2
  selector:
    matchLabels: {app.kubernetes.io/name: depthgrasp, app.kubernetes.io/component: worker}
  template:
    metadata:
      labels: {app.kubernetes.io/name: depthgrasp, app.kubernetes.io/component: worker}
    spec:
      securityContext: {runAsNonRoot: true, runAsUser: 10001, fsGroup: 10001}
      terminationGracePeriodSeconds: 120  # a warm shutdown finishes the shard in hand
      containers:
        - name: worker
          image: depthgrasp:0.1.0
          command: ["depthgrasp", "worker", "--queues", "plan,render", "--concurrency", "2", "--name", "dg@%h"]
          envFrom:
            - configMapRef: {name: depthgrasp}
            - secretRef: {name: depthgrasp}
          livenessProbe:
            exec:
              command: ["sh", "-c", "celery -A workers.celery_app inspect ping -d dg@$HOSTNAME --timeout 10"]
            periodSeconds: 60
            timeoutSeconds: 20
          resources:
            requests: {cpu: "2", memory: 2Gi}
            limits: {memory: 4Gi}
          volumeMounts: [{name: home, mountPath: /data/depthgrasp}]
      volumes: [{name: home, emptyDir: {}}]
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: depthgrasp-trainer
  labels: {app.kubernetes.io/name: depthgrasp, app.kubernetes.io/component: trainer}
spec:
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: depthgrasp, app.kubernetes.io/component: trainer}
  template:
    metadata:
      labels: {app.kubernetes.io/name: depthgrasp, app.kubernetes.io/component: trainer}
    spec:
      securityContext: {runAsNonRoot: true, runAsUser: 10001, fsGroup: 10001}
      containers:
        - name: trainer
          image: depthgrasp:0.1.0
          command: ["depthgrasp", "worker", "--queues", "train", "--concurrency", "1", "--name", "train@%h"]
          envFrom:
            - configMapRef: {name: depthgrasp}
            - secretRef: {name: depthgrasp}
          resources:
            requests: {cpu: "4", memory: 8Gi}
          volumeMounts: [{name: home, mountPath: /data/depthgrasp}]
      volumes: [{name: home, emptyDir: {}}]
