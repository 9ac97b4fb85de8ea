# Namespace-less base: an overlay sets the namespace, the image, the replica counts and the
# `pco-tokens` Secret (keys PCO_TOKEN, PCO_REGISTER_TOKEN and PCO_WORKER_TOKEN; the
# coordinator reads all three, the workers only PCO_REGISTER_TOKEN and PCO_WORKER_TOKEN).
# See ../overlays/example.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - coordinator-service.yaml
  - coordinator-statefulset.yaml
  - worker-deployment.yaml
  - worker-hpa.yaml
