apiVersion: apps/v1
kind: Deployment
metadata:
  name: depthgrasp-api
  labels: {app.kubernetes.io/name: depthgrasp, app.kubernetes.io/component: api}
spec:
  replicas: 1  # one coordinator loop per API replica is safe (resends are idempotent) but one is enough
  selector:
    matchLabels: {app.kubernetes.io/name: depthgrasp, app.kubernetes.io/component: api}
  template:
    metadata:
      labels: {app.kubernetes.io/name: depthgrasp, app.kubernetes.io/component: api}
    spec:
      securityContext: {runAsNonRoot: true, runAsUser: 10001, fsGroup: 10001}
      containers:
        - name: api
          image: depthgrasp:0.1.0
          command: ["depthgrasp", "serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "0"]
          ports: [{name: http, containerPort: 8000}]
          envFrom:
            - configMapRef: {name: depthgrasp}
            - secretRef: {name: depthgrasp}
          readinessProbe:
            httpGet: {path: /readyz, port: http}
            periodSeconds: 10
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 20
          resources:
            requests: {cpu: 500m, memory: 1Gi}
            limits: {memory: 4Gi}
          volumeMounts: [{name: home, mountPath: /data/depthgrasp}]
      volumes: [{name: home, emptyDir: {}}]
---
apiVersion: v1
kind: Service
metadata:
  name: depthgrasp-api
  labels: {app.kubernetes.io/name: depthgrasp, app.kubernetes.io/component: api}
spec:
  selector: {app.kubernetes.io/name: depthgrasp, app.kubernetes.io/component: api}
  ports: [{name: http, port: 80, targetPort: http}]
