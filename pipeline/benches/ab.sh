#!/bin/bash
# Interleaved A/B timing of a study (by default the embedded one, on the sample sessions)
# between two builds of `pipeline`, as the README's speed table and ARCHITECTURE.md
# measure it:
#   pipeline/benches/ab.sh OLD_BINARY NEW_BINARY [PAIRS=10] [JOBS=2] [STUDY] [ARGS...]
# STUDY: a study file (`cargo bench --bench end_to_end` leaves its own in
# target/bench-data/e2e/e2e.yaml); ARGS: more arguments of `pipeline run` (e.g.
# `--stage fit --force-stage fit` after a first run into the same --out: the runs then
# share one output directory, kept until the script ends).
# AB_PAUSE=SECONDS sleeps that long before each run, as a run on an idle machine starts
# (on this project's virtual machine, memory freed seconds before is slower to take again:
# pipeline/benches/cold_pages.py).
# Needs GNU time (/usr/bin/time). Each pair runs the old then the new build; prints both
# ranges, both medians and the median of the pairs' ratios (new / old), of the wall time
# and of the CPU time (user + system).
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
    sleep "${AB_PAUSE:-0}"
    r+=("$(/usr/bin/time -f "%e %U %S" -o "$out/time" "$b" "${args[@]}" "${extra[@]}" >/dev/null 2>&1; tail -1 "$out/time")")
  done
  echo "${r[0]} ${r[1]}"
done | python3 -c '
import sys, statistics as st
rows = [tuple(map(float, l.split())) for l in sys.stdin]
# each row: old wall, user, system, then new wall, user, system
for what, of in (("wall", lambda r, i: r[i]), ("cpu", lambda r, i: r[i + 1] + r[i + 2])):
    o = [of(r, 0) for r in rows]
    n = [of(r, 3) for r in rows]
    print("%s: old %.2f-%.2f s, median %.3f; new %.2f-%.2f s, median %.3f; median ratio %.3f"
          % (what, min(o), max(o), st.median(o), min(n), max(n), st.median(n),
             st.median([y / x for x, y in zip(o, n)])))'
