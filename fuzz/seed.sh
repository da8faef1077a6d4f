#!/usr/bin/env bash
# Seeds fuzz/corpus/<target>/ with the first lines of the real trajectories in
# ../shared/data/real (read from there, never committed), then runs every target for
# SECONDS seconds each (default 60) with the nightly toolchain:
#   bash fuzz/seed.sh [SECONDS]
# Needs: rustup toolchain nightly, cargo install cargo-fuzz. A crash stops the run and leaves
# its input in fuzz/artifacts/<target>/ (replay: cargo +nightly fuzz run TARGET FILE).
set -euo pipefail
cd "$(dirname "$0")"
seconds="${1:-60}"
real="${SLAMBOARD_REAL_DATA:-../../shared/data/real}"
seed() { # target, files...
  local dir="corpus/$1"; shift
  mkdir -p "$dir"
  for f in "$@"; do
    for n in 1 3 12; do head -n "$n" "$real/$f" > "$dir/$(basename "$f").$n"; done
  done
}
seed parse_tum freiburg1_xyz-groundtruth.txt fr2_desk_ORB.txt V102.txt
seed parse_euroc V102_groundtruth.csv
seed parse_kitti KITTI_00_gt.txt KITTI_00_ORB.txt
seed parse_times KITTI_00_gt_times.txt
seed parse_auto freiburg1_xyz-groundtruth.txt V102_groundtruth.csv KITTI_00_gt.txt
for t in parse_auto parse_tum parse_euroc parse_kitti parse_times; do
  echo "== $t: ${seconds} s"
  cargo +nightly fuzz run "$t" -- -max_total_time="$seconds" -max_len=4096 -print_final_stats=1 2>&1 \
    | grep -E "^(#[0-9]+ +DONE|stat::number_of_executed_units|stat::peak_rss_mb|==[0-9]+==ERROR|SUMMARY|Done)" || true
  [ -z "$(ls -A "artifacts/$t" 2>/dev/null)" ] || { echo "crash in $t: see fuzz/artifacts/$t"; exit 1; }
done
