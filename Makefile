# kinect-nav: the two commands a fresh clone needs are `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: run test bench soak clean distclean config-template

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,openni2]'
	touch $(STAMP)

## The bench demo: a synthetic greenhouse drive, the daemon against a mock controller.
run: $(STAMP)
	$(PY) -m kinect_nav.demo

## The test suite (fakes by default; the real libraries where installed).
test: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	$(PY) benchmarks/bench_detect.py
	$(PY) benchmarks/bench_link.py

soak: $(STAMP)
	$(PY) benchmarks/soak.py

config-template: $(STAMP)
	$(VENV)/bin/kinect-nav config template > config/default.yaml

clean:
	rm -rf demo out .pytest_cache .hypothesis
distclean: clean
	rm -rf $(VENV)
