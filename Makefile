VENV ?= .venv
# The interpreter the venv is made from (`make PYTHON=/path/to/python3 demo` to choose): by default
# the distribution's own /usr/bin/python3 when it is 3.11 or newer, else the first python3 on PATH.
# Debian and Ubuntu build theirs with PGO and LTO; a pyenv or source build without
# --enable-optimizations (the one first on this project's machine's PATH) runs the lockstep loop
# about 1.4 times slower (docs/benchmarks.md, "The interpreter").
PYTHON ?= $(shell /usr/bin/python3 -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null \
	&& echo /usr/bin/python3 || echo python3)
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	# MAVProxy is the tests' outside MAVLink peer; headless it needs only pymavlink, pyserial, numpy,
	# pynmeagps and defusedxml, so its 1 GB of map and GUI extras (vtk, opencv) are left out
	$(PY) -m pip install --quiet --no-deps 'MAVProxy==1.8.75'
	touch $(STAMP)

demo: $(STAMP)
	MPLBACKEND=Agg $(VENV)/bin/hil sim

# three processes: the tests marked realtime one after another on one of them, the others shared by
# the other two (tests/conftest.py); the realtime ones mostly wait on the wall clock
test: $(STAMP)
	MPLBACKEND=Agg $(PY) -m pytest -n 3 --dist loadgroup

clean:
	rm -rf $(VENV) build *.egg-info
