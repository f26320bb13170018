# rope_sim: the two commands are `make demo` and `make test`.
# Every target runs tools/setup.sh first (idempotent; about a second when nothing changed).
# Without make, the same is: bash tools/setup.sh && .venv/bin/python -m rope_sim.demo
#                       and: bash tools/setup.sh --with-browser && ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST .venv/bin/python -m pytest

PY := .venv/bin/python
# Every process that calls rclpy.init stays on this host.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
# Playwright drives Debian's /usr/bin/chromium only; never download a browser.
export PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD := 1

DEMO_ARGS ?=
PYTEST_ARGS ?=
BENCH_ARGS ?=

.PHONY: all setup demo test bench colcon clean distclean help

all: help

help:
	@echo "make demo      set up, then run the demo (records artifacts/demo.rrd)"
	@echo "make test      set up (with chromium), then the whole pytest suite"
	@echo "make bench     set up, then the benchmarks (BENCH_ARGS=...)"
	@echo "make colcon    colcon build of src/ into build/ and install/ (ROS layout)"
	@echo "make setup     only the set-up (.venv, pinned packages, editable rope_sim)"
	@echo "make clean     remove build outputs and caches (keeps .venv)"
	@echo "make distclean clean, and remove .venv"

setup:
	bash tools/setup.sh

demo:
	bash tools/setup.sh
	$(PY) -m rope_sim.demo $(DEMO_ARGS)

test:
	bash tools/setup.sh --with-browser
	$(PY) -m pytest $(PYTEST_ARGS)

bench:
	bash tools/setup.sh
	$(PY) -m rope_sim.bench $(BENCH_ARGS)

colcon:
	bash tools/setup.sh
	.venv/bin/colcon build --base-paths src --build-base build --install-base install

clean:
	rm -rf build install log artifacts .pytest_cache .hypothesis
	find . -path ./.venv -prune -o -type d -name __pycache__ -print0 | xargs -0 rm -rf

distclean: clean
	rm -rf .venv
