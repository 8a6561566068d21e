# The two commands of the README: `make demo` and `make test`. Each creates .venv and installs
# the package with the pinned versions of constraints.txt before it runs.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-slow test-all generate study-paper bench bench-quick bench-profile \
	bench-robustness bench-sensing bench-pareto bench-rig bench-campaign bench-reproducibility clean

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[test]'
	touch $@

# the paper's design, then its tracking study with the ablation of the HONN controller: a plant mis-modelled by +20 % cart mass,
# +15 % pole mass, -5 % pole half-length, the design's noise, 20 seeds, pole starts 0 and 0.05 rad
MISMATCH := cart.mass=+20%,pole.mass=+15%,pole.length=-5%

demo: $(STAMP)
	$(BIN)/python designs/cart_pendulum.py
	$(BIN)/pjnn-sym simulate designs/cart_pendulum.py --out generated/cart_pendulum \
		--seeds 20 --starts 0,0.05 --mismatch "$(MISMATCH)" --ablation
	$(MAKE) -s -C generated/cart_pendulum check
	$(BIN)/pjnn-sym plot-demo designs/cart_pendulum.py generated/cart_pendulum/cart_pendulum_demo.csv
	$(MAKE) -s -C generated/cart_pendulum clean

# Development: `make test` (what .ci/run calls) runs `pytest -m "not slow"` (345 s of pytest from
# a clean clone on a 2-core VM, 6 min 33 s in all; the slow set 562 s before the rig), keeping the
# shipped cart's `make check`, plain and under ASan/UBSan, valgrind and the ctrl_step fuzz: the
# CI still runs the C's safety checks.
# `make test-slow` runs the @pytest.mark.slow tests (certificate recompute, external Dask, every
# design's make check and builds, CLI studies); `make test-all` runs both.
test: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

test-all: $(STAMP)
	$(BIN)/python -m pytest -q

# benchmarks/RESULTS.md: the toolchain's speed side by side with sympy, Pinocchio, scipy and numpy.
# Method, outputs and run times of every benchmark: benchmarks/README.md
BENCH_STAMP := $(VENV)/.installed-bench

$(BENCH_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[test,bench]'
	touch $@

bench: $(BENCH_STAMP)
	$(BIN)/python benchmarks/run.py

bench-quick: $(BENCH_STAMP)
	$(BIN)/python benchmarks/run.py --quick --out build/RESULTS_quick.md

# where the n = 8 design's compile time goes, in gcc instructions (needs valgrind; ~3 minutes)
bench-profile: $(STAMP)
	$(BIN)/python benchmarks/compile_profile.py

# the closed loop over plants the design never saw, noise, sensing and a fair tuning of every
# peer (docs/robustness.md, docs/sensing.md, docs/pareto.md; 2 to 6 minutes each in their
# committed runs, allow 10)
bench-robustness: $(BENCH_STAMP)
	$(BIN)/python benchmarks/robustness.py

bench-sensing: $(BENCH_STAMP)
	$(BIN)/python benchmarks/sensing.py

# campaign throughput: the runner against the compiled loop, its floor, the CasADi path and a numpy
# batch peer, and a 10^6-path campaign's memory (benchmarks/CAMPAIGN.md; about 10 minutes)
bench-campaign: $(BENCH_STAMP)
	$(BIN)/python benchmarks/campaign.py --million

# the offline numbers on other numpy/OpenBLAS code paths, with and without the record of
# numbers (docs/generated-folder.md, "The same bytes on every machine"; about 5 minutes)
bench-reproducibility: $(STAMP)
	$(BIN)/python benchmarks/reproducibility.py

bench-pareto: $(BENCH_STAMP)
	$(BIN)/python benchmarks/pareto.py

# the cart-pendulum behind a real actuator, against the LQR peer in the same runs (docs/rig.md;
# about 1 minute idle, allow 5)
bench-rig: $(BENCH_STAMP)
	$(BIN)/python benchmarks/rig.py

generate: $(STAMP)
	for d in designs/*.py; do $(BIN)/python $$d --quiet || exit 1; done

# the paper's own configuration (zero weights, the printed laws) on the same study; it fails
# requirements (exit code 3, the report says which), which is the study's finding, not an error
study-paper: $(STAMP)
	$(BIN)/pjnn-sym simulate designs/cart_pendulum_paper.py --out generated/cart_pendulum_paper \
		--seeds 20 --starts 0,0.05 --mismatch "$(MISMATCH)" --ablation || [ $$? -eq 3 ]

clean:
	rm -rf $(VENV) build .pytest_cache
