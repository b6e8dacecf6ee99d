#!/bin/bash
# Interleaved A/B timing of the default study (the embedded sample sessions) between two
# builds of `pipeline`, as the README's speed table and ARCHITECTURE.md measure it:
#   pipeline/benches/ab.sh OLD_BINARY NEW_BINARY [PAIRS=10] [JOBS=2]
# Each pair runs the old then the new build into a fresh output directory; prints both
# ranges, both medians and the median of the pairs' ratios (new / old).
set -euo pipefail
old=$1; new=$2; n=${3:-10}; jobs=${4:-2}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for _ in $(seq "$n"); do
  r=()
  for b in "$old" "$new"; do
    rm -rf "$out/run"
    s=$(date +%s.%N)
    "$b" run --out "$out/run" --progress none --jobs "$jobs" >/dev/null 2>&1
    e=$(date +%s.%N)
    r+=("$(echo "$e - $s" | bc)")
  done
  echo "${r[0]} ${r[1]}"
done | python3 -c '
import sys, statistics as st
rows = [tuple(map(float, l.split())) for l in sys.stdin]
o = [a for a, b in rows]; n = [b for a, b in rows]
print("old %.2f-%.2f s, median %.3f; new %.2f-%.2f s, median %.3f; median ratio %.3f"
      % (min(o), max(o), st.median(o), min(n), max(n), st.median(n), st.median([b / a for a, b in rows])))'
