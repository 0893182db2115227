# spherical-gym: `make run` (the leaderboard) and `make test` (every test) work on a fresh machine.
# Both create .venv, install the package with its dependencies and build the Rust extension.

PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
DEPS_STAMP := $(VENV)/.deps-installed
OUT ?= results

# The second test environment: the `ray` extra, and with it gymnasium 1.2 (ray[rllib] pins
# 1.2.2), the lower bound of the supported range; .venv holds the newest allowed gymnasium (1.4).
GYM12_VENV := .venv-gym12
GYM12_PY := $(GYM12_VENV)/bin/python
GYM12_STAMP := $(GYM12_VENV)/.deps-installed
# The tests run there: the Ray tests (distributed leaderboard against the local one, a sweep,
# RLlib) and a short subset on gymnasium 1.2 (env checkers, registration, vector env, sb3, the
# leaderboard end to end, with a stable-baselines3 model).
GYM12_TESTS := tests/test_ray.py tests/test_gymnasium_compat.py tests/test_registration.py \
	tests/test_vector.py tests/test_sb3.py tests/test_env.py \
	tests/test_evaluation.py::test_cli_end_to_end_on_smoke_suite \
	tests/test_evaluation.py::test_sb3_model_file_is_evaluated_with_vecnormalize

.PHONY: setup build run test test-rust test-python test-gym12 lint bench clean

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

test: test-rust test-python test-gym12

# The unit, integration and doc tests, in the `release-test` profile (Cargo.toml): release code
# generation without link-time optimization, so that the 16 test binaries build in parallel codegen
# units (a fresh machine's test build about 400 s -> 220 s on 2 cores; the results are the same bits,
# which the results_pinned tests check). The examples (benchmarks and fingerprints, documented
# commands) are not linked here, which saves about a minute more: `make lint` type-checks them
# (clippy --all-targets), and the fingerprint examples run inside the results_pinned tests.
test-rust:
	cargo test --workspace --profile release-test --tests
	cargo test --workspace --profile release-test --doc

test-python: build
	$(VENV)/bin/pytest -q tests

# A venv layered over .venv: it sees .venv's packages through a .pth file (so torch and the rest
# are not downloaded twice) and installs only what differs, the ray extra and gymnasium 1.2, into
# its own site-packages, which come first on sys.path. Created without pip of its own: .venv's pip
# runs there and installs into it. Rebuilt when pyproject.toml changes.
$(GYM12_STAMP): pyproject.toml $(DEPS_STAMP)
	rm -rf $(GYM12_VENV)
	$(PYTHON) -m venv --without-pip $(GYM12_VENV)
	$(PY) -c 'import sysconfig; print("import site; site.addsitedir(%r)" % sysconfig.get_paths()["purelib"])' \
		> "$$($(GYM12_PY) -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/_base_venv.pth"
	$(GYM12_PY) -m pip install --quiet "gymnasium>=1.2,<1.3" \
		$$($(PY) -c 'import tomllib; print(" ".join(tomllib.load(open("pyproject.toml", "rb"))["project"]["optional-dependencies"]["ray"]))')
	$(GYM12_PY) -m pip check
	touch $@

test-gym12: build $(GYM12_STAMP)
	$(GYM12_PY) -c "import gymnasium, ray; assert gymnasium.__version__.startswith('1.2.'), gymnasium.__version__; print('gymnasium', gymnasium.__version__, 'ray', ray.__version__)"
	$(GYM12_PY) -m pytest -q $(GYM12_TESTS)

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
	rm -rf $(VENV) $(GYM12_VENV) target $(OUT)
