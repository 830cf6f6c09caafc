#!/usr/bin/env bash
# One command for a machine with a hardware GPU (issue 18): the test suite on that adapter
# (VV_REQUIRE_GPU=1: a missing Vulkan adapter fails), then `vv bench` and the criterion
# benches of every family and pipeline frame, into one markdown report with the adapter named.
#
#   scripts/gpu_bench.sh [OUT_DIR]        (default: target/gpu-bench; $OUT when set)
#
# Environment:
#   GPU_BENCH_TESTS=0      skip the test suite (benches only)
#   GPU_BENCH_BENCHES=a,b  only these criterion benches (default: every file in benches/)
#   GPU_BENCH_BUDGET_MS    `vv bench` time budget a measurement (default 200)
#   GPU_BENCH_VV_ARGS      more `vv bench` flags, e.g. "--kernel filter --sizes 1920x1080"
#   VV_ALLOW_SOFTWARE_GPU=1  run on a software adapter (lavapipe, llvmpipe) all the same, to
#                          try the script on a machine without a GPU; the report says so
#
# Criterion runs short (0.3 s warm-up, 1 s a measurement, 10 samples) so that the whole run
# fits in minutes; `cargo bench` alone gives the full statistics.
set -euo pipefail
cd "$(dirname "$0")/.."

out="${1:-${OUT:-target/gpu-bench}}"
mkdir -p "$out"
report="$out/report.md"

# A hardware adapter, not lavapipe: leave the system's Vulkan drivers alone.
unset VK_DRIVER_FILES VK_ICD_FILENAMES
export VV_REQUIRE_GPU=1

cargo build --release --workspace --all-targets 2>&1 | tail -n 3
./target/release/vv info > "$out/info.txt" 2>&1 || true
adapter=$(grep -m1 -E '\[vulkan' "$out/info.txt" | sed -E 's/^ +//' || true)
if [ -z "$adapter" ]; then
    echo "gpu_bench: no Vulkan adapter (vv info):" >&2
    cat "$out/info.txt" >&2
    exit 1
fi
software=0
if echo "$adapter" | grep -qiE 'SoftwareGpu|llvmpipe|lavapipe|swiftshader|warp'; then
    software=1
    if [ "${VV_ALLOW_SOFTWARE_GPU:-0}" != "1" ]; then
        echo "gpu_bench: the Vulkan adapter is a software rasteriser ($adapter);" \
            "set VV_ALLOW_SOFTWARE_GPU=1 to run on it all the same" >&2
        exit 1
    fi
fi

{
    echo "# vehicle-vision on $(hostname): $(date -u +%Y-%m-%dT%H:%MZ)"
    echo
    echo "- Vulkan adapter: \`$adapter\`"
    [ "$software" = 1 ] && echo "- **a software adapter: not a GPU figure**"
    echo "- commit: \`$(git rev-parse --short HEAD 2>/dev/null || echo unknown)\`," \
        "$(nproc) host threads, $(rustc --version)"
    echo
    echo '```'
    cat "$out/info.txt"
    echo '```'
} > "$report"

if [ "${GPU_BENCH_TESTS:-1}" != "0" ]; then
    start=$(date +%s)
    set +e
    cargo test --release --workspace > "$out/tests.log" 2>&1
    rc=$?
    set -e
    passed=$(grep -E '^test result:' "$out/tests.log" | awk '{p += $4} END {print p + 0}')
    failed=$(grep -E '^test result:' "$out/tests.log" | awk '{f += $6} END {print f + 0}')
    {
        echo
        echo "## Tests (VV_REQUIRE_GPU=1)"
        echo
        echo "exit $rc: $passed passed, $failed failed in $(( $(date +%s) - start )) s" \
            "(log: tests.log)"
        grep -E '^test .* FAILED$|^---- ' "$out/tests.log" | head -n 40 | sed 's/^/    /' || true
    } >> "$report"
fi

{
    echo
    echo "## vv bench (every backend, MPix/s)"
    echo
    # shellcheck disable=SC2086
    ./target/release/vv bench --budget-ms "${GPU_BENCH_BUDGET_MS:-200}" ${GPU_BENCH_VV_ARGS:-} \
        2> "$out/vv_bench.log"
} >> "$report"

benches="${GPU_BENCH_BENCHES:-$(ls benches/*.rs | xargs -n1 basename | sed 's/\.rs$//' | paste -sd, -)}"
{
    echo
    echo "## Criterion (median time an iteration)"
    echo
    echo "| bench | case | time |"
    echo "|---|---|---|"
} >> "$report"
for b in ${benches//,/ }; do
    cargo bench --bench "$b" -- --warm-up-time 0.3 --measurement-time 1 --sample-size 10 \
        --noplot > "$out/bench_$b.log" 2>&1 || echo "| $b | (failed: bench_$b.log) | |" >> "$report"
    # Criterion's lines: "<id>  time:   [low median high]" (the id may be on the line before).
    awk -v b="$b" '
        /time:/ {
            id = $0; sub(/ +time:.*/, "", id); gsub(/^ +| +$/, "", id)
            if (id == "") id = prev
            t = $0; sub(/.*\[/, "", t); split(t, f, " ")
            printf "| %s | %s | %s %s |\n", b, id, f[3], f[4]
        }
        { if ($0 !~ /^ *$/) prev = $0; gsub(/^ +| +$/, "", prev) }
    ' "$out/bench_$b.log" >> "$report"
done

echo "gpu_bench: wrote $report"
