# Bite-transfer stack: the two commands are `make demo` and `make test`.
# Both run `make setup` first, which is idempotent (stamps skip work already done).

SHELL := /bin/bash
.SHELLFLAGS := -eo pipefail -c
ROOT := $(abspath $(dir $(lastword $(MAKEFILE_LIST))))
VENV := $(ROOT)/.venv
PY := $(VENV)/bin/python
ENV := source $(ROOT)/env.sh
APT_PACKAGES := libusb-1.0-0 libgl1 libgomp1 chromium
WS := $(ROOT)/ros2_ws
WS_SOURCES := $(shell find $(WS)/src -name package.xml -o -name setup.py -o -name setup.cfg \
                -o -name CMakeLists.txt -o -name '*.msg' -o -name '*.srv' -o -name '*.action' \
                -o -path '*/config/*.yaml' 2>/dev/null)
PYTEST_DIRS := $(wildcard $(WS)/src/*/test) $(ROOT)/tests
DEMO_OUT ?= $(ROOT)/demo_out
BENCH_PLAN ?= /tmp/bite_transfer_bench_plan.json

.PHONY: setup apt venv build test lint pytest test-control-graph test-realtime test-perception test-feeding test-web demo bench bench-perception clean

setup: apt $(VENV)/.requirements.stamp $(WS)/install/.build.stamp $(VENV)/bin/bite-transfer

# Debian packages (open3d needs libusb; OpenGL/OpenMP runtimes for open3d/torch; chromium: the browser of
# the web app's Playwright test).
apt: $(VENV)/.apt.stamp
$(VENV)/.apt.stamp:
	@missing=""; for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "setup: installing Debian packages:$$missing"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi
	@mkdir -p $(VENV) && touch $@

$(VENV)/bin/activate:
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

# Python pins (requirements.txt, then requirements-nodeps.txt without dependencies), then the CMake export-path fix for the ROS wheels.
$(VENV)/.requirements.stamp: $(ROOT)/requirements.txt $(ROOT)/requirements-nodeps.txt $(VENV)/bin/activate \
                             $(ROOT)/scripts/fix_cmake_paths.py
	@echo "setup: installing pinned Python packages into .venv (first run: a few minutes)"
	$(PY) -m pip install --progress-bar off -q -r $(ROOT)/requirements.txt
	$(PY) -m pip install --progress-bar off -q --no-deps -r $(ROOT)/requirements-nodeps.txt
	$(PY) $(ROOT)/scripts/fix_cmake_paths.py
	touch $@

# colcon build of the workspace (symlink install: Python edits need no rebuild).
$(WS)/install/.build.stamp: $(VENV)/.requirements.stamp $(WS_SOURCES)
	@echo "setup: colcon build of ros2_ws"
	$(ENV) && cd $(WS) && colcon build --symlink-install --event-handlers console_cohesion- status- \
	  2> >(grep -v "doesn't contain any 'local_setup" >&2)
	touch $@

# The project CLI, a console command inside .venv.
$(VENV)/bin/bite-transfer: $(ROOT)/scripts/bite-transfer.in $(VENV)/.requirements.stamp
	sed "s|@ROOT@|$(ROOT)|g" $< > $@ && chmod +x $@

build: setup

lint: setup
	$(ENV) && ruff check $(ROOT)
	$(ENV) && cd $(ROOT) && lint-imports --config $(ROOT)/pyproject.toml --no-cache --no-logo

pytest: setup
	$(ENV) && python -m pytest -m "not realtime" $(PYTEST_DIRS)

# The control graph's system tests alone (issue 11: the whole graph under SCHED_FIFO, about 5 min): both
# profiles of the streams' timeouts, bringup's (part of `make test`) and the nodes' 50 ms defaults.
test-control-graph: setup
	$(ENV) && python -m pytest -m control_graph $(ROOT)/tests/test_control_graph.py

# What needs a host that keeps the graph's 50 ms stream deadlines (left out of `make test`: on two cores
# the kernel's real-time throttle silences the SCHED_FIFO graph for up to 50 ms; tests/test_control_graph.py).
test-realtime: setup
	$(ENV) && python -m pytest -m realtime $(PYTEST_DIRS)

# The perception nodes' tests alone (issue 12: the libraries, the nodes against fake_hardware, the active
# views through the control graph; about 5 min).
test-perception: setup
	$(ENV) && python -m pytest $(WS)/src/bite_transfer_perception/test $(ROOT)/tests/test_perception_nodes.py \
	  $(ROOT)/tests/test_perception_graph.py

# The feeding demo as a system test alone (issue 13: the whole graph feeds a carrot; about 4 min; `make test`
# runs it too).
test-feeding: setup
	$(ENV) && python -m pytest -m feeding_demo $(ROOT)/tests/test_feeding_graph.py

# The web app in a real browser against the feeding graph alone (issue 16; about 4 min; `make test` runs it too).
test-web: setup
	$(ENV) && python -m pytest $(ROOT)/tests/test_web_app.py $(WS)/src/bite_transfer_bringup/test/test_web.py

test: setup
	@echo "== ruff ==" && $(ENV) && ruff check $(ROOT)
	@echo "== import-linter (layers, independence, no cycles: pyproject.toml) ==" && $(ENV) && \
	  cd $(ROOT) && lint-imports --config $(ROOT)/pyproject.toml --no-cache --no-logo
	@echo "== pytest ==" && $(ENV) && python -m pytest -m "not realtime" $(PYTEST_DIRS)

demo: setup
	$(ENV) && bash $(ROOT)/scripts/demo.sh $(DEMO_OUT)

bench: setup
	$(ENV) && python -m bite_transfer_planner.bench.sampling && python -m bite_transfer_planner.bench.comfort \
	  && python -m bite_transfer_planner.bench.plan && python -m bite_transfer_planner.ros.bench_service --reference \
	  && bite-transfer plan --food carrot --preset vertical --method ce --seed 0 --json $(BENCH_PLAN) \
	  && python -m bite_transfer_control.bench_control --plan $(BENCH_PLAN) \
	  && python -m bite_transfer_control.ros.bench_fake_hardware --seconds 10

# The perception accuracy and speed against the fake hardware (about 7 min; writes docs/results/perception.*).
bench-perception: setup
	$(ENV) && python -m bite_transfer_bringup.perception_bench --out $(ROOT)/docs/results

clean:
	rm -rf $(WS)/build $(WS)/install $(WS)/log
