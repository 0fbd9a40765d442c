# Scale on CPU (refinement is the server's CPU work), never below two replicas, and keep one
# up through voluntary disruptions (node drains, upgrades).
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: cas-server
spec:
  scaleTargetRef: { apiVersion: apps/v1, kind: Deployment, name: cas-server }
  minReplicas: 2
  maxReplicas: 8
  metrics:
    - type: Resource
      resource:
        name: cpu
        target: { type: Utilization, averageUtilization: 70 }
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: cas-server
spec:
  minAvailable: 1
  selector:
    matchLabels: { app: cas-server }
