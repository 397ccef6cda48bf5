VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test bench clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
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
