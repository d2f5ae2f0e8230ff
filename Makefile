# Two entry points (see README): `make demo` installs and runs the main job, `make test` installs and runs the tests.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: install demo sim crowd-demo figures readme stack-figures test test-fast bench lint clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet torch==2.13.0      # CPU wheel first, so no CUDA build is pulled
	$(PY) -m pip install --quiet -e '.[dev,ros]'  # ros: Jazzy rclpy wheels for tests/robot
	touch $(STAMP)

install: $(STAMP)

## main job: the whole deployment stack (every node its own process over zenoh on loopback) drives the pybullet
## TurtleBot3 8 m along the corridor through human flows; prints the episode summary, records runs/*.mcap
demo: $(STAMP)
	$(VENV)/bin/mesa-deploy sim --map corridor

sim: demo

## one grouped-10 crowd-world episode with an ORCA robot, rendered to runs/episode.gif
crowd-demo: $(STAMP)
	$(VENV)/bin/mesa-deploy crowd render --scenario grouped-10 --policy orca --seed 0 --out runs/episode.gif

## the README's pictures and tables: the crowd-world GIF (MeSA, grouped-10 test seed 0; < 1 MB) and the results
## table copied from docs/benchmark.md (`mesa-deploy report` regenerates that); `make readme` also reruns the demo
figures: $(STAMP)
	$(VENV)/bin/mesa-deploy crowd render --scenario grouped-10 --policy learned \
	  --checkpoint mesa_deploy/models/mesa/best.pt --seed 0 --size 480 --no-progress --out docs/figures/crowd-episode.gif
	$(PY) tools/readme.py

readme: $(STAMP)
	$(PY) tools/readme.py --demo

## the stack's pictures: every shipped map's benchmark episodes drawn over the map (docs/figures/stack-<map>.png)
## and docs/stack-benchmark.md (20 lockstep episodes per map: long)
stack-figures: $(STAMP)
	nice -n 10 $(PY) tools/bench/stack_benchmark.py

test: $(STAMP)
	$(VENV)/bin/ruff check mesa_deploy tests tools robot_side
	$(VENV)/bin/ruff format --check mesa_deploy tests tools robot_side
	$(PY) -m pytest -q  # one process: the realtime end-to-end tests time out when a second worker loads the CPU

test-fast: $(STAMP)
	$(PY) -m pytest -q -n 2 -m "not slow"  # two workers (pytest-xdist): the unit tests only

bench: $(STAMP)
	for f in tools/bench/*.py; do echo "== $$f"; $(PY) $$f; done

lint: $(STAMP)
	$(VENV)/bin/ruff check mesa_deploy tests tools robot_side
	$(VENV)/bin/ruff format --check mesa_deploy tests tools robot_side

clean:
	rm -rf $(VENV) build *.egg-info
