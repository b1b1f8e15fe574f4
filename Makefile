# LING fleet build. `make test` and `make demo` set everything up on a fresh machine.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
PACKAGES := libs/ling services/translator services/learner services/knowledge services/robot-adapter
GENERATED := libs/ling/src
PROTOS := $(wildcard proto/ling/v1/*.proto)
STAMP := $(VENV)/.installed

.PHONY: setup proto lint type test bench demo model settings-docs clean

setup: $(STAMP) proto

# torch is installed first and pinned: it takes the CPU build on disk, any other spec a CUDA one.
$(STAMP): requirements-dev.txt $(foreach p,$(PACKAGES),$(p)/pyproject.toml)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -r requirements-dev.txt $(foreach p,$(PACKAGES),-e $(p))
	touch $@

proto: $(STAMP) $(GENERATED)/ling/v1/.generated

$(GENERATED)/ling/v1/.generated: $(PROTOS)
	$(BIN)/python -m grpc_tools.protoc -Iproto \
	  --python_out=$(GENERATED) --pyi_out=$(GENERATED) \
	  --grpc_python_out=$(GENERATED) \
	  --plugin=protoc-gen-mypy_grpc=$(BIN)/protoc-gen-mypy_grpc --mypy_grpc_out=$(GENERATED) \
	  $(PROTOS)
	touch $@

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

type: setup
	$(BIN)/mypy

# The settings tables of the docs, generated from the services' settings models
# (tests/unit/test_settings.py fails when one is stale).
settings-docs: setup
	$(BIN)/python -m ling.settings.docs docs/*.md

test: setup
	$(BIN)/pytest

bench: setup var/translator/model.pt
	$(BIN)/python bench/solve.py
	$(BIN)/python bench/similarity.py
	$(BIN)/python bench/step_cost.py
	$(BIN)/python bench/robot_sim.py
	$(BIN)/python bench/knowledge_lookup.py
	$(BIN)/python bench/session_latency.py
	$(BIN)/python bench/instructions.py
	$(BIN)/python bench/translator_service.py

# The translator's bootstrap model (about 2 minutes on 2 cores), trained from the shared corpus.
model: setup
	$(BIN)/python -m translator.bootstrap --out var/translator/model.pt

# The bootstrap model, trained only if absent (what the benchmarks need).
var/translator/model.pt:
	$(MAKE) model

# The teaching demo across every service (trains the translator's model first if absent).
demo: setup
	$(BIN)/ling demo

clean:
	rm -rf $(VENV) $(GENERATED)/ling/v1/*_pb2*.py* $(GENERATED)/ling/v1/.generated
