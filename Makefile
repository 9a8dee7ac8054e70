# mot_jax: every target creates/updates the virtual environment it needs.
#   make demo        synthetic scene -> track -> evaluate -> contact sheet + video (no download)
#   make test        the test suite
#   make bench       tracker-only speed vs SORT on MOT17 (needs ../shared/data)
#   make baselines   Kalman tracker vs SORT on MOT17 + MOT15 (needs ../shared/data)
#   make train-2d ARGS="--set loss.lambda_c=0.5"   train the LSTM motion model
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
DATA ?= $(if $(MOT_JAX_DATA),$(MOT_JAX_DATA),../shared/data)
ARGS ?=
export MOT_JAX_DATA := $(DATA)

STAMP := $(VENV)/.installed
BENCH_STAMP := $(VENV)/.installed-bench

.PHONY: venv demo test bench baselines train-2d eval-motion-2d ablate-2d clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[test]"
	touch $@

$(BENCH_STAMP): $(STAMP)
	$(BIN)/python -m pip install -q -e ".[test,bench]"
	touch $@

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/mot-jax demo --out runs/demo

test: $(STAMP)
	$(BIN)/python -m pytest -q -rs

bench: $(BENCH_STAMP)
	$(BIN)/python experiments/bench.py --data-root $(DATA) $(ARGS)

baselines: $(BENCH_STAMP)
	$(BIN)/python experiments/baselines.py --data-root $(DATA) --out runs/baselines $(ARGS)

train-2d: $(STAMP)
	$(BIN)/python experiments/train_2d.py $(ARGS)

eval-motion-2d: $(STAMP)
	$(BIN)/python experiments/eval_motion_2d.py $(ARGS)

ablate-2d: $(STAMP)
	$(BIN)/python experiments/ablate_2d.py $(ARGS)

clean:
	rm -rf runs
