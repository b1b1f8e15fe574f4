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
  - certificates.yaml
  - zenohd.yaml
  - redis.yaml
  - translator.yaml
  - knowledge.yaml
  - learner.yaml
  - robot-adapter.yaml
  - prometheus.yaml
configMapGenerator:
  # Every LING service joins the bus through the router, in client mode, over mutual TLS with
  # its own certificate: the Secret of its Certificate (certificates.yaml) at /etc/ling/tls.
  - name: ling-bus
    literals:
      - LING_ZENOH_MODE=client
      # the nearest router, then each by name: a service whose router dies joins another
      - LING_ZENOH_CONNECT=tls/zenohd:7447,tls/zenohd-0.zenohd-mesh:7447,tls/zenohd-1.zenohd-mesh:7447
      - LING_TLS_CA=/etc/ling/tls/ca.crt
      - LING_TLS_CERT=/etc/ling/tls/tls.crt
      - LING_TLS_KEY=/etc/ling/tls/tls.key
  # The gRPC services check trainers' tokens with the fleet's public key: the Secret
  # ling-token-key, made by hand from `ling certs init`'s token.pub (deploy/README.md).
  - name: ling-token
    literals:
      - LING_TOKEN_PUBLIC_KEY=/etc/ling/token/token.pub
  # Fleet-wide settings that only some services read (LING_FLEET: the learner's).
  - name: ling-fleet
    literals:
      - LING_FLEET=home
  # Each router's configuration: deploy/zenoh/router.json5's TLS and access control, and the
  # other routers of the mesh to connect to (`make docs` writes them all; kustomize reads nothing
  # outside this folder; tests/unit/test_deploy.py keeps them current).
  - name: zenohd-config
    files:
      - zenohd-0.json5
      - zenohd-1.json5
  # Prometheus's scrape configuration: the pods annotated prometheus.io/scrape (prometheus.yml).
  - name: prometheus-config
    files:
      - prometheus.yml
images:
  - name: ling/translator
    newTag: dev
  - name: ling/knowledge
    newTag: dev
  - name: ling/learner
    newTag: dev
  - name: ling/robot-adapter
    newTag: dev
