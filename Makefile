# softcontact — the two commands a new user needs: `make benchmark` and `make test`.
# Each creates .venv on first use and re-installs only when pyproject.toml or
# constraints.txt changed (the stamp file .venv/.installed tracks that).

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: benchmark benchmark-full benchmark-quick repro test test-slow test-all lint format check-codestyle type mutation perf docs clean-venv

# (PYTHONWARNINGS: setuptools' editable build warns about the flat layout on every install)
$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	PYTHONWARNINGS=ignore::UserWarning $(BIN)/python -m pip install --quiet -c constraints.txt -e ".[dev]"
	# numba's kernels compiled now, into its on-disk cache, not on a user's first step
	$(BIN)/python -m softcontact_env.tools.warm
	touch $(STAMP)

# the leaderboard: trains the agents that are missing (results/agents/), then every policy x
# scenario x seed on both backends -> results/leaderboard/, LEADERBOARD.md, README.md's short
# table, docs/leaderboard/; then the two-pass track (configs/benchmark/two_pass.yaml, the
# reference policies only, a few minutes) -> results/leaderboard-two-pass/,
# docs/leaderboard/two_pass.md and its figures in docs/leaderboard/two_pass/
benchmark: $(STAMP)
	$(BIN)/softcontact-bench --config default --out results/leaderboard \
		--markdown LEADERBOARD.md --readme README.md --figures docs/leaderboard
	$(BIN)/softcontact-bench --config two_pass --out results/leaderboard-two-pass \
		--markdown docs/leaderboard/two_pass.md --figures docs/leaderboard/two_pass

# the `full` training budget (10x the timesteps): the agents' run folders are kept in git in
# runs/full/ (an agent trains only when its folder is missing: hours for all of them; one
# folder at a time with `softcontact-train --algo A --seed S --budget full --out
# runs/full/A-seedS`), the tables in docs/leaderboard/full.md. FULL_SET="--set
# agents.algos=[ppo_ffs]" ranks only the agents trained so far
FULL_SET ?=
benchmark-full: $(STAMP)
	$(BIN)/softcontact-bench --config full --agents-dir runs/full --out results/leaderboard-full \
		--markdown docs/leaderboard/full.md --figures docs/leaderboard/full $(FULL_SET)

# the same pipeline in about a minute (2 scenarios, short episodes, a tiny agent)
benchmark-quick: $(STAMP)
	$(BIN)/softcontact-bench --config quick --out results/leaderboard-quick \
		--agents-dir results/agents-quick --markdown '' --figures ''

# the paper's experiments in full (PyBullet arm, 5 trials) and the tables of docs/paper.md
repro: $(STAMP)
	$(BIN)/softcontact-repro --update-docs

# the tests on every core (pytest-xdist; `pytest` alone runs them in one process): the fast
# tier, everything not marked slow (under 3 minutes on 2 cores)
test: $(STAMP)
	$(BIN)/python -m pytest -q -n auto

# the heavy tier alone: integration runs marked @pytest.mark.slow (the quick benchmark, rl-zoo3
# training, interrupted runs, the Ray cluster, the soak)
test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -n auto -m slow

# every test: the fast tier, then the heavy tier (what .ci/run runs)
test-all: test test-slow

lint: $(STAMP)
	$(BIN)/ruff check .

# rewrite the code in the formatter's layout
format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

# what CI checks of the layout: the linter and the formatter (no rewrite)
check-codestyle: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# mypy, with a baseline of allowed errors per file that only shrinks (.ci/mypy-baseline.json)
type: $(STAMP)
	$(BIN)/python .ci/typecheck.py

# mutation testing of the leaderboard's modules (.ci/mutation.py; about 10 s a mutant, so a
# sample: docs/development.md, "Mutation testing")
mutation: $(STAMP)
	nice -n 10 $(BIN)/python .ci/mutation.py --sample 20 --seed 0 --out mutation.json

perf: $(STAMP)
	$(BIN)/python -m softcontact_env.perf all

# the documentation site (mkdocs.yml) -> site/; --strict: a broken link or reference fails it
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir site

clean-venv:
	rm -rf $(VENV)
