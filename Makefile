# dsas: two commands. `make demo` runs the main job, `make test` the whole suite (what .ci/run calls).
# Both install what they need first (`make deps`): Debian packages, and a Python venv for the cvxpy
# reference and grpcurl.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
SYSTEM_PACKAGES := libopenblas-dev fonts-dejavu-core
export CARGO_TERM_COLOR ?= never

.PHONY: deps system-deps demo test lint bench python-test fmu

deps: system-deps $(VENV)/.installed

system-deps:
	@missing=""; for p in $(SYSTEM_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "make deps: installing$$missing"; \
	  $(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq $$missing; \
	fi

$(VENV)/.installed: tools/requirements.txt
	python3 -m venv $(VENV)
	$(PY) -m pip install -q -r tools/requirements.txt
	touch $@

demo: deps
	cargo run --release -q -p dsas-client --bin dsas -- demo --out dsas-out

# The lint step first (formatting, then clippy with every warning an error: the workspace lints of
# Cargo.toml), then the build and the tests.
test: deps lint
	cargo build --workspace --all-targets
	cargo test --workspace -- --test-threads 2
	$(MAKE) python-test
	$(VENV)/bin/kubernetes-validate --strict --quiet deploy/k8s/*.yaml
	$(PROXY_CONFIG_SYNC)
	tests/containers/all.sh

lint:
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets -- -D warnings

bench: deps
	cargo bench -p dsas-control --bench pdc
	tools/bench_synthesis.sh 3

# Deployment checks (issue 5), also steps of `make test`: the Kubernetes manifests against the
# API schemas bundled with kubernetes-validate (offline), then the containerised end-to-end test
# (tests/containers/e2e.sh: images from the dev binaries, one server container and eight simulators on a
# compose network, a server kill and replacement; about 2 to 2.5 minutes). It skips only without a Docker
# engine.
.PHONY: container-test replicas-test failover-test
container-test: deps
	$(VENV)/bin/kubernetes-validate --strict --quiet deploy/k8s/*.yaml
	$(PROXY_CONFIG_SYNC)
	cargo build --workspace --all-targets
	tests/containers/e2e.sh

# Issue 12, phase 1, also a step of `make test`: three replicas behind HAProxy
# (tests/containers/replicas.sh: routing by key, a replica killed, NOT_SERVING, replaced, paused; about
# 1.5 to 2.5 minutes). DSAS_REPLICAS_BENCH=1 adds Step through the proxy against direct.
replicas-test: deps
	$(PROXY_CONFIG_SYNC)
	cargo build --workspace --all-targets
	tests/containers/replicas.sh

# Issue 12, phase 2, also the last step of `make test`: three replicas, peers of each other, behind
# HAProxy and sixteen simulators over four designs, every call with its routing key (tests/containers/failover.sh:
# 4 syntheses in all, one replica per design, a replica killed mid-run, its designs served by their new
# owners from a peer copy or fill with 0 syntheses, a late client cached).
failover-test: deps
	$(PROXY_CONFIG_SYNC)
	cargo build --workspace --all-targets
	tests/containers/failover.sh

# Issue 12's scaling figure (a benchmark, not in `make test`; about 6 minutes): how many simulators at
# 1 kHz one replica on one CPU carries directly, and 1, 2, 3 replicas through the proxy
# (tests/containers/scaling.sh; BENCHMARKS.md). SCALING_BIN_DIR=target/release for release binaries.
SCALING_BIN_DIR ?= target/debug
.PHONY: scaling-bench
scaling-bench: deps
	$(PROXY_CONFIG_SYNC)
	$(if $(filter target/release,$(SCALING_BIN_DIR)),cargo build --release -p dsas-server -p dsas-client,cargo build --workspace --all-targets)
	DSAS_SCALING_BIN_DIR=$(SCALING_BIN_DIR) tests/containers/scaling.sh

# The Kubernetes ConfigMap of the proxy carries deploy/haproxy/haproxy.cfg verbatim.
PROXY_CONFIG_SYNC = $(PY) tools/configmap_sync.py deploy/k8s/dsas-proxy.yaml dsas-proxy haproxy.cfg \
	deploy/haproxy/haproxy.cfg

# Issue 14: the Python package (python/, `dsas-client`) and the FMU (fmu/, dsas-assist.fmu).
# `make fmu` packs the dsas-fmu cdylib (FMU_PROFILE=debug, the default, or release) with the committed
# fmu/modelDescription.xml into target/fmu/dsas-assist.fmu. It builds what `make test` builds (the same
# features: a `-p dsas-fmu` build alone would rebuild tonic and its dependents without the server's).
FMU_PROFILE ?= debug
FMU := target/fmu/dsas-assist.fmu
fmu:
	cargo build --workspace --all-targets $(if $(filter release,$(FMU_PROFILE)),--release)
	python3 fmu/package.py target/$(FMU_PROFILE) $(FMU)

# `make python-test`, also a step of `make test`: installs the package (`pip install ./python`, as a user
# would) and its test needs (python/requirements-dev.txt) into $(VENV), builds dsas-server, dsas and the
# FMU, then runs pytest: the client against the real server, the stubs' freshness, the CommonRoad example
# against `dsas run wind-gust`, the FMU in fmpy (bounded at 10 minutes; see the README for measured times).
PYTHON_SOURCES := $(shell find python/src python/pyproject.toml -type f -not -path '*/__pycache__/*' 2>/dev/null)
$(VENV)/.python-installed: $(VENV)/.installed python/requirements-dev.txt $(PYTHON_SOURCES)
	$(PY) -m pip install -q -r python/requirements-dev.txt
	$(PY) -m pip install -q --force-reinstall --no-deps ./python
	touch $@

python-test: deps $(VENV)/.python-installed fmu
	cd python && timeout 600 $(abspath $(PY)) -m pytest -q -p no:cacheprovider tests
