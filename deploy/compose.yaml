# The LING fleet on one host: a zenohd router, Redis with AOF, the four services, two Kuris,
# and Prometheus scraping them (http://127.0.0.1:9090; the dashboard: deploy/grafana/).
#
#   docker compose -f deploy/compose.yaml up --build      (or: podman compose ...)
#
# Every LING service joins the bus in client mode through zenohd; knowledge and learner keep
# their state in Redis. gRPC ports are published on the host's loopback only. Each service
# serves Prometheus's /metrics at LING_METRICS_ADDRESS, on a port of its own (translator 9451,
# knowledge 9452, learner 9453, kuri-1 9461, kuri-2 9462: under ling_tools.pod they share one
# loopback), unpublished: Prometheus scrapes them (prometheus/prometheus.yml). The images are
# built from deploy/docker/Dockerfile (build context: the repository root); their health checks
# (python -m ling.healthcheck) come with the images. See deploy/README.md.
#
# Secure: the bus is mutual TLS through zenohd (its access control: zenoh/router.json5, made by
# `make docs`), gRPC is mutual TLS. Each container mounts only its own files, read-only, from
# var/pki beside this file: `ling certs init` and `ling certs issue router --host zenohd` make
# them, and the services' keys must be readable by uid 10001 (deploy/README.md).
name: ling

x-bus: &bus
  LING_ZENOH_MODE: client
  LING_ZENOH_CONNECT: tls/zenohd:7447
  LING_TLS_CA: /etc/ling/tls/ca.crt
  LING_TLS_CERT: /etc/ling/tls/tls.crt
  LING_TLS_KEY: /etc/ling/tls/tls.key

# gRPC services check trainers' tokens with the fleet's public key.
x-grpc: &grpc
  <<: *bus
  LING_TOKEN_PUBLIC_KEY: /etc/ling/token/token.pub

x-ling: &ling
  restart: unless-stopped
  init: true
  depends_on: &on-router
    zenohd:
      condition: service_healthy

x-build: &build
  context: ..
  dockerfile: deploy/docker/Dockerfile

x-robot: &robot
  <<: *ling
  image: ling/robot-adapter:dev
  build:
    <<: *build
    args:
      SERVICE: robot-adapter

services:
  zenohd:
    # Eclipse's image where a registry is reachable; `make images` builds ling/zenohd (the
    # same router on eclipse-zenoh's wheel, python -m ling.router) for where none is.
    image: ${LING_ZENOH_IMAGE:-eclipse/zenoh:1.10.2}
    command: ["-c", "/etc/zenoh/config/router.json5"]
    restart: unless-stopped
    init: true
    volumes:
      - ./zenoh/router.json5:/etc/zenoh/config/router.json5:ro
      - ./var/pki/ca.crt:/etc/zenoh/pki/ca.crt:ro
      - ./var/pki/router.crt:/etc/zenoh/pki/router.crt:ro
      - ./var/pki/router.key:/etc/zenoh/pki/router.key:ro
    ports:
      - "127.0.0.1:7447:7447"
    healthcheck:
      # The image is Alpine: busybox nc tells whether the router accepts connections (TCP
      # only: the TLS handshake needs a certificate, which the services' own checks show).
      test: ["CMD-SHELL", "nc -z 127.0.0.1 7447"]
      interval: 5s
      timeout: 3s
      retries: 12

  redis:
    image: ${LING_REDIS_IMAGE:-redis:7.4}  # or ling/redis:dev, Debian's redis-server
    command: ["redis-server", "--appendonly", "yes", "--appendfsync", "everysec"]
    restart: unless-stopped
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 12

  translator:
    <<: *ling
    image: ling/translator:dev
    build:
      <<: *build
      args:
        SERVICE: translator
    environment:
      <<: *grpc
      LING_KNOWLEDGE_ADDRESS: knowledge:50052
      LING_METRICS_ADDRESS: 0.0.0.0:9451
    depends_on:
      <<: *on-router
      knowledge:  # it checks each shared pair with knowledge before it learns it
        condition: service_healthy
    volumes:  # the model is in the image (make images bakes var/translator/model.pt)
      - translator-var:/srv/ling/var  # each version it learns (LING_TRANSLATOR_MODELS)
      - ./var/pki/ca.crt:/etc/ling/tls/ca.crt:ro
      - ./var/pki/translator.crt:/etc/ling/tls/tls.crt:ro
      - ./var/pki/translator.key:/etc/ling/tls/tls.key:ro
      - ./var/pki/token.pub:/etc/ling/token/token.pub:ro
    ports:
      - "127.0.0.1:50051:50051"

  knowledge:
    <<: *ling
    image: ling/knowledge:dev
    build:
      <<: *build
      args:
        SERVICE: knowledge
    environment:
      <<: *grpc
      LING_REDIS_URL: redis://redis:6379/0
      LING_METRICS_ADDRESS: 0.0.0.0:9452
    volumes:
      - ./var/pki/ca.crt:/etc/ling/tls/ca.crt:ro
      - ./var/pki/knowledge.crt:/etc/ling/tls/tls.crt:ro
      - ./var/pki/knowledge.key:/etc/ling/tls/tls.key:ro
      - ./var/pki/token.pub:/etc/ling/token/token.pub:ro
    depends_on:
      <<: *on-router
      redis:
        condition: service_healthy
    ports:
      - "127.0.0.1:50052:50052"

  learner:
    <<: *ling
    image: ling/learner:dev
    build:
      <<: *build
      args:
        SERVICE: learner
    environment:
      <<: *grpc
      LING_REDIS_URL: redis://redis:6379/0
      LING_TRANSLATOR_ADDRESS: translator:50051
      LING_KNOWLEDGE_ADDRESS: knowledge:50052
      LING_FLEET: home
      LING_METRICS_ADDRESS: 0.0.0.0:9453
    volumes:
      - ./var/pki/ca.crt:/etc/ling/tls/ca.crt:ro
      - ./var/pki/learner.crt:/etc/ling/tls/tls.crt:ro
      - ./var/pki/learner.key:/etc/ling/tls/tls.key:ro
      - ./var/pki/token.pub:/etc/ling/token/token.pub:ro
    depends_on:
      <<: *on-router
      redis:
        condition: service_healthy
      translator:
        condition: service_healthy
      knowledge:
        condition: service_healthy
    ports:
      - "127.0.0.1:50053:50053"

  kuri-1:
    <<: *robot
    environment:
      <<: *bus
      LING_ROBOT_ID: kuri-1
      LING_METRICS_ADDRESS: 0.0.0.0:9461
      LING_FLEET: home
      LING_ENVIRONMENT: living_room
    volumes:
      - ./var/pki/ca.crt:/etc/ling/tls/ca.crt:ro
      - ./var/pki/robot-adapter/kuri-1.crt:/etc/ling/tls/tls.crt:ro
      - ./var/pki/robot-adapter/kuri-1.key:/etc/ling/tls/tls.key:ro

  kuri-2:
    <<: *robot
    environment:
      <<: *bus
      LING_ROBOT_ID: kuri-2
      LING_METRICS_ADDRESS: 0.0.0.0:9462
      LING_FLEET: home
      LING_ENVIRONMENT: living_room
    volumes:
      - ./var/pki/ca.crt:/etc/ling/tls/ca.crt:ro
      - ./var/pki/robot-adapter/kuri-2.crt:/etc/ling/tls/tls.crt:ro
      - ./var/pki/robot-adapter/kuri-2.key:/etc/ling/tls/tls.key:ro

  prometheus:
    image: ling/prometheus:dev
    build:
      <<: *build
      args:
        SERVICE: prometheus
    # No depends_on: Prometheus starts at once and shows a service that is not up as up == 0.
    # Its health check (the image's) asks it a query, which it answers once it is ready.
    restart: unless-stopped
    volumes:
      - ./prometheus/prometheus.yml:/etc/prometheus/prometheus.yml:ro
      - prometheus-data:/var/lib/prometheus/metrics2
    ports:
      - "127.0.0.1:9090:9090"

volumes:
  translator-var:
  redis-data:
  prometheus-data:
