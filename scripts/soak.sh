#!/usr/bin/env bash
# The streaming soak: N frames through `vv pisala detect --list` on each backend, peak RSS
# printed beside the frame count, so that a flat memory profile can be checked (issue 18:
# 100,000 frames within 1.2x of 1,000).
#
#   scripts/soak.sh [BACKENDS (default: cpu vulkan)] [COUNTS (default: 1000 100000)]
#
# Frames: the 48 video frames of ../shared/data/floor_line_pi_car (320x240), cycled.
# Needs GNU time (/usr/bin/time). Builds `vv` in release first.
set -euo pipefail
cd "$(dirname "$0")/.."
backends=${1:-"cpu vulkan"}
counts=${2:-"1000 100000"}
data=${VV_DATA_DIR:-../shared/data}/floor_line_pi_car/video_frames
cargo build --release --bin vv -q
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
ls "$data"/*.jpg > "$work/frames"
echo "| backend | frames | peak RSS MiB | ms a frame (decoding included) |"
echo "|---|---:|---:|---:|"
for n in $counts; do
    awk -v n="$n" '{f[NR] = $0} END {for (i = 0; i < n; i++) print f[i % NR + 1]}' \
        "$work/frames" > "$work/list$n"
done
for b in $backends; do
    for n in $counts; do
        /usr/bin/time -f "%M" -o "$work/rss" target/release/vv pisala detect \
            --list "$work/list$n" --backend "$b" --fx 250 --height 0.12 --pitch-deg 40 \
            > /dev/null 2> "$work/err" || { cat "$work/err" >&2; exit 1; }
        ms=$(grep -o '[0-9.]* ms a frame' "$work/err" | cut -d' ' -f1)
        echo "| $b | $n | $(awk '{printf "%.1f", $1 / 1024}' "$work/rss") | $ms |"
    done
done
