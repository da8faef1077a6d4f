#!/usr/bin/env bash
# Seeds fuzz/corpus/<target>/ with the first lines of the real trajectories in
# ../shared/data/real (read from there, never committed), then runs every target for
# SECONDS seconds each (default 60) with the nightly toolchain:
#   bash fuzz/seed.sh [SECONDS [TARGETS]]     (TARGETS: a quoted, space-separated list)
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
# upload_zip: zips of real heads, one per sequence name the target's track has.
mkdir -p corpus/upload_zip
python3 - "$real" corpus/upload_zip <<'PY'
import sys, zipfile
real, out = sys.argv[1], sys.argv[2]
def head(name, n):
    with open(f"{real}/{name}", "rb") as f:
        return b"".join(f.readline() for _ in range(n))
cases = {
    "two_tum": [("seq01.txt", head("freiburg1_xyz-rgbdslam.txt", 12)), ("seq02.txt", head("fr2_desk_ORB.txt", 12))],
    "kitti": [("kitti00.txt", head("KITTI_00_ORB.txt", 5))],
    "nested": [("results/seq01.tum", head("freiburg1_xyz-rgbdslam.txt", 4)), ("results/seq02.csv", head("V102_groundtruth.csv", 4))],
}
for name, entries in cases.items():
    for method in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
        with zipfile.ZipFile(f"{out}/{name}.{method}.zip", "w", method) as z:
            for n, data in entries:
                z.writestr(n, data)
PY
for t in ${2:-parse_auto parse_tum parse_euroc parse_kitti parse_times upload_zip}; do
  echo "== $t: ${seconds} s"
  cargo +nightly fuzz run "$t" -- -max_total_time="$seconds" -max_len=4096 -print_final_stats=1 2>&1 \
    | grep -E "^(#[0-9]+ +DONE|stat::number_of_executed_units|stat::peak_rss_mb|==[0-9]+==ERROR|SUMMARY|Done)" || true
  [ -z "$(ls -A "artifacts/$t" 2>/dev/null)" ] || { echo "crash in $t: see fuzz/artifacts/$t"; exit 1; }
done
