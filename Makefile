# LING fleet build. `make test` and `make demo` set everything up on a fresh machine.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
PACKAGES := libs/ling libs/client tools services/translator services/learner services/knowledge services/robot-adapter
GENERATED := libs/ling/src
# One package per service, proto/ling/<service>/v1/<service>.proto, so each versions on its own.
PROTOS := $(sort $(wildcard proto/ling/*/v1/*.proto))
PROTO_STAMP := $(GENERATED)/ling/.generated
API_DOC := docs/api.md
# The containers' zenohd config (deploy/README.md): the Compose and Kubernetes roster, the
# router's files where its container mounts them. tests/unit/test_deploy.py checks it is current.
ROUTER_CONFIG := deploy/zenoh/router.json5
ROUTER_ARGS := --robots kuri-1,kuri-2 --pki-dir /etc/zenoh/pki --listen tls/0.0.0.0:7447
# Kubernetes' routers, a mesh (deploy/k8s/base/zenohd.yaml): the StatefulSet's pods, each with a
# config zenohd-<n>.json5 that connects it to the others by name under the headless Service.
ROUTER_MESH := zenohd-0 zenohd-1
STAMP := $(VENV)/.installed
LOCK := requirements.lock
LOCKVENV := .venv-lock
# buf (lint, format, breaking) comes from npm: package.json pins it, package-lock.json locks it.
BUF := node_modules/.bin/buf
NPM_STAMP := node_modules/.installed
# What `buf breaking` compares the contracts with: main. On a branch the check reports what the
# branch would break; on main itself it compares main with itself, which only fails for
# uncommitted changes. A clone of another branch (CI's) has main only as origin/main. Another
# baseline: make lint BUF_AGAINST='.git#tag=v1.2.0'.
BUF_MAIN = $(if $(shell git rev-parse --verify --quiet refs/heads/main),branch=main,ref=origin/main)
BUF_AGAINST ?= .git\#$(BUF_MAIN)

.PHONY: setup lock proto docs lint type test test-containers images bench demo model clean

# Podman's settings for this machine kind (runc, ulimits): deploy/podman/containers.conf.
export CONTAINERS_CONF := $(CURDIR)/deploy/podman/containers.conf

setup: $(STAMP) $(NPM_STAMP) $(PROTO_STAMP)

# Everything third-party comes from the lock, hash-checked (torch is pinned there to the CPU
# build: any other spec pulls a CUDA one); then this repository's packages, editable, with no
# dependency resolution of their own; pip check proves the lock satisfies them. The venv is made
# anew, so that nothing a former lock or package installed stays behind.
$(STAMP): $(LOCK) $(foreach p,$(PACKAGES),$(p)/pyproject.toml)
	$(PYTHON) -m venv --clear $(VENV)
	$(BIN)/pip install --quiet --require-hashes --no-deps -r $(LOCK)
	$(BIN)/pip install --quiet --no-deps --no-build-isolation $(foreach p,$(PACKAGES),-e $(p))
	$(BIN)/pip check
	touch $@

# Resolve requirements.in and every pyproject.toml again (minutes): pip-tools, because it resolves
# through pip and so sees the CPU torch wheel that pip's configuration finds, where uv would take
# PyPI's CUDA build. Our own packages are left out of the lock: they install from the tree. It has
# a venv of its own, so that a lock that no longer fits the pyproject files can still be remade.
lock:
	$(PYTHON) -m venv $(LOCKVENV)
	$(LOCKVENV)/bin/pip install --quiet pip-tools==7.7.0
	$(LOCKVENV)/bin/pip-compile --quiet --generate-hashes --allow-unsafe --strip-extras \
	  --no-emit-index-url --no-emit-find-links -o $(LOCK) requirements.in
	awk '/^# (WARNING: pip install will require|Consider using a hashable URL)/ {next} \
	  /^-e / {own=1; next} own && /^    #/ {next} {own=0; print}' $(LOCK) > $(LOCK).tmp
	mv $(LOCK).tmp $(LOCK)

$(NPM_STAMP): package.json package-lock.json
	npm ci --no-audit --no-fund
	touch $@

# The Python code (not in git) and the API reference (in git: `make lint` checks it is current).
# Generated with grpc_tools.protoc rather than `buf generate`, whose remote plugins need the network.
proto: $(STAMP) $(PROTO_STAMP) $(API_DOC)

$(PROTO_STAMP): $(PROTOS)
	$(BIN)/python -m grpc_tools.protoc -Iproto \
	  --python_out=$(GENERATED) --pyi_out=$(GENERATED) \
	  --grpc_python_out=$(GENERATED) \
	  --plugin=protoc-gen-mypy_grpc=$(BIN)/protoc-gen-mypy_grpc --mypy_grpc_out=$(GENERATED) \
	  $(PROTOS)
	touch $@

$(API_DOC): $(PROTOS) proto/reference.py $(wildcard examples/*.py)
	$(BIN)/python proto/reference.py --out $@ $(PROTOS)

lint: setup
	$(BUF) lint
	$(BUF) format --diff --exit-code
	$(BUF) breaking --against "$(BUF_AGAINST)"
	@tmp=$$(mktemp) && $(BIN)/python proto/reference.py --out $$tmp $(PROTOS) \
	  && { diff -u $(API_DOC) $$tmp || { echo "$(API_DOC) is out of date: make proto"; rm $$tmp; exit 1; }; } \
	  && rm $$tmp
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

type: setup
	$(BIN)/mypy

# The generated parts of docs/ and deploy/: the API reference (from the protos' comments; `make
# lint` fails when it is stale), the settings tables (from the settings models) and the routers'
# configs, Compose's and Kubernetes' mesh's (from ling.security.acl; a test fails when one is
# stale).
docs: proto
	$(BIN)/python -m ling.settings.docs docs/*.md
	$(BIN)/python -m ling.security.acl $(ROUTER_ARGS) > $(ROUTER_CONFIG)
	for router in $(ROUTER_MESH); do \
		peers=$$(for peer in $(ROUTER_MESH); do \
			[ $$peer = $$router ] || printf 'tls/%s.zenohd-mesh:7447,' $$peer; done); \
		$(BIN)/python -m ling.security.acl $(ROUTER_ARGS) --mesh "$${peers%,}" \
			> deploy/k8s/base/$$router.json5; \
	done

test: setup
	$(BIN)/pytest

# Every image of the fleet with podman, no registry needed (deploy/podman/images: the base
# images from debootstrap, cached; the translator's model baked in). Needs root.
images: setup var/translator/model.pt
	deploy/podman/images

# The container tier: the fleet of deploy/compose.yaml in containers on a loopback-only network
# namespace (ling_tools.pod), with the teaching, restart and replica scenarios. Needs root.
test-containers: images
	$(BIN)/pytest -m containers tests/containers

bench: setup var/translator/model.pt
	$(BIN)/python bench/solve.py
	$(BIN)/python bench/similarity.py
	$(BIN)/python bench/step_cost.py
	$(BIN)/python bench/robot_sim.py
	$(BIN)/python bench/knowledge_lookup.py
	$(BIN)/python bench/session_latency.py
	$(BIN)/python bench/learner_scale.py
	$(BIN)/python bench/instructions.py
	$(BIN)/python bench/human_timing.py
	$(BIN)/python bench/translator_service.py
	$(BIN)/python bench/observability.py
	$(BIN)/python bench/soak.py --minutes 10  # the hour-long soak: bench/soak.py alone

# The translator's bootstrap model (about 4 minutes on 2 cores), from the corpus in its package.
model: setup
	$(BIN)/python -m translator.bootstrap --out var/translator/model.pt

# The bootstrap model, trained only if absent (what the benchmarks need).
var/translator/model.pt:
	$(MAKE) model

# The teaching demo across every service (trains the translator's model first if absent).
demo: setup
	$(BIN)/ling demo

clean:
	rm -rf $(VENV) $(LOCKVENV) node_modules $(GENERATED)/ling/*/v1/*_pb2*.py* $(PROTO_STAMP)
