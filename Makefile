# The README's commands: `make demo` (main job) and `make test` (whole test suite);
# `make test-fast` (unit tier) and `make lint` (ruff, mypy) for quick checks while changing code;
# `make docs` regenerates the generated parts of docs/ (docs/setup.md).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: venv demo test test-fast lint bench bench-peers docs ros2 clean

venv: $(STAMP)

# Re-installs only when the packaging files change.
$(STAMP): setup.py setup.cfg package.xml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,lint]'
	$(BIN)/python -m pip install --quiet -e '.[fast]' || echo "numba did not install: the QP is assembled by numpy (slower)"
	$(BIN)/python -m pip install --quiet -e '.[solvers]' || echo "quadprog or piqp did not install: qp.solver quadprog / piqp unavailable (hrpqp bench --solvers skips them)"
	$(BIN)/python -c "$$WARM_UP"
	touch $(STAMP)

# A controller constructed once: numba compiles the QP kernels (controller/qp/kernels.py) into its disk
# cache here, once, rather than in the first controller process (about 11 s on a 2-core machine).
define WARM_UP
import hrp_qp_control as h
robot = h.RobotDescription.load()
config = h.ControllerConfig.defaults()
for sole in robot.soles:
    config.add_contact(sole)
h.WholeBodyController(robot, config)
endef
export WARM_UP

demo: $(STAMP)
	$(BIN)/hrpqp demo

# With .ros2/ unpacked (make ros2) and no ROS sourced already, the suite runs with that Jazzy.
test: $(STAMP)
	bash -c 'if [ -z "$${ROS_DISTRO:-}" ] && [ -f $(ROS2_SETUP) ]; then $(WITH_ROS2); fi; $(BIN)/python -m pytest test'

test-fast: $(STAMP)
	$(BIN)/python -m pytest test -m unit -q

# Checks only: the formatter's changes are applied by `ruff format` run by hand.
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/hrpqp bench

# Reference pages into docs/. The API reference: docs/api/index.html, from the docstrings of the
# names `hrp_qp_control` exports (pdoc, the docs extra; Google-style docstrings).
# Then the generated pages: docs/parameters.md, the hrpqp reference of docs/commands.md and the
# measured tables, from the committed JSON they name (docs/setup.md).
docs: $(STAMP)
	$(BIN)/python -c "import pdoc" 2>/dev/null || $(BIN)/python -m pip install --quiet -e '.[docs]'
	$(BIN)/pdoc --docformat google --no-show-source --no-search -o docs/api hrp_qp_control '!hrp_qp_control\.'
	$(BIN)/python -m hrp_qp_control.cli.docs

# The peer controllers of `hrpqp bench --peers`, in their own venvs under .venv-peers/.
bench-peers:
	bash hrp_qp_control/experiments/bench/peers/setup_peers.sh

# ROS 2 Jazzy from the tarball (if present) into .ros2/, with its run-time needs: apt packages
# when root, the Python ones into the venv. Then `make test` runs the suite with it sourced.
ROS2_TARBALL ?= ../shared/ros2/ros2-jazzy-min-bookworm-py311.tar.xz
ROS2_SETUP := .ros2/ros2-jazzy-min/setup.bash
ros2: $(STAMP)
	@test -f $(ROS2_TARBALL) || { echo "no ROS 2 tarball at $(ROS2_TARBALL) (set ROS2_TARBALL=...)"; exit 1; }
	test -f $(ROS2_SETUP) || { mkdir -p .ros2 && tar -C .ros2 -xJf $(ROS2_TARBALL); }
	if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	  dpkg -s libyaml-0-2 libpython3.11 >/dev/null 2>&1 || { apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends libyaml-0-2 libpython3.11; }; fi
	$(BIN)/python -m pip install --quiet lark netifaces argcomplete catkin_pkg psutil packaging PyYAML \
	  colcon-bash colcon-package-selection
	bash -c '$(WITH_ROS2) && python -c "import rclpy" && ros2 pkg prefix rclpy >/dev/null' && echo "ROS 2 ready: $(WITH_ROS2)"

# the venv first on PATH: the ros2 scripts run the first python3 there
WITH_ROS2 := source $(BIN)/activate && source $(ROS2_SETUP)
clean:
	rm -rf $(VENV) build install log .pytest_cache .ros2
