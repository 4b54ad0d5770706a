#!/usr/bin/env bash
# Sets up the benchmark peers, each in its own venv under <repo>/.venv-peers/:
#   placo: PyPI placo 0.10.x (it pins pinocchio 3.8.0, so it cannot share our process), mujoco, numpy.
#   tsid:  pin 4.1.0, mujoco, and tsid 1.10.0 rebuilt from its source packages (libtsid + tsid)
#          against pin 4.1.0: the PyPI tsid wheel aborts with pin 4.1.0 (malloc assertion in
#          RobotWrapper), a source build against the installed pinocchio does not.
# Idempotent: a venv whose smoke test passes is left as it is; built wheels are kept in
# .venv-peers/wheels so a rerun installs them instead of compiling again.
# Usage: setup_peers.sh [placo] [tsid]   (both when none is named)
set -euo pipefail

HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
ROOT=$(cd "$HERE/../../../.." && pwd)
PEERS="$ROOT/.venv-peers"
WHEELS="$PEERS/wheels"
MODEL="$ROOT/models/hrp5p_like.xml"
PYTHON=${PYTHON:-python3}
export CMAKE_BUILD_PARALLEL_LEVEL=${CMAKE_BUILD_PARALLEL_LEVEL:-$(nproc)}
export CMEEL_JOBS=${CMEEL_JOBS:-$(nproc)}  # cmeel's own build parallelism (4 by default)

MUJOCO_SPEC="mujoco==4.0.*"
PLACO_SPEC="placo==0.10.*"
PIN_SPEC="pin==4.1.0"
TSID_VERSION="1.10.0"
# Build-time packages of libtsid/tsid: cmake config of pinocchio's deps, eiquadprog, and cmeel's builder.
TSID_BUILD_DEPS=("cmeel[build]" cmeel-eigen cmeel-urdfdom-headers jrl-cmakemodules eiquadprog)

say() { echo "setup_peers: $*"; }
fail() { echo "setup_peers: ERROR: $*" >&2; exit 1; }

command -v "$PYTHON" >/dev/null || fail "no '$PYTHON' interpreter (set PYTHON=...)"
[ -f "$MODEL" ] || fail "robot model not found at $MODEL"

# make_venv NAME: creates .venv-peers/NAME unless it has a python already.
make_venv() {
    local venv="$PEERS/$1"
    if [ -x "$venv/bin/python" ]; then
        say "$1: venv exists ($venv)"
    else
        say "$1: creating venv $venv"
        "$PYTHON" -m venv "$venv" || fail "$1: could not create venv with $PYTHON"
        "$venv/bin/python" -m pip install --quiet --upgrade pip || fail "$1: pip upgrade failed"
    fi
}

pip_in() {  # pip_in NAME ARGS...: pip of that venv, quiet
    local name=$1; shift
    "$PEERS/$name/bin/python" -m pip install --quiet "$@" || fail "$name: pip install $* failed"
}

placo_ok() {
    "$PEERS/placo/bin/python" - "$MODEL" <<'EOF' >/dev/null 2>&1
import sys, mujoco, numpy, pinocchio, placo
assert pinocchio.__version__.startswith("3.8"), pinocchio.__version__
mujoco.MjModel.from_xml_path(sys.argv[1])
EOF
}

# The smoke test is the crash the PyPI wheel has: a RobotWrapper on our MJCF model.
tsid_ok() {
    "$PEERS/tsid/bin/python" - "$MODEL" "$TSID_VERSION" <<'EOF' >/dev/null 2>&1
import sys
from importlib.metadata import version
import mujoco, numpy, pinocchio, tsid
assert pinocchio.__version__ == "4.1.0", pinocchio.__version__
assert version("tsid") == sys.argv[2], version("tsid")
model = pinocchio.buildModelFromMJCF(sys.argv[1])
robot = tsid.RobotWrapper(model, False)
form = tsid.InverseDynamicsFormulationAccForce("smoke", robot, False)
EOF
}

setup_placo() {
    make_venv placo
    if placo_ok; then
        say "placo: already set up, skipped"
        return
    fi
    say "placo: installing $PLACO_SPEC $MUJOCO_SPEC numpy"
    pip_in placo "$PLACO_SPEC" "$MUJOCO_SPEC" numpy
    placo_ok || fail "placo: installed but the smoke test fails (run it: $PEERS/placo/bin/python -c 'import placo, pinocchio')"
    say "placo: ready ($("$PEERS/placo/bin/python" -c 'import pinocchio; print("pinocchio", pinocchio.__version__)'))"
}

# build_wheel NAME: builds NAME==TSID_VERSION from its source package into $WHEELS unless there.
build_wheel() {
    local dist=$1
    if compgen -G "$WHEELS/${dist}-${TSID_VERSION}-*.whl" >/dev/null; then
        say "tsid: $dist $TSID_VERSION wheel already built, skipped"
        return
    fi
    say "tsid: building $dist $TSID_VERSION from source against $PIN_SPEC (a few minutes)"
    "$PEERS/tsid/bin/python" -m pip wheel --no-build-isolation --no-deps --no-binary "$dist" \
        "${dist}==${TSID_VERSION}" -w "$WHEELS" \
        || fail "tsid: source build of $dist failed (see the compiler output above)"
}

setup_tsid() {
    make_venv tsid
    if tsid_ok; then
        say "tsid: already set up, skipped"
        return
    fi
    say "tsid: installing $PIN_SPEC $MUJOCO_SPEC numpy and build deps: ${TSID_BUILD_DEPS[*]}"
    pip_in tsid "$PIN_SPEC" "$MUJOCO_SPEC" numpy "${TSID_BUILD_DEPS[@]}"
    mkdir -p "$WHEELS"
    build_wheel libtsid
    pip_in tsid --no-deps --force-reinstall "$WHEELS"/libtsid-"$TSID_VERSION"-*.whl
    build_wheel tsid
    pip_in tsid --no-deps --force-reinstall "$WHEELS"/tsid-"$TSID_VERSION"-*.whl
    tsid_ok || fail "tsid: built and installed but the smoke test fails (RobotWrapper on $MODEL)"
    say "tsid: ready (tsid $TSID_VERSION built against pinocchio 4.1.0)"
}

targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(placo tsid)
for target in "${targets[@]}"; do
    case "$target" in
        placo | tsid) ;;
        *) fail "unknown peer '$target' (known: placo tsid)" ;;
    esac
done
mkdir -p "$PEERS"
for target in "${targets[@]}"; do
    "setup_$target"
done
say "done: ${targets[*]} in $PEERS"
