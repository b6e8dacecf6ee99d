#!/bin/bash
# The fit's time with issue 14's options against without, as ARCHITECTURE.md and the
# README measure it:
#   pipeline/benches/fit_options.sh [RUNS=10] [OPTIONS='refine_object: true'] [STUDY] [JOBS=1]
# (from the repository root, after `cargo build --release`). STUDY is configs/default.yaml
# (the embedded sample sessions) unless given, e.g. target/bench-data/e2e/e2e.yaml, the
# long calibration `cargo bench --bench end_to_end` leaves. Each run fits the study
# without, then with the `stages.fit` keys OPTIONS (`;`-separated; a `fit: {...}` mapping
# on one line gets them inside its braces), `--jobs JOBS`; both studies are run whole
# once first, then each run is `--stage fit --force-stage fit`, and the fit task's
# duration is read from manifest.json. Prints both ranges, both medians and the median of
# the runs' ratios (with / without).
set -euo pipefail
n=${1:-10}; options=${2:-'refine_object: true'}; study=${3:-configs/default.yaml}; jobs=${4:-1}
bin=$(pwd)/target/release/pipeline
root=$(pwd)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
extra=$(echo "$options" | tr ';' '\n' | sed 's/^ */    /')
flow=$(echo "$options" | sed 's/ *; */, /g')
sed -e "s|\.\./sample_sessions|$root/sample_sessions|g" -e "s|^output: .*|output: $tmp/without|" \
  "$study" >"$tmp/without.yaml"
awk -v extra="$extra" '{print} /^  fit:$/ {print extra}' "$tmp/without.yaml" |
  sed -e "s|^output: .*|output: $tmp/with|" -e "s|^  fit: {\(.*\)}$|  fit: {\1, $flow}|" >"$tmp/with.yaml"
for v in without with; do "$bin" run "$tmp/$v.yaml" --progress none --jobs "$jobs" >/dev/null 2>&1 || true; done
fit_s() { python3 -c 'import json,sys; m=json.load(open(sys.argv[1])); print(sum(t["duration_s"] for t in m["tasks"] if t["stage"]=="fit"))' "$1"; }
for _ in $(seq "$n"); do
  r=()
  for v in without with; do
    "$bin" run "$tmp/$v.yaml" --progress none --jobs "$jobs" --stage fit --force-stage fit >/dev/null 2>&1 || true
    r+=("$(fit_s "$tmp/$v/manifest.json")")
  done
  echo "${r[0]} ${r[1]}"
done | python3 -c '
import sys, statistics as st
rows = [tuple(map(float, l.split())) for l in sys.stdin]
o = [a for a, b in rows]; n = [b for a, b in rows]
print("fit without %.3f-%.3f s, median %.3f; with %.3f-%.3f s, median %.3f; median ratio %.2f"
      % (min(o), max(o), st.median(o), min(n), max(n), st.median(n), st.median([b / a for a, b in rows])))'
