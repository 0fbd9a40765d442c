# The page and its WebSocket through an ingress-nginx controller. The backend speaks TLS
# itself; streams are long-lived, so the proxy timeouts are an hour, not a minute.
apiVersion: networking.k8s.io/v1
kind: Ingress
metadata:
  name: cas-server
  annotations:
    nginx.ingress.kubernetes.io/backend-protocol: HTTPS
    nginx.ingress.kubernetes.io/proxy-read-timeout: "3600"
    nginx.ingress.kubernetes.io/proxy-send-timeout: "3600"
    nginx.ingress.kubernetes.io/proxy-body-size: 8m
spec:
  ingressClassName: nginx
  tls:
    - hosts: [viewer.example.org]
      secretName: cas-tls
  rules:
    - host: viewer.example.org
      http:
        paths:
          - path: /
            pathType: Prefix
            backend:
              service:
                name: cas-server
                port: { name: https }
