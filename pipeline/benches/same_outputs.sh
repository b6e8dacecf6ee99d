#!/bin/bash
# Whether two builds of `pipeline` write the same files for a study, as the commits of
# ARCHITECTURE.md's "In place" (issue 12) and the journal of pipeline/benches/end_to_end.md
# check each change ("every file of the e2e run the same but the runs' times"):
#   pipeline/benches/same_outputs.sh OLD_BINARY NEW_BINARY [JOBS=2] [STUDY]
# STUDY defaults to the one `cargo bench --bench end_to_end` leaves in
# target/bench-data/e2e/e2e.yaml. Both runs write to fresh temporary folders; every file
# is compared byte for byte and the ones that differ are listed. The runs' own records
# (manifest.json, history.parquet, runs/*.json, study/report.html) hold their times, so
# they always differ.
set -euo pipefail
old=$1; new=$2; jobs=${3:-2}; study=${4:-target/bench-data/e2e/e2e.yaml}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
"$old" run "$study" --out "$dir/a" --progress none --jobs "$jobs" >/dev/null 2>&1 || true
"$new" run "$study" --out "$dir/b" --progress none --jobs "$jobs" >/dev/null 2>&1 || true
n=0; d=0
while IFS= read -r f; do
  n=$((n + 1))
  if ! cmp -s "$dir/a/$f" "$dir/b/$f"; then d=$((d + 1)); echo "differs: $f"; fi
done < <(cd "$dir/a" && find . -type f | sort)
missing=$(comm -13 <(cd "$dir/a" && find . -type f | sort) <(cd "$dir/b" && find . -type f | sort) | wc -l)
echo "$n files, $d differ, $missing only in the new run's"
