apiVersion: apps/v1
kind: Deployment
metadata:
  name: cas-server
spec:
  replicas: 1
  selector:
    matchLabels: { app: cas-server }
  template:
    metadata:
      labels: { app: cas-server }
    spec:
      containers:
        - name: cas-server
          image: cas-server:latest
          ports:
            - { name: tcp, containerPort: 7878 }
            - { name: http, containerPort: 8080 }
          readinessProbe:
            httpGet: { path: /healthz, port: http }
          livenessProbe:
            httpGet: { path: /healthz, port: http }
          volumeMounts:
            - { name: models, mountPath: /models, readOnly: true }
          resources:
            requests: { cpu: "500m", memory: "512Mi" }
            limits: { memory: "4Gi" }
      volumes:
        - name: models
          persistentVolumeClaim: { claimName: cas-models }
---
apiVersion: v1
kind: Service
metadata:
  name: cas-server
spec:
  selector: { app: cas-server }
  ports:
    - { name: tcp, port: 7878, targetPort: tcp }
    - { name: http, port: 8080, targetPort: http }
