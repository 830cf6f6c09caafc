#!/usr/bin/env bash
# The long generated-input run of issue 25: each property of tests/robustness.rs on its own
# with PROPTEST_CASES cases (default 100,000), one after another on one test thread, with
# its time and peak RSS. Resumable: a property already passed at that case count in the
# results file is skipped, so the run can be spread over several sittings.
#
#   scripts/robustness_long.sh [PROPERTY...]        (default: every *_any_* property)
#
#   PROPTEST_CASES   cases a property (default 100000)
#   RESULTS          the results table (default target/robustness-long.md)
#   PROPTEST_RNG_SEED  proptest's seed (default: a random one): a long run split into parts
#                    with different seeds covers different cases, each part its own row
#                    (`25000 (seed 1)`), e.g. a slow property spread over several sittings
#   MEM_LIMIT_KB     virtual memory limit of each property (default 16000000): a property
#                    that allocates without bound fails with its case on stderr instead of
#                    taking the machine down
#
# A property's output goes to target/robustness-long/PROPERTY.log (PROPERTY.seedN.log for a
# seeded part). GPU comparisons run on
# whatever adapters the machine has (lavapipe and GL in CI's image); set VV_REQUIRE_GPU=1
# to fail where none is found. Needs GNU time (/usr/bin/time).
set -uo pipefail
cd "$(dirname "$0")/.."
cases=${PROPTEST_CASES:-100000}
label=$cases
if [ -n "${PROPTEST_RNG_SEED:-}" ]; then
    label="$cases (seed $PROPTEST_RNG_SEED)"
fi
results=${RESULTS:-target/robustness-long.md}
limit=${MEM_LIMIT_KB:-16000000}
logs=target/robustness-long
mkdir -p "$logs"
bin=$(cargo test --release --all-features --test robustness --no-run --message-format=json 2>/dev/null |
    grep -o '"executable":"[^"]*robustness[^"]*"' | tail -1 | cut -d'"' -f4)
if [ -z "$bin" ]; then
    echo "robustness_long: the robustness test did not build" >&2
    exit 1
fi
if [ $# -gt 0 ]; then
    props=("$@")
else
    mapfile -t props < <(grep -o 'fn [a-z_]*_any_[a-z_]*(' tests/robustness.rs | sed 's/fn \(.*\)(/\1/')
fi
[ -f "$results" ] || {
    echo "| property | cases | result | seconds | peak RSS MiB | finished |"
    echo "|---|---:|---|---:|---:|---|"
} > "$results"
failed=0
for p in "${props[@]}"; do
    if grep -qF "| $p | $label | passed |" "$results"; then
        echo "$p: passed at $label cases before, skipped"
        continue
    fi
    # A seeded part logs to its own files, so parts of one property can run side by side.
    tag=$p${PROPTEST_RNG_SEED:+.seed$PROPTEST_RNG_SEED}
    start=$(date +%s)
    (
        ulimit -v "$limit"
        PROPTEST_CASES=$cases /usr/bin/time -f "%M" -o "$logs/$tag.rss" \
            "$bin" --exact "$p" --test-threads 1
    ) > "$logs/$tag.log" 2>&1
    rc=$?
    secs=$(($(date +%s) - start))
    rss=$(($(tail -1 "$logs/$tag.rss" 2>/dev/null || echo 0) / 1024))
    if [ $rc -eq 0 ]; then result=passed; else result="failed (rc $rc)"; failed=1; fi
    echo "| $p | $label | $result | $secs | $rss | $(date -u +%FT%TZ) |" | tee -a "$results"
done
exit $failed
