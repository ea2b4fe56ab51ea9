# The two front-door commands (see README.md):
#   make run    the main job on a default scene, no downloads
#   make test   fmt + clippy + docs, every test, Rust and Python, and the package check (what .ci/run calls)
# and `make figures`, every benchmark on this machine -> docs/results/<machine>.md.
# One target/ directory serves cargo, the benches and maturin.

CARGO ?= cargo
PYTHON ?= python3

.PHONY: run test lint test-rust test-python bench figures package-check doc-check

run:
	$(CARGO) run --release --example rearrange

# package-check last: it rebuilds the dependencies the packaged crates need
# with their own feature sets (about 16 CPU-minutes here, once).
test: lint test-rust test-python package-check

# Formatting and lints as CI sees them: any clippy warning fails the run,
# and so does a file-level import circle in any crate or a rustdoc warning
# (doc-check: about a minute once clippy has checked the dependencies).
lint: doc-check
	$(CARGO) fmt --all --check
	$(CARGO) clippy --workspace --all-targets -- -D warnings
	$(PYTHON) tools/import_cycles.py

# The reconstruct CLI's test (tests/d3fields/reconstruct_cli.rs) runs the
# example's executable, which `cargo test` alone does not link by name.
test-rust:
	$(CARGO) build --example reconstruct
	$(CARGO) test --workspace --exclude d3fields-py

# The Python extension: what its tests need (mypy included, for the stub
# checks), build + install the wheel, then its pytest suite; -rs lists every
# skip with its reason (in CI only torch's are allowed, see tests/conftest.py).
# The wheel is built in the dev profile (optimised, no LTO) for the tests:
# it reuses the test build's dependencies and takes about a minute instead of
# the release profile's fourteen; `pip install ./crates/d3fields-py` without
# the variable still builds the release wheel users get.
test-python:
	$(PYTHON) -m pip install -q -r crates/d3fields-py/requirements-test.txt
	MATURIN_PEP517_ARGS="--profile dev --strip" $(PYTHON) -m pip install ./crates/d3fields-py
	$(PYTHON) -m pytest crates/d3fields-py/tests tools -q -rs

bench:
	$(CARGO) bench

# Every benchmark on this machine, into docs/results/<machine>.md (and the
# README's headline table); FIGURES_FLAGS picks parts and seeds, e.g.
# `make figures FIGURES_FLAGS="--seeds 2"`. See docs/results.md.
FIGURES_FLAGS ?=
figures:
	$(PYTHON) tools/figures.py --readme $(FIGURES_FLAGS)

# The published crates (d3fields-core, d3fields-mppi, sim-rapier) build
# from their own packages, ship the license texts, and a scratch crate
# outside the workspace runs one doctest example of each
# (tools/package_check.sh).
package-check:
	CARGO=$(CARGO) tools/package_check.sh

# The API docs build without a warning: no broken intra-doc link, no
# undocumented public item.
doc-check:
	RUSTDOCFLAGS="-D warnings" $(CARGO) doc --workspace --no-deps
