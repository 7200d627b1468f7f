# The README's two commands, `make demo` and `make test`, work on a fresh clone:
# each first creates .venv with every extra (quick when it is already there), and `make test`
# also makes sure a headless Chromium is there for the viewer's screenshot test (target chromium).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# The names under which the screenshot test looks for the browser (tests/conftest.py, tests/test_viewer.py).
CHROMIUM_NAMES ?= chromium chromium-browser google-chrome
# Set (as .ci/run does) to make a Chromium that cannot be installed an error instead of a skipped test.
SHOULDER_REQUIRE_CHROMIUM ?=

.PHONY: venv chromium demo test bench clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[all]'
	@touch $(STAMP)

# Headless Chromium for tests/test_viewer.py's screenshot. Nothing to do when one is on PATH. Else, as root
# on Debian (apt-get): apt-get update, then Debian's chromium package. Else a message saying how to install
# it; the screenshot test then skips with the same reason (tests/conftest.py), unless
# SHOULDER_REQUIRE_CHROMIUM is set, when this target fails.
chromium:
	@found=; for name in $(CHROMIUM_NAMES); do command -v $$name >/dev/null 2>&1 && { found=$$name; break; }; done; \
	if [ -n "$$found" ]; then exit 0; fi; \
	if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  echo "make chromium: installing Debian's chromium (headless, for the viewer's screenshot test): apt-get update, apt-get install"; \
	  if apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium >/dev/null; then exit 0; fi; \
	  why="apt-get could not install chromium (see its messages above)"; \
	elif command -v apt-get >/dev/null 2>&1; then \
	  why="not root, so make cannot install it: run 'sudo apt-get install -y --no-install-recommends chromium'"; \
	else \
	  why="no apt-get here: install Chromium with your system's package manager"; \
	fi; \
	echo "make chromium: no headless Chromium ($(CHROMIUM_NAMES)) on PATH; $$why."; \
	if [ -n "$(SHOULDER_REQUIRE_CHROMIUM)" ]; then echo "make chromium: SHOULDER_REQUIRE_CHROMIUM is set: stopping"; exit 1; fi; \
	echo "make chromium: the viewer's screenshot test will be skipped; every other test runs."

demo: venv
	$(PY) -m shoulder.demo

# lint-imports checks the layers of docs/design.md (the contracts in pyproject.toml) before the tests run.
test: venv chromium
	$(VENV)/bin/lint-imports --no-cache
	$(PY) -m pytest

# Both benchmarks run even when the first misses a target; the exit status says whether any did.
bench: venv
	@status=0; $(PY) benchmarks/run.py || status=1; $(PY) benchmarks/bench_sweep.py || status=1; exit $$status

clean:
	rm -rf $(VENV) build dist results
