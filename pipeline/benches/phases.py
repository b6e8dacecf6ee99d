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
largest phases, which shows where a core idles. With `--threads N` as well: the same per
bin for each of the N threads with the most samples, side by side (a thread alone while
the others wait shows as one full column and an empty one).
"""
import collections
import sys


def samples(text, phases):
    """(time, phase, thread) of each sample."""
    for block in text.split("\n\n"):
        lines = [l.strip() for l in block.strip().split("\n") if l.strip()]
        if not lines:
            continue
        head = lines[0].split()
        tid, t = head[0], float(head[1].rstrip(":"))
        phase = "other"
        for frame in lines[1:]:
            hit = [p for p in phases if p in frame]
            if hit:
                phase = hit[0]
                break
        yield t, phase, tid


def main(argv):
    bins, threads = None, 0
    while len(argv) >= 2 and argv[0] in ("--bins", "--threads"):
        if argv[0] == "--bins":
            bins = float(argv[1])
        else:
            threads = int(argv[1])
        argv = argv[2:]
    rows = list(samples(sys.stdin.read(), argv))
    if not rows:
        sys.exit("no samples on stdin (perf script -F tid,time,ip,sym)")
    if bins is None:
        counts = collections.Counter(p for _, p, _ in rows)
        print(f"{len(rows)} samples")
        for phase, n in counts.most_common():
            print(f"{100 * n / len(rows):5.1f} %  {phase}")
        return
    t0 = rows[0][0]
    busiest = [t for t, _ in collections.Counter(tid for _, _, tid in rows).most_common(threads)]
    # per bin, one counter for all threads (key None) or one per thread shown
    by_bin = collections.defaultdict(lambda: collections.defaultdict(collections.Counter))
    for t, p, tid in rows:
        b = int((t - t0) / bins)
        by_bin[b][None][p] += 1
        if tid in busiest:
            by_bin[b][tid][p] += 1
    for b in sorted(by_bin):
        keys = busiest if threads else [None]
        cols = []
        for k in keys:
            c = by_bin[b][k]
            top = " ".join(f"{p}:{n}" for p, n in c.most_common(3))
            cols.append(f"{sum(c.values()):4d}  {top}")
        print(f"{b * bins:6.2f} s " + " | ".join(cols))


if __name__ == "__main__":
    main(sys.argv[1:])
