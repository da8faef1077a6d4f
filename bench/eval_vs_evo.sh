#!/usr/bin/env bash
# SPEC 9 benchmark: `slamboard eval` against `evo_ape tum GT EST -a` on deterministic pairs of
# 1,000,000-pose TUM files, one per file shape (bench/gen_pair.py: 6dec, 9dec, rate), in one run
# on this machine. Prints wall time (milliseconds) and peak memory (max RSS) of both, from
# bench/timed.py, and the ratios, for each shape.
#
# usage: bench/eval_vs_evo.sh [POSES [SHAPE...]]   (default: 1000000 6dec 9dec rate)
#        (needs: pip install evo==1.38.1)
set -euo pipefail
cd "$(dirname "$0")/.."
n=${1:-1000000}
shift || true
shapes=("$@")
[ ${#shapes[@]} -gt 0 ] || shapes=(6dec 9dec rate)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
command -v evo_ape >/dev/null || { echo "needs evo (pip install evo==1.38.1)"; exit 1; }
cargo build --release --quiet -p slamboard-server
measure() { # label, command...: its wall seconds (to the millisecond) and peak KiB
  local label=$1; shift
  echo "$label $(python3 bench/timed.py "$work/$label.out" "$work/$label.err" "$@")"
}
summary=()
for shape in "${shapes[@]}"; do
  python3 bench/gen_pair.py "$n" "$work" "$shape"
  # Write the new files out first, so that the timed runs do not share the two cores with the
  # kernel's writeback of them, then warm the page cache for both.
  sync
  cat "$work/gt.txt" "$work/est.txt" > /dev/null
  # slamboard: the median of 5 runs (this VM's timings vary by +-30% from run to run); evo:
  # one run, which lasts about 35 s.
  runs=()
  for _ in 1 2 3 4 5; do
    runs+=("$(measure slamboard ./target/release/slamboard eval --gt "$work/gt.txt" --est "$work/est.txt" --json)")
  done
  read -r _ s_secs s_kib < <(printf '%s\n' "${runs[@]}" | sort -k2 -n | sed -n 3p)
  read -r _ e_secs e_kib < <(measure evo evo_ape tum "$work/gt.txt" "$work/est.txt" -a)
  s_rmse=$(python3 -c "import json; print(json.load(open('$work/slamboard.out'))['ate']['rmse'])")
  e_rmse=$(grep -E '^\s+rmse' "$work/evo.out" | awk '{print $2}')
  echo "== $shape: $(wc -l < "$work/gt.txt") GT poses, $(wc -l < "$work/est.txt") estimate poses"
  printf 'slamboard runs (s, KiB): %s\n' "$(printf '%s; ' "${runs[@]#slamboard }")"
  printf 'slamboard eval:     %7.3f s  %8d KiB peak   ATE rmse %s\n' "$s_secs" "$s_kib" "$s_rmse"
  printf 'evo_ape tum -a:     %7.3f s  %8d KiB peak   ATE rmse %s\n' "$e_secs" "$e_kib" "$e_rmse"
  summary+=("$(python3 -c "print(f'{\"$shape\":6} {$e_secs/$s_secs:6.1f}x faster   {$s_kib/$e_kib:.3f} of evo\'s memory')")")
done
echo "== summary (targets: >= 100x faster, <= 0.1 of the memory)"
printf '%s\n' "${summary[@]}"
