# The streaming server with TLS on both ports, access tokens required, and /metrics on a
# plain port of its own for the scraper (probes use it too: /healthz is there). Replicas are
# interchangeable: a client that loses one resumes its cut on another through the Service.
# On SIGTERM a replica closes its listeners (readiness fails), says Bye to every session and
# exits; preStop first waits for the endpoints to drop it.
# Needs: a PersistentVolumeClaim `cas-models` holding NAME.cas archives, a kubernetes.io/tls
# Secret `cas-tls` (tls.crt, tls.key: a leaf certificate for the Service's public name) and a
# Secret `cas-token-key` with `token.key` (32 random bytes; `cas-server token --key` mints
# tokens with the same file).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: cas-server
spec:
  replicas: 2
  selector:
    matchLabels: { app: cas-server }
  template:
    metadata:
      labels: { app: cas-server }
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9090"
        prometheus.io/path: /metrics
    spec:
      terminationGracePeriodSeconds: 30
      containers:
        - name: cas-server
          image: cas-server:latest
          args:
            - --tls-cert=/tls/tls.crt
            - --tls-key=/tls/tls.key
            - --token-key=/secrets/token.key
            - --metrics-http=0.0.0.0:9090
          ports:
            - { name: tls, containerPort: 7878 }
            - { name: https, containerPort: 8080 }
            - { name: metrics, containerPort: 9090 }
          readinessProbe:
            httpGet: { path: /healthz, port: metrics }
          livenessProbe:
            httpGet: { path: /healthz, port: metrics }
          lifecycle:
            preStop:
              exec: { command: ["sleep", "5"] }
          volumeMounts:
            - { name: models, mountPath: /models, readOnly: true }
            - { name: tls, mountPath: /tls, readOnly: true }
            - { name: token-key, mountPath: /secrets, readOnly: true }
          resources:
            requests: { cpu: "500m", memory: "512Mi" }
            limits: { memory: "4Gi" }
      volumes:
        - name: models
          persistentVolumeClaim: { claimName: cas-models }
        - name: tls
          secret: { secretName: cas-tls }
        - name: token-key
          secret: { secretName: cas-token-key }
---
apiVersion: v1
kind: Service
metadata:
  name: cas-server
spec:
  # The raw transport (tls://) needs a TCP load balancer; the page and wss:// also come in
  # through the Ingress.
  type: LoadBalancer
  selector: { app: cas-server }
  ports:
    - { name: tls, port: 7878, targetPort: tls }
    - { name: https, port: 8080, targetPort: https }
