# One-command set-up: `make demo` and `make test` install what is missing (Debian ROS Noetic
# packages, a venv with the pinned requirements, a catkin workspace in .ws/) and then run.
# Every step is guarded by a stamp so that a second run with nothing changed is quick.
SHELL := /bin/bash
ROOT := $(CURDIR)
VENV := $(ROOT)/.venv
WS := $(ROOT)/.ws
STAMPS := $(ROOT)/.stamps
PYTHON := $(VENV)/bin/python
ENV := source $(ROOT)/env.sh &&

APT_PACKAGES := build-essential cmake python3-venv python3-dev \
	ros-core-dev catkin catkin-lint ros-message-generation ros-message-runtime \
	python3-rospy python3-rostest python3-rosbag python3-roslaunch rosbash \
	python3-rostopic python3-rosnode python3-rosparam python3-rosmsg \
	python3-std-msgs python3-geometry-msgs python3-nav-msgs python3-sensor-msgs \
	python3-visualization-msgs python3-diagnostic-msgs python3-diagnostic-updater \
	python3-dynamic-reconfigure libdynamic-reconfigure-config-init-mutex-dev python3-tf2-ros python3-tf2-msgs \
	ros-robot-state-publisher python3-roslz4 \
	ros-std-msgs ros-geometry-msgs ros-nav-msgs ros-sensor-msgs ros-visualization-msgs \
	ros-diagnostic-msgs

BUILD_INPUTS := CMakeLists.txt package.xml setup.py $(wildcard msg/*.msg cfg/*.cfg) \
	$(wildcard workspace/*/package.xml workspace/*/CMakeLists.txt workspace/*/msg/*.msg)
# Packages of workspace/ go into the catkin workspace where the system lacks them (Debian has no
# ackermann_msgs; a car has ros-noetic-ackermann-msgs, which is then used instead).
SYSTEM_ACKERMANN := $(firstword $(wildcard /usr/share/ackermann_msgs/package.xml /opt/ros/*/share/ackermann_msgs/package.xml))
PY_SOURCES := src scripts test bench tools bin/kmdkl-racing .ci/absent_modules.py

.PHONY: all setup build test test-rostests test-unit test-car-env lint unit docs docs-check car-env car-wheels demo models bench clean

all: build

setup: $(STAMPS)/apt $(STAMPS)/venv

$(STAMPS)/apt: Makefile
	@missing=$$(for p in $(APT_PACKAGES); do \
		dpkg-query -W -f='$${Status}\n' $$p 2>/dev/null | grep -q '^install ok installed' || echo $$p; done); \
	if [ -n "$$missing" ]; then \
		echo "Installing Debian packages:" $$missing; \
		SUDO=$$([ "$$(id -u)" = 0 ] || echo sudo); \
		$$SUDO apt-get update -q && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -q --no-install-recommends $$missing; \
	fi
	@mkdir -p $(STAMPS) && touch $@

$(STAMPS)/venv: requirements.txt requirements-docs.txt $(STAMPS)/apt
	@[ -x $(PYTHON) ] || /usr/bin/python3 -m venv --system-site-packages $(VENV)
	$(PYTHON) -m pip install -qq --disable-pip-version-check -r requirements.txt -r requirements-docs.txt
	@touch $@

build: $(WS)/.built

$(WS)/.built: $(BUILD_INPUTS) $(STAMPS)/venv
	@mkdir -p $(WS)/src
	@ln -sfn $(ROOT) $(WS)/src/kmdkl_racing
	@if [ -z "$(SYSTEM_ACKERMANN)" ]; then ln -sfn $(ROOT)/workspace/ackermann_msgs $(WS)/src/ackermann_msgs; \
	else rm -f $(WS)/src/ackermann_msgs; fi
	cd $(WS) && catkin_make -DPYTHON_EXECUTABLE=$(PYTHON) -DCATKIN_ENABLE_TESTING=ON \
		-DCMAKE_BUILD_TYPE=Release > $(WS)/build.log 2>&1 || { tail -40 $(WS)/build.log; exit 1; }
	@touch $@

lint: build
	$(ENV) vermin --target=3.8- --violations --no-tips --eval-annotations --backport dataclasses $(PY_SOURCES)
	$(ENV) catkin_lint --offline --strict -W1 --ignore missing_python_setup_dep $(ROOT)

# pytest on two workers (pytest-xdist): a module's tests on one worker, the whole-stack rostests one at
# a time, the longest work first (test/conftest.py says how).
PYTEST_XDIST := -n 2 --dist loadgroup --no-loadscope-reorder
# What runs beside the rostests (the ROS-free lanes of `make test`) runs niced: the rostests' nodes run
# at real time and get the CPU they need first; the rest takes what they leave.
BATCH := nice -n 10

# Every unit test and rostest, on two workers.
unit: build
	$(ENV) python -m pytest $(PYTEST_XDIST)

# The documentation site (docs/, mkdocs.yml): the generated reference pages written again from the code
# (tools/docs_pages.py), then built with --strict (a broken link, a missing page or a docstring the API
# reference cannot render fails) into out/site/ (open out/site/index.html).
docs: build
	$(ENV) python tools/docs_pages.py && NO_MKDOCS_2_WARNING=1 mkdocs build --strict --quiet

# What `make test` checks of it: the generated pages are current, and the strict build passes.
docs-check: build
	$(ENV) python tools/docs_pages.py --check && NO_MKDOCS_2_WARNING=1 mkdocs build --strict --quiet

# The cars' environment (requirements-car.txt): the ROS-free unit tests under the car pins in
# .venv-car/, and the torch-free modules under Python 3.8 in .venv-car38/ where an interpreter is
# found (.ci/car-env says what stands in for the car's builds). Skipped, saying so, when nothing
# it depends on changed since it passed. Needs only the apt set-up (python3-venv), not the build.
car-env: $(STAMPS)/apt
	.ci/car-env test

# Every car pin has a cp38 aarch64 wheel on PyPI or is marked as built from source (network, not in `test`).
car-wheels:
	.ci/car-env wheels

# `make test`: three lanes at once (make -j4, each lane's output printed when the lane ends):
#   test-rostests  every rostest (pytest -m ros, two workers: the whole-stack ones one at a time, the
#                  single-node and one-car ones beside them), at normal priority: they run at real time;
#   test-unit      lint and the docs check, then (niced) every other test (pytest -m "not ros", two
#                  workers);
#   test-car-env   `make car-env`, its tests niced: the ROS-free tests again under the cars' pins (its
#                  venvs are built while the main venv and the workspace are).
# The same tests, checks and pins as `make unit` then `make car-env`; nothing is left out. Timings:
# docs/getting-started.md ("make test").
test:
	@$(MAKE) --no-print-directory -j4 --output-sync=target test-rostests test-unit test-car-env

test-rostests: build
	$(ENV) python -m pytest -m ros $(PYTEST_XDIST)

test-unit: lint docs-check
	$(ENV) $(BATCH) python -m pytest -m "not ros" $(PYTEST_XDIST)

test-car-env: $(STAMPS)/apt
	CAR_TEST_NICE=10 .ci/car-env test

demo: build
	$(ENV) kmdkl-racing demo --out $(ROOT)/out/demo

# The default models from scratch: the two training datasets (config/datasets.yaml), then every
# learned predictor trained on both, pooled (config/predictor.yaml). Long: runs niced.
models: build
	$(ENV) nice -n 10 kmdkl-racing make-models

bench: build
	$(ENV) python bench/mpcc.py && python bench/predict.py && python bench/estimator.py

clean:
	rm -rf $(WS) $(STAMPS) out
