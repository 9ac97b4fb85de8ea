# More workers while they are busy. A worker's CPU use is the share of its slots in use, so
# the target is the share of busy slots. It needs the cluster's metrics-server. Scaling
# down terminates pods gracefully (in-flight evaluations finish or are retried elsewhere),
# slowly, so that a search between two evaluations does not lose its workers.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: pco-worker
  labels:
    app.kubernetes.io/name: pco
    app.kubernetes.io/component: worker
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: pco-worker
  minReplicas: 2
  maxReplicas: 8
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 600
      policies:
        - type: Pods
          value: 1
          periodSeconds: 120
