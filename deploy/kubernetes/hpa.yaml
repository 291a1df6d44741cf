# CPU-based: a replica solves GNPN_SOLVE_CONCURRENCY requests at once, one per CPU, so CPU use
# tracks load until requests queue (and beyond the queue, 503 overloaded).
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: gnpn
  labels:
    app.kubernetes.io/name: gnpn
    app.kubernetes.io/component: api
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: gnpn
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 300
