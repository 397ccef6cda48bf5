VENV ?= .venv
# The interpreter the venv is made from: `make PYTHON=/path/to/python3 demo` to choose another.
# Its build matters less than it seems: Debian's PGO+LTO python3.11 runs a pure-Python loop 1.5x
# as fast as this project's machine's pyenv 3.11.7, the lockstep loop only 1.06x (docs/benchmarks.md).
PYTHON ?= python3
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
