# An example overlay: copy this directory for a real deployment, then
#  - set `namespace`, the image (`images`) and the worker counts below;
#  - write the tokens into tokens.env beside it (git-ignored; never commit it) and point the
#    secretGenerator at it instead of tokens.env.example, whose empty values make both
#    services refuse to start beyond loopback (fail closed). Three tokens:
#      printf 'PCO_TOKEN=%s\nPCO_REGISTER_TOKEN=%s\nPCO_WORKER_TOKEN=%s\n' "$(openssl rand -hex 32)" "$(openssl rand -hex 32)" "$(openssl rand -hex 32)" > tokens.env
#   kubectl apply -k deploy/k8s/overlays/<yours>
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: pco-example
resources:
  - namespace.yaml
  - ../../base
images:
  - name: pco-optimizer
    newName: registry.example.com/pco-optimizer
    newTag: "0.1.0"
# Starting worker count; the HorizontalPodAutoscaler then moves it between its bounds
# (patched below). Keep it equal to minReplicas, or each `kubectl apply` resets the count.
replicas:
  - name: pco-worker
    count: 4
patches:
  - target:
      kind: HorizontalPodAutoscaler
      name: pco-worker
    patch: |-
      - op: replace
        path: /spec/minReplicas
        value: 4
      - op: replace
        path: /spec/maxReplicas
        value: 16
# The `pco-tokens` Secret read by both workloads (keys PCO_TOKEN, PCO_REGISTER_TOKEN,
# PCO_WORKER_TOKEN): the coordinator takes all three, the workers only PCO_REGISTER_TOKEN
# and PCO_WORKER_TOKEN (never PCO_TOKEN, the users' token). Kustomize appends a content
# hash to its name and rewrites the references, so a token change rolls both workloads.
secretGenerator:
  - name: pco-tokens
    type: Opaque
    envs:
      - tokens.env.example
