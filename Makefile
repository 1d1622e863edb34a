# dsas: two commands. `make demo` runs the main job, `make test` the whole suite (what .ci/run calls).
# Both install what they need first (`make deps`): Debian packages, and a Python venv for the cvxpy
# reference and grpcurl.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
SYSTEM_PACKAGES := libopenblas-dev fonts-dejavu-core
export CARGO_TERM_COLOR ?= never

.PHONY: deps system-deps demo test lint bench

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
	cargo run --release -q -p dsas-client --bin dsas -- run paper --local --out dsas-out

test: deps
	cargo build --workspace --all-targets
	cargo test --workspace -- --test-threads 2

lint:
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets -- -D warnings

bench: deps
	cargo bench -p dsas-control --bench pdc
	tools/bench_synthesis.sh 3

# Deployment checks (issue 5): the Kubernetes manifests against the API schemas, then the containerised
# end-to-end test (tests/containers/e2e.sh: images from the dev binaries, one server container and ten
# simulators on a compose network, a server kill and restart). It skips only without a Docker engine.
.PHONY: container-test
container-test: deps
	$(VENV)/bin/kubernetes-validate --strict --quiet deploy/k8s/*.yaml
	cargo build --workspace --all-targets
	tests/containers/e2e.sh
