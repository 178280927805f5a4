# The two commands of the README:
#   make demo   set up .venv and run the end-to-end demo on built-in defaults (gearte-demo)
#   make test   set up .venv and run the test suite (what CI runs, via .ci/run)
# and one for a release:
#   make wheel-flow WHEEL_PYTHON=python3.10   the README's commands from the wheel on that Python
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip install -c constraints.txt
# where `make venv` takes torch from first: PyTorch's index of CPU builds (PyPI's Linux torch wheels are
# the CUDA build with its nvidia-* packages, ~5 GB). Where it cannot be reached (it fails within seconds:
# no retries), torch comes from pip's configured index like everything else; TORCH_INDEX= skips the step.
TORCH_INDEX ?= https://download.pytorch.org/whl/cpu

.PHONY: demo test venv system-deps benchmarks wheel-flow clean

$(VENV)/.installed: pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(if $(TORCH_INDEX),$(PIP) -q --retries 0 --timeout 15 torch --index-url $(TORCH_INDEX) 2>$(VENV)/torch-index.log \
		|| echo "make venv: no torch from $(TORCH_INDEX) (pip's words in $(VENV)/torch-index.log); taking it from pip's index")
	$(PIP) -q -e '.[all]'
	@if $(PY) -m pip list 2>/dev/null | grep -i '^nvidia-'; then \
		echo "make venv: pip installed the CUDA build of torch (the nvidia-* packages above): no CPU build of" \
		     "torch 2.13.0 for this Python was found. Run rm -rf $(VENV), then make venv again where" \
		     "https://download.pytorch.org/whl/cpu is reachable (or TORCH_INDEX=<a mirror of it>)" >&2; exit 1; fi
	touch $@

venv: $(VENV)/.installed

# ecospy's ecos host needs Debian's libtbb12 (with libtbbmalloc2, libtbbbind-2-5, libhwloc15); the native
# FMUs' win64 checks need the mingw-w64 cross compiler (objdump, and compiling the sources) and wine64
# (running the win64 binaries); installed where we run as root on a system with apt-get (as CI does).
# Without them those tests skip, saying why.
system-deps:
	@if [ "$$(id -u)" = "0" ] && command -v apt-get >/dev/null && ! ldconfig -p | grep -q libtbb.so.12; then \
		(apt-get update -qq && apt-get install -y -qq --no-install-recommends libtbb12) || echo "libtbb12 not installed: ecos tests will skip"; \
	fi
	@if [ "$$(id -u)" = "0" ] && command -v apt-get >/dev/null && ! command -v x86_64-w64-mingw32-gcc >/dev/null; then \
		(apt-get update -qq && apt-get install -y -qq gcc-mingw-w64-x86-64) || echo "mingw-w64 not installed: win64 build tests will skip"; \
	fi
	@if [ "$$(id -u)" = "0" ] && command -v apt-get >/dev/null && ! command -v wine64 >/dev/null && [ ! -x /usr/lib/wine/wine64 ]; then \
		(apt-get update -qq && apt-get install -y -qq --no-install-recommends wine64) || echo "wine64 not installed: win64 run tests will skip"; \
	fi

demo: venv
	$(VENV)/bin/gearte-demo

# the suite on every core up to 4 (pytest-xdist; --dist loadfile: a test file's tests on one worker, so a
# module-scoped fixture is built once); `$(PY) -m pytest tests/test_x.py` runs one file in one process
test: venv system-deps
	$(PY) -m pytest -q --numprocesses auto --maxprocesses 4 --dist loadfile

benchmarks: venv
	for b in benchmarks/*.py; do $(PY) $$b || exit 1; done

# The README flow from the wheel, as a user installs it on WHEEL_PYTHON (default: PYTHON): the wheel
# built from this checkout's tracked files, installed with `pip install -c constraints.txt 'gearte-*.whl[cosim,ml]'`
# into a fresh venv under a fresh HOME (no pip cache: every dependency downloaded; where no local CPU
# torch wheel exists that is PyPI's CUDA build, ~5 GB, a few minutes), then tests/test_readme_flow.py
# runs every README command against that install in an empty folder. Not part of `make test` (CI).
WHEEL_PYTHON ?= $(PYTHON)
FLOW := $(CURDIR)/build/wheel-flow-$(notdir $(WHEEL_PYTHON))
wheel-flow: venv
	rm -rf $(FLOW) && mkdir -p $(FLOW)/home $(FLOW)/dist $(FLOW)/src
	git ls-files -z | xargs -0 cp --parents -t $(FLOW)/src
	cd $(FLOW)/src && $(CURDIR)/$(PY) -m pip wheel -q --no-deps --no-build-isolation -w $(FLOW)/dist .
	cd $(FLOW)/home && HOME=$(FLOW)/home $(WHEEL_PYTHON) -m venv $(FLOW)/venv
	cd $(FLOW)/home && HOME=$(FLOW)/home $(FLOW)/venv/bin/python -m pip install -q --no-cache-dir \
		-c $(CURDIR)/constraints.txt "$$(ls $(FLOW)/dist/gearte-*.whl)[cosim,ml]"
	@$(FLOW)/venv/bin/python -c "import importlib.metadata as m, platform; print('wheel-flow: Python', \
		platform.python_version(), '- torch', m.version('torch'), 'with', sum(d.metadata['Name'].lower() \
		.startswith('nvidia-') for d in m.distributions()), 'nvidia-* packages')"
	GEARTE_FLOW_VENV=$(FLOW)/venv $(PY) -m pytest -q -p no:cacheprovider tests/test_readme_flow.py

clean:
	rm -rf build $(VENV) .pytest_cache
