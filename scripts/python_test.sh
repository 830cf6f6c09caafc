#!/usr/bin/env bash
# Builds the Python package (python/, PyO3 + maturin) into a virtual environment and runs its
# tests: every binding against cv2 byte for byte on real images, against `vv`'s own results,
# bad input, and the Ray batch evaluation on a local 2-worker cluster.
#
# Needs: python3 (>= 3.9) with venv, the Rust toolchain, network access for pip (maturin,
# numpy, pytest, opencv-python-headless, ray[data], pyarrow, pandas). The `vv` binary
# (target/release/vv) must be built first (scripts/test.sh does). Environment: VV_PY_VENV
# (default target/py-venv), and the VV_REQUIRE_* / VV_DATA_DIR of scripts/test.sh.
set -euo pipefail
cd "$(dirname "$0")/.."

venv="${VV_PY_VENV:-$PWD/target/py-venv}"
if [ ! -x "$venv/bin/python" ]; then
    if ! python3 -m venv "$venv" 2>/dev/null; then
        echo "python_test.sh: installing python3-venv"
        sudo=""
        [ "$(id -u)" -eq 0 ] || sudo="sudo"
        $sudo apt-get update -qq
        DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends python3-venv python3-dev
        python3 -m venv "$venv"
    fi
fi
"$venv/bin/python" -m pip install -q --upgrade pip
# The crates build into the workspace's target/ (shared with cargo's own builds).
CARGO_TARGET_DIR="$PWD/target" "$venv/bin/python" -m pip install -q "./python[test,batch]"
export VV_REQUIRE_CLI="${VV_REQUIRE_CLI:-1}" VV_REQUIRE_RAY="${VV_REQUIRE_RAY:-1}"
# Run from outside the source tree so the installed package (with its native module) is the
# one imported, not python/vehicle_vision.
cd python/tests
"$venv/bin/python" -m pytest -q -p no:cacheprovider .
