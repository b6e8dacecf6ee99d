#!/bin/bash
# Interleaved A/B timing of a study (by default the embedded one, on the sample sessions)
# between two builds of `pipeline`, as the README's speed table and ARCHITECTURE.md
# measure it:
#   pipeline/benches/ab.sh OLD_BINARY NEW_BINARY [PAIRS=10] [JOBS=2] [STUDY] [ARGS...]
# STUDY: a study file (`cargo bench --bench end_to_end` leaves its own in
# target/bench-data/e2e/e2e.yaml); ARGS: more arguments of `pipeline run` (e.g.
# `--stage fit --force-stage fit` after a first run into the same --out: the runs then
# share one output directory, kept until the script ends).
# Each pair runs the old then the new build; prints both ranges, both medians and the
# median of the pairs' ratios (new / old).
set -euo pipefail
old=$1; new=$2; n=${3:-10}; jobs=${4:-2}; study=${5:-}
shift $(( $# < 5 ? $# : 5 ))
extra=("$@")
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
args=(run)
if [ -n "$study" ]; then args+=("$study"); fi
args+=(--out "$out/run" --progress none --jobs "$jobs")
# with a stage forced, the runs reuse a first full run's outputs
if [ ${#extra[@]} -gt 0 ]; then "$new" "${args[@]}" >/dev/null 2>&1; fi
for _ in $(seq "$n"); do
  r=()
  for b in "$old" "$new"; do
    if [ ${#extra[@]} -eq 0 ]; then rm -rf "$out/run"; fi
    s=$(date +%s.%N)
    "$b" "${args[@]}" "${extra[@]}" >/dev/null 2>&1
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
