# kinect-nav: the two commands a fresh clone needs are `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: run test bench accuracy casts soak drive-test clean distclean config-template

# the synthetic suite the benchmarks and the accuracy report run on (generated once)
SUITE      := out/suite
SUITE_SEED ?= 29

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,openni2,ros,foxglove]'
	touch $(STAMP)

## The bench demo: a synthetic greenhouse drive, the daemon against a mock controller.
run: $(STAMP)
	$(PY) -m kinect_nav.demo

## The test suite (fakes by default; the real libraries where installed).
test: $(STAMP)
	$(PY) -m pytest -q

$(SUITE)/suite.json: | $(STAMP)
	$(VENV)/bin/kinect-nav synth $(SUITE) --suite --seed $(SUITE_SEED)

## Speed: detector per stage on one thread over the suite, then the motor link round trip.
bench: $(STAMP) $(SUITE)/suite.json
	$(PY) benchmarks/bench_detect.py $(SUITE) --repeat 3
	$(PY) benchmarks/bench_link.py

# accuracy protocol (docs/accuracy.md): the detector is tuned only on the named tuning seeds there;
# it is reported on randomised suites whose seeds were drawn after the last detector change
HELDOUT_SEEDS ?= 9341 9342 9343 9344 9345 9346
# synth flags of the held-out suites: rounds up to 37 were drawn before the lamps and the fogged
# lens (--no-lamps --no-fog makes them again), rounds 38-39 before the fog (--no-fog)
HELDOUT_SYNTH_FLAGS ?=
HELDOUT_N     ?= 30
HELDOUT       := $(foreach s,$(HELDOUT_SEEDS),out/heldout/random-$(s))

out/heldout/random-%/suite.json: | $(STAMP)
	$(VENV)/bin/kinect-nav synth out/heldout/random-$* --random $(HELDOUT_N) --seed $* $(HELDOUT_SYNTH_FLAGS)

## Accuracy: per family on the held-out randomised suites, against the depth-only and colour-only
## baselines, with the reliability table and plot; then the named suite (docs/accuracy.md).
accuracy: $(STAMP) $(SUITE)/suite.json $(foreach d,$(HELDOUT),$(d)/suite.json)
	$(VENV)/bin/kinect-nav eval $(HELDOUT) --compare --out out/accuracy-heldout.json --plot out/reliability.png
	$(VENV)/bin/kinect-nav eval $(SUITE) --out out/accuracy-named.json

## The held-out suites under colour casts of the light or the camera (docs/accuracy.md, round 21).
casts: $(STAMP) $(foreach d,$(HELDOUT),$(d)/suite.json)
	$(PY) benchmarks/colour_casts.py $(HELDOUT) --work out/casts --json out/casts-heldout.json

## An hour of simulated driving: memory growth, watchdog pings, latency (docs/performance.md).
soak: $(STAMP)
	$(PY) benchmarks/soak.py --minutes 60

## Closed loop: the daemon drives a simulated robot down 8 m rows from an off-centre start (docs/sim.md).
drive-test: $(STAMP)
	$(PY) benchmarks/drive_test.py --out out/drive-test

config-template: $(STAMP)
	$(VENV)/bin/kinect-nav config template > config/default.yaml

clean:
	rm -rf demo out .pytest_cache .hypothesis
distclean: clean
	rm -rf $(VENV)
