# distnav — the two commands a newcomer types: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip
STAMP  := $(VENV)/.installed
export OMP_NUM_THREADS ?= 1
export MKL_NUM_THREADS ?= 1
# pip installs without byte-compiling (--no-compile: half of a fresh install's time went to compiling all of torch,
# most of which nothing imports); Python then compiles a module when it is first imported and keeps the bytecode,
# its default behaviour. An environment's PYTHONDONTWRITEBYTECODE would turn that off, and every process would compile
# what it imports from source again: distnav's own (editable) modules and the tests' included.
unexport PYTHONDONTWRITEBYTECODE

.PHONY: install system-deps test demo demo-route demo-anygoal bench reproduce scaling report docs clean

# `make reproduce`: Table II, Table III and Fig. 11-12 for Tasks 1, 2 and real, profiles shaped, sparse and paper (with the
# defaults 3.9 h of training: 27 runs of 8m on Tasks 1 and 2 and 9 of 2m on real; then each run's checkpoint
# curve, selector and evaluation);
# e.g. `make reproduce TASKS=1 BUDGET=3m`. Interrupted runs resume; the report merges what exists.
# `make reproduce TASKS=3`: the 12-region office floor, regional and A3C × shaped, sparse, paper, TASK3_BUDGET
# a run (6 runs: 4.5 h of training at 45m); `make scaling`: routes of 2, 4 and 6 regions in it, both methods, shaped
# and sparse (1.6 h of training; experiments/scaling.py).
TASKS      ?= 1 2 real
TASK3_BUDGET ?= 45m
BUDGET     ?= 8m
RESOLUTION ?= 64
SEEDS      ?= 2

install: $(STAMP)

# Debian's OSMesa (software OpenGL) for headless rendering; EGL (libegl-mesa0) is used when present.
system-deps:
	@if ! ldconfig -p | grep -q libOSMesa; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing libosmesa6 (headless OpenGL)"; \
	    (apt-get install -y -qq libosmesa6 >/dev/null 2>&1 || \
	     (apt-get update -qq && apt-get install -y -qq libosmesa6)) >/dev/null; \
	  else echo "warning: libOSMesa not found and not root: install libosmesa6 (or use the EGL backend)"; fi; \
	fi

$(STAMP): pyproject.toml | system-deps
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@# one resolve: torch pinned to its CPU build beside the package (the venv's own pip is new enough for both)
	$(PIP) install -q --disable-pip-version-check --no-compile torch==2.13.0 -e '.[dev,video]'
	@# pyrender pins PyOpenGL 3.1.0, which cannot create OSMesa contexts; 3.1.10 works (pip warns).
	$(PIP) install -q --disable-pip-version-check --no-compile 'PyOpenGL==3.1.10' 2>&1 | grep -v "dependency conflicts\|requires PyOpenGL==3.1.0\|dependency resolver" || true
	touch $(STAMP)

test: install
	$(PY) -m pytest -q -n auto --maxschedchunk 1 --durations=15 tests

# `make demo` (experiments/demo.py): the regional method beside A3C on Task 2 under the sparse reward, the regional
# run until its handoffs are learnt (or its frame cap), A3C on the frames it took
# (`make demo-route`: experiments/demo_route.py: DEMO_FRAMES, DEMO_TRIALS, DEMO_SEED, DEMO_OUT; writes
# experiments/results/demo.json), then one any-goal run on Task 1 evaluated from anywhere to anywhere
# (`make demo-anygoal`: experiments/demo_anygoal.py: DEMO_ANYGOAL_FRAMES, DEMO_ANYGOAL_EPISODES; writes
# experiments/results/demo_anygoal.json).
demo: install
	$(PY) -m experiments.demo

demo-route: install
	$(PY) -m experiments.demo_route

demo-anygoal: install
	$(PY) -m experiments.demo_anygoal

bench: install
	$(PY) -m experiments.bench

reproduce: install
	$(PY) -m experiments.reproduce --tasks $(TASKS) --budget $(BUDGET) --task3-budget $(TASK3_BUDGET) \
	  --resolution $(RESOLUTION) --seeds $(SEEDS)

scaling: install
	$(PY) -m experiments.scaling --resolution $(RESOLUTION)

report: install
	$(PY) -m experiments.reproduce --stages report

# `make docs`: the pages under docs/ (mkdocs.yml) built into site/; --strict fails on a broken link or docstring.
docs: install
	$(VENV)/bin/mkdocs build --strict

clean:
	rm -rf runs .pytest_cache
