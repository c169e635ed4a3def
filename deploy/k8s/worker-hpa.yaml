# Optional: scale the workers on CPU between 1 and 32 replicas. Not in the
# default kustomization; apply it with `kubectl apply -f` after the
# Deployment, and see the note at the top of worker-deployment.yaml about
# its `replicas` field. Needs the cluster's metrics server.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: seeker-worker
  labels:
    app.kubernetes.io/name: seeker-worker
    app.kubernetes.io/part-of: seeker
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: seeker-worker
  minReplicas: 1
  maxReplicas: 32
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 80
  behavior:
    # Scale down slowly: each removed worker abandons its lease to expiry.
    scaleDown:
      stabilizationWindowSeconds: 600
      policies:
        - type: Pods
          value: 2
          periodSeconds: 120
