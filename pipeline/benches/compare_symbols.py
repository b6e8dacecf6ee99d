#!/usr/bin/env python3
"""Samples per symbol of two builds' profiles, side by side, largest gains first.

How the journal (`pipeline/benches/end_to_end.md`, "2026-12-25, fifth session") put the
x86-64-v3 build's gain on symbols: two runs of each build, profiled without call stacks,

    for b in base v3; do for i in 1 2; do
      perf record -F 1999 -o $b$i.perf ./$b run target/bench-data/e2e/e2e.yaml \\
          --jobs 1 --progress none --force --out OUT_$b >/dev/null 2>&1
    done; done
    python3 pipeline/benches/compare_symbols.py base1.perf,base2.perf v3_1.perf,v3_2.perf

Each side is a comma-separated list of `perf.data` files whose samples are summed (read
with `perf report --no-children --sort sym -F sample,sym`). Prints both totals, then per
symbol the old count, the new count and their difference: the N largest gains, then the
largest losses (an inlined kernel shows as a loss where its caller grew).
"""
import collections
import re
import subprocess
import sys


def counts(files):
    """Samples per symbol (its first 110 characters), summed over `files`."""
    c = collections.Counter()
    for f in files.split(","):
        out = subprocess.run(
            ["perf", "report", "-i", f, "--no-children", "--sort", "sym", "--stdio", "-F", "sample,sym"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        for line in out.splitlines():
            m = re.match(r"\s*(\d+)\s+\[(.)\]\s+(.*)", line)
            if m:
                c[m.group(3).strip()[:110]] += int(m.group(1))
    return c


def main(argv):
    if len(argv) < 2:
        sys.exit("usage: compare_symbols.py OLD.perf[,OLD2.perf...] NEW.perf[,...] [N=30]")
    old, new = counts(argv[0]), counts(argv[1])
    n = int(argv[2]) if len(argv) > 2 else 30
    print(f"samples: old {sum(old.values())}, new {sum(new.values())}")
    by_gain = sorted(set(old) | set(new), key=lambda k: new[k] - old[k])
    print("old new difference symbol")
    for k in by_gain[:n]:
        print(old[k], new[k], new[k] - old[k], k)
    print("--- losses")
    for k in by_gain[-8:]:
        print(old[k], new[k], new[k] - old[k], k)


if __name__ == "__main__":
    main(sys.argv[1:])
