#!/bin/bash
# The fit's time with issue 14's options against without, on the default study (the
# embedded sample sessions), as ARCHITECTURE.md and the README measure it:
#   pipeline/benches/fit_options.sh [RUNS=10] [OPTIONS='refine_object: true']
# (from the repository root, after `cargo build --release`). Each run fits the default
# study without, then with the `stages.fit` keys OPTIONS (`;`-separated), `--jobs 1`;
# the fit task's duration is read from manifest.json. Prints both ranges, both medians and
# the median of the runs' ratios (with / without).
set -euo pipefail
n=${1:-10}; options=${2:-'refine_object: true'}
bin=$(pwd)/target/release/pipeline
root=$(pwd)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
extra=$(echo "$options" | tr ';' '\n' | sed 's/^ */    /')
sed -e "s|\.\./sample_sessions|$root/sample_sessions|g" -e "s|^output: .*|output: $tmp/without|" \
  configs/default.yaml >"$tmp/without.yaml"
awk -v extra="$extra" '{print} /^  fit:$/ {print extra}' "$tmp/without.yaml" |
  sed -e "s|^output: .*|output: $tmp/with|" >"$tmp/with.yaml"
fit_s() { python3 -c 'import json,sys; m=json.load(open(sys.argv[1])); print(sum(t["duration_s"] for t in m["tasks"] if t["stage"]=="fit"))' "$1"; }
for _ in $(seq "$n"); do
  r=()
  for v in without with; do
    rm -rf "$tmp/$v"
    "$bin" run "$tmp/$v.yaml" --progress none --jobs 1 >/dev/null 2>&1 || true
    r+=("$(fit_s "$tmp/$v/manifest.json")")
  done
  echo "${r[0]} ${r[1]}"
done | python3 -c '
import sys, statistics as st
rows = [tuple(map(float, l.split())) for l in sys.stdin]
o = [a for a, b in rows]; n = [b for a, b in rows]
print("fit without %.3f-%.3f s, median %.3f; with %.3f-%.3f s, median %.3f; median ratio %.2f"
      % (min(o), max(o), st.median(o), min(n), max(n), st.median(n), st.median([b / a for a, b in rows])))'
