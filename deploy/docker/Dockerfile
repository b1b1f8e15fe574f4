# syntax=docker/dockerfile:1
# One Dockerfile for the four LING services; the build argument SERVICE picks one:
#
#   docker build -f deploy/docker/Dockerfile --build-arg SERVICE=knowledge -t ling/knowledge:dev .
#   docker build -f deploy/docker/Dockerfile --build-arg SERVICE=translator -t ling/translator:dev .
#
# The build context is the repository root. SERVICE is a folder of services/ (translator,
# learner, knowledge, robot-adapter) and names the final stage: the last line of this file is
# `FROM ${SERVICE}`, so a build runs the shared builder and runtime stages and that service's
# few lines, nothing else. The translator's wheel carries its Lang2LTL corpus with the corpus's
# LICENSE.txt (MIT). BuildKit (Docker 23 and later) or Buildah/Podman is required (RUN --mount).
# See deploy/README.md.

ARG SERVICE
ARG PYTHON_IMAGE=python:3.11-slim

# --- builder: protobuf code, then wheels of ling, the service and everything they need -------
FROM ${PYTHON_IMAGE} AS builder
ARG SERVICE
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_NO_CACHE_DIR=1
WORKDIR /src
# Every version comes from the repository's lock (its hashes dropped: pip takes no hashes in a
# constraints file), so that an image holds what `make setup` and CI tested. torch is pinned
# there to the CPU build (2.13.0+cpu), which only PyTorch's CPU index has: PyPI's pulls CUDA.
COPY requirements.lock requirements.lock
RUN sed -E '/^ *(#|--hash)/d; s/ *\\$//' requirements.lock > /constraints.txt
RUN pip install --constraint /constraints.txt grpcio-tools
COPY proto proto
COPY libs/ling libs/ling
COPY libs/client libs/client
RUN python -m grpc_tools.protoc -Iproto --python_out=libs/ling/src --pyi_out=libs/ling/src \
        --grpc_python_out=libs/ling/src proto/ling/*/v1/*.proto
COPY services/${SERVICE} services/${SERVICE}
RUN pip wheel --wheel-dir /wheels --constraint /constraints.txt \
        --extra-index-url https://download.pytorch.org/whl/cpu \
        ./libs/ling ./libs/client ./services/${SERVICE}

# --- runtime: the wheels installed (not kept), a non-root user, a writable var/ --------------
FROM ${PYTHON_IMAGE} AS runtime
ARG SERVICE
ENV PYTHONUNBUFFERED=1 PYTHONDONTWRITEBYTECODE=1 PIP_DISABLE_PIP_VERSION_CHECK=1
# hadolint ignore=DL3013
RUN --mount=type=bind,from=builder,source=/wheels,target=/wheels \
    pip install --no-cache-dir --no-index --find-links /wheels "ling-${SERVICE}"
RUN groupadd --system --gid 10001 ling \
    && useradd --system --uid 10001 --gid 10001 --home-dir /srv/ling --no-create-home ling
WORKDIR /srv/ling
# Services keep their state under var/ (relative defaults: var/translator/model.pt, ...).
RUN mkdir var && chown 10001:10001 var
VOLUME /srv/ling/var
USER 10001:10001

# --- gRPC services: listen on every interface; the health check follows LING_GRPC_ADDRESS ----
FROM runtime AS grpc
# Shell form on purpose: the port is read from LING_GRPC_ADDRESS when the check runs. The check
# speaks mutual TLS with the service's own certificate: LING_PROBE_IDENTITY (set per service
# below) names it, and LING_TLS_* (mounted by Compose or Kubernetes) are its files. The start
# period covers a translator that trains its model first (minutes); it only forgives failures,
# a service that answers SERVING earlier is healthy at once.
# hadolint ignore=DL3025
HEALTHCHECK --interval=15s --timeout=10s --start-period=20m --retries=3 \
    CMD python -m ling.healthcheck grpc "127.0.0.1:${LING_GRPC_ADDRESS##*:}" --timeout 5

FROM grpc AS translator
ENV LING_GRPC_ADDRESS=0.0.0.0:50051 LING_PROBE_IDENTITY=translator
EXPOSE 50051
ENTRYPOINT ["python", "-m", "translator"]

FROM grpc AS knowledge
ENV LING_GRPC_ADDRESS=0.0.0.0:50052 LING_PROBE_IDENTITY=knowledge
EXPOSE 50052
ENTRYPOINT ["python", "-m", "knowledge"]

FROM grpc AS learner
ENV LING_GRPC_ADDRESS=0.0.0.0:50053 LING_PROBE_IDENTITY=learner
EXPOSE 50053
ENTRYPOINT ["python", "-m", "learner"]

# --- the robot: Zenoh only; healthy while its liveliness token is on the bus ------------------
FROM runtime AS robot-adapter
# The check joins the bus as the robot itself (the router lets an identity look for its own
# token only), with the robot's certificate: LING_PROBE_IDENTITY is robot-adapter/<id>.
# hadolint ignore=DL3025
HEALTHCHECK --interval=15s --timeout=15s --start-period=60s --retries=3 \
    CMD LING_PROBE_IDENTITY="robot-adapter/${LING_ROBOT_ID:-kuri-1}" \
        python -m ling.healthcheck alive "robot-adapter/${LING_ROBOT_ID:-kuri-1}" --timeout 5
ENTRYPOINT ["python", "-m", "robot_adapter"]

FROM ${SERVICE}
