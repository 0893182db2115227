# spherical-gym: `make run` (the leaderboard) and `make test` (every test) work on a fresh machine.
# Both create .venv, install the package with its dependencies and build the Rust extension.

PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
DEPS_STAMP := $(VENV)/.deps-installed
OUT ?= results

.PHONY: setup build run test test-rust test-python lint bench clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip

# Third-party dependencies, reinstalled when pyproject.toml changes.
$(DEPS_STAMP): pyproject.toml | $(PY)
	$(PIP) install --quiet "maturin>=1.5,<2"
	$(PIP) install --quiet -e ".[test]"
	touch $@

# The Rust extension, rebuilt incrementally (cargo caches) on every call.
build: $(DEPS_STAMP)
	VIRTUAL_ENV=$(abspath $(VENV)) $(VENV)/bin/maturin develop --release --skip-install
	$(PY) -c "import spherical_gym"

setup: build

run: build
	$(VENV)/bin/spherical-gym leaderboard --suite all --out $(OUT)

test: test-rust test-python

test-rust:
	cargo test --workspace --release

test-python: build
	$(VENV)/bin/pytest -q tests

lint: $(DEPS_STAMP)
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets -- -D warnings
	$(VENV)/bin/ruff check py/python tests training
	$(VENV)/bin/ruff format --check py/python tests training

bench: build
	cargo bench -p env-core --bench env_step
	cargo bench -p baselines
	cargo bench -p policy
	$(VENV)/bin/spherical-gym bench --out $(OUT)/bench.json

clean:
	rm -rf $(VENV) target $(OUT)
