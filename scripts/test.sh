#!/usr/bin/env bash
# Runs every test of vehicle-vision on a fresh Debian/Ubuntu machine.
#
# Installs what the GPU tests need when it is missing — Mesa's lavapipe (software Vulkan) and
# Mesa's EGL/GL (llvmpipe, for the GL backend) — points the Vulkan loader at lavapipe alone,
# prints the adapters, then runs `cargo test --release --workspace` and the Python package's tests
# (scripts/python_test.sh: a venv under target/, `pip install ./python[test,batch]`, pytest).
# Environment: VV_REQUIRE_GPU=1 / VV_REQUIRE_GL=1 make a missing Vulkan / GL adapter fail the
# GPU tests instead of skipping them (VV_REQUIRE_GPU defaults to 1 once lavapipe is found); VV_DATA_DIR (default ../shared/data) holds the real
# images, and VV_REQUIRE_DATA=1 makes their absence fail; VV_SEED replays a random test.
set -euo pipefail
cd "$(dirname "$0")/.."

packages=(mesa-vulkan-drivers libvulkan1 libegl1 libegl-mesa0 libgl1-mesa-dri libgles2)
missing=()
for p in "${packages[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
    echo "test.sh: installing ${missing[*]}"
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

icd=$(ls /usr/share/vulkan/icd.d/lvp_icd.*.json 2>/dev/null | head -n 1 || true)
if [ -n "$icd" ]; then
    export VK_DRIVER_FILES="$icd" VK_ICD_FILENAMES="$icd"
    # lavapipe is there: a run with every GPU test skipped is a failure, not a pass
    # (VV_REQUIRE_GPU=0 turns that off).
    export VV_REQUIRE_GPU="${VV_REQUIRE_GPU:-1}"
fi
if [ -z "${XDG_RUNTIME_DIR:-}" ] || [ ! -d "${XDG_RUNTIME_DIR}" ]; then
    XDG_RUNTIME_DIR=$(mktemp -d)
    export XDG_RUNTIME_DIR
fi
chmod 700 "$XDG_RUNTIME_DIR" 2>/dev/null || true
export MESA_SHADER_CACHE_DIR="${MESA_SHADER_CACHE_DIR:-$PWD/target/mesa-shader-cache}"
export LP_NUM_THREADS="${LP_NUM_THREADS:-$(nproc)}"

cargo build --release --workspace --all-targets
./target/release/vv info
cargo test --release --workspace
# The Python package (python/): built by pip through maturin, then its tests
# (scripts/python_test.sh). VV_PYTHON=0 skips it.
if [ "${VV_PYTHON:-1}" != "0" ]; then
    bash scripts/python_test.sh
fi
