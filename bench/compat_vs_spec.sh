#!/usr/bin/env bash
# Speed of the robustness compatibility modes against `spec`: `slamboard eval --json` on one
# deterministic pair of 1,000,000-pose TUM files (bench/gen_pair.py, shape 6dec), the median of 5
# runs per mode, and each mode's time as a multiple of spec's (target: at most 2x).
#
# usage: bench/compat_vs_spec.sh [POSES]   (needs: apt-get install time)
set -euo pipefail
cd "$(dirname "$0")/.."
n=${1:-1000000}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
command -v /usr/bin/time >/dev/null || { echo "needs GNU time (apt-get install time)"; exit 1; }
cargo build --release --quiet -p slamboard-server
python3 bench/gen_pair.py "$n" "$work" 6dec
cat "$work/gt.txt" "$work/est.txt" > /dev/null  # warm the page cache
median() { # mode -> "seconds KiB" (median of 5 by time)
  for _ in 1 2 3 4 5; do
    /usr/bin/time -f "%e %M" -o "$work/t" ./target/release/slamboard eval --robustness-mode "$1" \
      --gt "$work/gt.txt" --est "$work/est.txt" --json > "$work/$1.json"
    cat "$work/t"
  done | sort -n | sed -n 3p
}
echo "== $(wc -l < "$work/gt.txt") GT poses, $(wc -l < "$work/est.txt") estimate poses"
read -r spec_s spec_kib < <(median spec)
printf '%-12s %6.2f s  %8d KiB\n' spec "$spec_s" "$spec_kib"
for mode in rm-head rm-dec2024 rm-superloc; do
  read -r s kib < <(median "$mode")
  r_p=$(python3 -c "import json; print(json.load(open('$work/$mode.json'))['robustness']['r_p'])")
  printf '%-12s %6.2f s  %8d KiB  %5.2fx spec   R_p %s\n' "$mode" "$s" "$kib" \
    "$(python3 -c "print($s/$spec_s)")" "$r_p"
done
