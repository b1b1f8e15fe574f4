# One Dockerfile for every image of the LING fleet; the build argument SERVICE picks one:
#
#   translator, knowledge, learner, robot-adapter   the four LING services
#   zenohd                                          the Zenoh router (python -m ling.router)
#   redis                                           Debian's redis-server
#   prometheus                                      Debian's Prometheus, scraping the fleet
#
#   docker build -f deploy/docker/Dockerfile --build-arg SERVICE=knowledge -t ling/knowledge:dev .
#
# The build context is the repository root. SERVICE names the final stage: the last line of this
# file is `FROM ${SERVICE}`, so a build runs that stage and those it needs, nothing else. The
# builder is the same for every image, so it is built once. `make images` builds them all with
# podman, here with no registry (deploy/podman/images); deploy/README.md has the commands for
# Docker (BuildKit: Docker 23 or later) and Kubernetes. No `# syntax=` line: BuildKit would
# fetch that frontend from a registry.
#
# Build arguments:
#   PYTHON_IMAGE   a Debian-based Python 3.11 with pip first on PATH (python:3.11-slim; here the
#                  local base made by deploy/podman/base-image)
#   DEBIAN_IMAGE   the Debian of the Redis and Prometheus images (debian:bookworm-slim; here
#                  ling/debian)
#   TORCH_INDEX    the index of the CPU torch that the lock pins (2.13.0+cpu); empty where it
#                  cannot be reached, then the wheel must lie in deploy/docker/wheels/
#   TRANSLATOR_MODEL  the translator's checkpoint, baked into its image (make model writes it)

ARG SERVICE
ARG PYTHON_IMAGE=python:3.11-slim
ARG DEBIAN_IMAGE=debian:bookworm-slim

# --- builder: protobuf code, then wheels of ling, the SDK, every service and what they need ---
FROM ${PYTHON_IMAGE} AS builder
ARG TORCH_INDEX=https://download.pytorch.org/whl/cpu
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_NO_CACHE_DIR=1
WORKDIR /src
# Every third-party wheel is one the lock names, checked against its hashes: the files that
# `make setup` and CI installed, whatever index serves them. Wheels that no reachable index
# has (torch's CPU build, where PyTorch's index is out of reach) lie in deploy/docker/wheels/.
# From then on nothing is downloaded: the repository's own packages build and resolve against
# those wheels alone (--no-index), which proves the lock holds all they need.
COPY requirements.lock requirements.lock
COPY deploy/docker/wheels /extra-wheels
RUN pip wheel --wheel-dir /wheels --require-hashes --no-deps --find-links /extra-wheels \
        ${TORCH_INDEX:+--extra-index-url "$TORCH_INDEX"} --requirement requirements.lock \
    && pip install --no-index --find-links /wheels grpcio-tools
COPY proto proto
COPY libs libs
RUN python -m grpc_tools.protoc -Iproto --python_out=libs/ling/src --pyi_out=libs/ling/src \
        --grpc_python_out=libs/ling/src proto/ling/*/v1/*.proto
COPY services services
RUN pip wheel --wheel-dir /wheels --no-index --find-links /wheels --no-deps \
        ./libs/ling ./libs/client ./services/*

# --- venv: the service's distribution installed from the wheels into /opt/ling --------------
# (COPY --from rather than RUN --mount=from, which podman 4.3's buildah mounts empty when the
# stage it names comes from its cache.) Only the venv goes on to the runtime, not the wheels.
FROM ${PYTHON_IMAGE} AS venv
ARG SERVICE
COPY --from=builder /wheels /wheels
RUN python -m venv /opt/ling \
    && /opt/ling/bin/pip install --no-cache-dir --no-index --find-links /wheels "ling-${SERVICE}"

# --- python: the runtime's base, a non-root user ---------------------------------------------
FROM ${PYTHON_IMAGE} AS python
ENV PATH=/opt/ling/bin:$PATH PYTHONUNBUFFERED=1 PYTHONDONTWRITEBYTECODE=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1
RUN groupadd --system --gid 10001 ling \
    && useradd --system --uid 10001 --gid 10001 --home-dir /srv/ling --no-create-home ling

# --- runtime: a service's venv, its writable var/ ---------------------------------------------
FROM python AS runtime
COPY --from=venv /opt/ling /opt/ling
WORKDIR /srv/ling
# Services keep their state under var/ (relative defaults: var/knowledge/knowledge.db, ...).
RUN mkdir var && chown 10001:10001 var
VOLUME /srv/ling/var
USER 10001:10001

# --- gRPC services: listen on every interface; the health check follows LING_GRPC_ADDRESS ----
FROM runtime AS grpc
# Shell form on purpose: the port is read from LING_GRPC_ADDRESS when the check runs. The check
# speaks mutual TLS with the service's own certificate: LING_PROBE_IDENTITY (set per service
# below) names it, and LING_TLS_* (mounted by Compose or Kubernetes) are its files. The start
# period only forgives failures: a service that answers SERVING earlier is healthy at once.
HEALTHCHECK --interval=15s --timeout=10s --start-period=2m --retries=3 \
    CMD python -m ling.healthcheck grpc "127.0.0.1:${LING_GRPC_ADDRESS##*:}" --timeout 5

FROM grpc AS translator
# The model is baked in, read-only: a translator starts in seconds and every replica starts
# from the same version. Each version it learns it saves under var/translator/learned.
ARG TRANSLATOR_MODEL=var/translator/model.pt
COPY ${TRANSLATOR_MODEL} /srv/ling/model/model.pt
ENV LING_GRPC_ADDRESS=0.0.0.0:50051 LING_METRICS_ADDRESS=0.0.0.0:9451 \
    LING_PROBE_IDENTITY=translator \
    LING_TRANSLATOR_CHECKPOINT=/srv/ling/model/model.pt
EXPOSE 50051 9451
ENTRYPOINT ["python", "-m", "translator"]

FROM grpc AS knowledge
ENV LING_GRPC_ADDRESS=0.0.0.0:50052 LING_METRICS_ADDRESS=0.0.0.0:9452 \
    LING_PROBE_IDENTITY=knowledge
EXPOSE 50052 9452
ENTRYPOINT ["python", "-m", "knowledge"]

FROM grpc AS learner
ENV LING_GRPC_ADDRESS=0.0.0.0:50053 LING_METRICS_ADDRESS=0.0.0.0:9453 \
    LING_PROBE_IDENTITY=learner
EXPOSE 50053 9453
ENTRYPOINT ["python", "-m", "learner"]

# --- the robot: Zenoh only; healthy while its liveliness token is on the bus ------------------
FROM runtime AS robot-adapter
# Prometheus's endpoint: kuri-1's port; each further robot is given one of its own (Compose).
ENV LING_METRICS_ADDRESS=0.0.0.0:9461
EXPOSE 9461
# The check joins the bus as the robot itself (the router lets an identity look for its own
# token only), with the robot's certificate: LING_PROBE_IDENTITY is robot-adapter/<id>.
HEALTHCHECK --interval=15s --timeout=15s --start-period=60s --retries=3 \
    CMD LING_PROBE_IDENTITY="robot-adapter/${LING_ROBOT_ID:-kuri-1}" \
        python -m ling.healthcheck alive "robot-adapter/${LING_ROBOT_ID:-kuri-1}" --timeout 5
ENTRYPOINT ["python", "-m", "robot_adapter"]

# --- the router: eclipse-zenoh in router mode, started as zenohd is (-c, -l, -e) -------------
# ling.router needs eclipse-zenoh alone: the library's code without its dependencies (numpy,
# grpc, ...) keeps the image small.
FROM ${PYTHON_IMAGE} AS router-venv
COPY --from=builder /wheels /wheels
RUN python -m venv /opt/ling \
    && /opt/ling/bin/pip install --no-cache-dir --no-index --find-links /wheels eclipse-zenoh \
    && /opt/ling/bin/pip install --no-cache-dir --no-index --find-links /wheels --no-deps ling-core

FROM python AS zenohd
COPY --from=router-venv /opt/ling /opt/ling
# netcat for the health check that Compose also runs on eclipse/zenoh (busybox nc there).
RUN apt-get update \
    && apt-get install -y --no-install-recommends netcat-openbsd \
    && apt-get clean && rm -rf /var/lib/apt/lists/*
USER 10001:10001
HEALTHCHECK --interval=5s --timeout=3s --retries=12 CMD nc -z 127.0.0.1 7447
EXPOSE 7447
ENTRYPOINT ["python", "-m", "ling.router"]

# --- Redis: Debian's server, as the official image runs it ------------------------------------
FROM ${DEBIAN_IMAGE} AS redis
# uid and gid 999, the official image's, which the Kubernetes base runs Redis as.
RUN groupadd --system --gid 999 redis \
    && useradd --system --uid 999 --gid 999 --home-dir /var/lib/redis --shell /usr/sbin/nologin redis \
    && apt-get update \
    && apt-get install -y --no-install-recommends redis-server \
    && apt-get clean && rm -rf /var/lib/apt/lists/* \
    && mkdir /data && chown redis:redis /data
# Like the official image: protected mode off (the network policy decides who reaches Redis),
# and a command of `redis-server ...` runs with the arguments it is given.
RUN printf '#!/bin/sh\n[ "$1" = redis-server ] && shift && set -- redis-server --protected-mode no "$@"\nexec "$@"\n' \
        > /usr/local/bin/redis-entrypoint \
    && chmod 755 /usr/local/bin/redis-entrypoint
WORKDIR /data
VOLUME /data
USER 999:999
EXPOSE 6379
HEALTHCHECK --interval=5s --timeout=3s --retries=12 CMD redis-cli ping
ENTRYPOINT ["/usr/local/bin/redis-entrypoint"]
CMD ["redis-server"]

# --- Prometheus: Debian's server and promtool, scraping the fleet (deploy/prometheus/) -------
FROM ${DEBIAN_IMAGE} AS prometheus
# nobody (65534), as the official image (prom/prometheus) runs: the Kubernetes base runs it so.
# No daemon started while the package installs (policy-rc.d): its postinst would start one.
# Nor manuals, nor moment-timezone's data/ (212 MB of time zones for every year: the web UI
# loads the file with the data built in). The package's own paths: the configuration
# /etc/prometheus/prometheus.yml (Compose and Kubernetes mount the fleet's over it), the TSDB
# in /var/lib/prometheus/metrics2/, listening on 0.0.0.0:9090.
RUN printf '#!/bin/sh\nexit 101\n' > /usr/sbin/policy-rc.d && chmod 755 /usr/sbin/policy-rc.d \
    && printf 'path-exclude=%s\n' '/usr/share/doc/*' '/usr/share/man/*' \
        '/usr/share/javascript/moment-timezone/data/*' > /etc/dpkg/dpkg.cfg.d/ling-slim \
    && apt-get update \
    && apt-get install -y --no-install-recommends prometheus \
    && apt-get clean && rm -rf /var/lib/apt/lists/* /usr/sbin/policy-rc.d \
    && chown 65534:65534 /var/lib/prometheus/metrics2
VOLUME /var/lib/prometheus/metrics2
USER 65534:65534
EXPOSE 9090
# Bookworm's promtool (2.42) has no `check ready`; a query answers only once the server is
# ready (it says 503 before), so one is the readiness check.
HEALTHCHECK --interval=5s --timeout=3s --retries=12 \
    CMD ["promtool", "query", "instant", "http://127.0.0.1:9090", "vector(1)"]
ENTRYPOINT ["/usr/bin/prometheus"]

FROM ${SERVICE}
