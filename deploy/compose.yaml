# The LING fleet on one host: a zenohd router, Redis with AOF, the four services, two Kuris.
#
#   docker compose -f deploy/compose.yaml up --build      (or: podman compose ...)
#
# Every LING service joins the bus in client mode through zenohd; knowledge and learner keep
# their state in Redis. gRPC ports are published on the host's loopback only. The images are
# built from deploy/docker/Dockerfile (build context: the repository root); their health checks
# (python -m ling.healthcheck) come with the images. See deploy/README.md.
name: ling

x-bus: &bus
  LING_ZENOH_MODE: client
  LING_ZENOH_CONNECT: tcp/zenohd:7447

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
    image: eclipse/zenoh:1.10.2
    command: ["-c", "/etc/zenoh/router.json5"]
    restart: unless-stopped
    init: true
    volumes:
      - ./zenoh/router.json5:/etc/zenoh/router.json5:ro
    ports:
      - "127.0.0.1:7447:7447"
    healthcheck:
      # The image is Alpine: busybox nc tells whether the router accepts connections.
      test: ["CMD-SHELL", "nc -z 127.0.0.1 7447"]
      interval: 5s
      timeout: 3s
      retries: 12

  redis:
    image: redis:7.4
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
      <<: *bus
      LING_KNOWLEDGE_ADDRESS: knowledge:50052
    volumes:
      # var/translator/model.pt: trained on the first start (minutes), kept across restarts.
      - translator-model:/srv/ling/var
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
      <<: *bus
      LING_REDIS_URL: redis://redis:6379/0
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
      <<: *bus
      LING_REDIS_URL: redis://redis:6379/0
      LING_TRANSLATOR_ADDRESS: translator:50051
      LING_KNOWLEDGE_ADDRESS: knowledge:50052
      LING_FLEET: home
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
      LING_ENVIRONMENT: living_room

  kuri-2:
    <<: *robot
    environment:
      <<: *bus
      LING_ROBOT_ID: kuri-2
      LING_ENVIRONMENT: living_room

volumes:
  redis-data:
  translator-model:
