# The LING fleet on Kubernetes: kubectl apply -k deploy/k8s/base (or kustomize build | kubectl apply -f -).
# Overlays set the image registry and tags (images:), replicas and resources; see deploy/README.md.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: ling
labels:
  - pairs:
      app.kubernetes.io/part-of: ling
resources:
  - namespace.yaml
  - zenohd.yaml
  - redis.yaml
  - translator.yaml
  - knowledge.yaml
  - learner.yaml
  - robot-adapter.yaml
configMapGenerator:
  # Every LING service joins the bus through the router, in client mode.
  - name: ling-bus
    literals:
      - LING_ZENOH_MODE=client
      - LING_ZENOH_CONNECT=tcp/zenohd:7447
  # Fleet-wide settings that only some services read (LING_FLEET: the learner's).
  - name: ling-fleet
    literals:
      - LING_FLEET=home
  # The same router configuration as deploy/zenoh/router.json5 (kustomize reads nothing
  # outside this folder; tests/unit/test_deploy.py keeps the copies equal).
  - name: zenohd-config
    files:
      - router.json5
images:
  - name: ling/translator
    newTag: dev
  - name: ling/knowledge
    newTag: dev
  - name: ling/learner
    newTag: dev
  - name: ling/robot-adapter
    newTag: dev
