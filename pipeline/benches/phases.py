#!/usr/bin/env python3
"""Where a profiled stage spends its samples, by named phase, or when.

ARCHITECTURE.md's per-phase shares ("the fit: gathering its frames 15 %, the QR 14 %...")
and per-thread timelines come from this, over a profile with call stacks:

    perf record -F 999 --call-graph dwarf,32768 -o fit.perf \\
        target/release/pipeline run target/bench-data/e2e/e2e.yaml --out OUT \\
        --progress none --jobs 1 --stage fit --force-stage fit
    perf script -i fit.perf -F tid,time,ip,sym | \\
        python3 pipeline/benches/phases.py [--bins SECONDS] PHASE...

Each sample goes to the first PHASE (a substring of a frame's symbol, e.g. `gather_kept`,
`TallQr::push`, `noise_model`) found walking its stack from the leaf up, else to
`other`. Without `--bins`: each phase's share of the samples. With `--bins 0.05`: per bin
of that many seconds, its samples (at most the rate times the threads) and its three
largest phases, which shows where a core idles.
"""
import collections
import sys


def samples(text, phases):
    for block in text.split("\n\n"):
        lines = [l.strip() for l in block.strip().split("\n") if l.strip()]
        if not lines:
            continue
        head = lines[0].split()
        t = float(head[1].rstrip(":"))
        phase = "other"
        for frame in lines[1:]:
            hit = [p for p in phases if p in frame]
            if hit:
                phase = hit[0]
                break
        yield t, phase


def main(argv):
    bins = None
    if len(argv) >= 2 and argv[0] == "--bins":
        bins, argv = float(argv[1]), argv[2:]
    rows = list(samples(sys.stdin.read(), argv))
    if not rows:
        sys.exit("no samples on stdin (perf script -F tid,time,ip,sym)")
    if bins is None:
        counts = collections.Counter(p for _, p in rows)
        print(f"{len(rows)} samples")
        for phase, n in counts.most_common():
            print(f"{100 * n / len(rows):5.1f} %  {phase}")
        return
    t0 = rows[0][0]
    by_bin = collections.defaultdict(collections.Counter)
    for t, p in rows:
        by_bin[int((t - t0) / bins)][p] += 1
    for b in sorted(by_bin):
        c = by_bin[b]
        top = " ".join(f"{p}:{n}" for p, n in c.most_common(3))
        print(f"{b * bins:6.2f} s {sum(c.values()):4d}  {top}")


if __name__ == "__main__":
    main(sys.argv[1:])
