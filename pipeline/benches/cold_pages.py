#!/usr/bin/env python3
"""What a fresh page costs on this machine: writes 189 MB (45 × 4 MiB) to a new temporary file (its
page cache pages newly allocated, as the fit's spilled Householder vectors are), five
times back to back, then after sleeps of SECONDS (default 5).

On a virtual machine whose kernel reports free memory back to the host (Firecracker's
`page_reporting.page_reporting_order` on the kernel's command line, `cat /proc/cmdline`),
pages freed more than a moment ago are faulted in from the host again when they are next
allocated: ARCHITECTURE.md (issue 12, "On 2026-12-25") has the figures it printed, and
why they make this host's timings vary from one hour to the next.

    python3 pipeline/benches/cold_pages.py [SECONDS]
"""
import os
import sys
import tempfile
import time

BLOCK = os.urandom(4 << 20)
BLOCKS = 45  # 180 MiB


def write_once():
    t = time.perf_counter()
    with tempfile.TemporaryFile() as f:
        for _ in range(BLOCKS):
            f.write(BLOCK)
    return time.perf_counter() - t


def main(argv):
    pause = float(argv[0]) if argv else 5.0
    mb = BLOCKS * len(BLOCK) / 1e6
    hot = [write_once() for _ in range(5)]
    print(f"{mb:.0f} MB to a new file, back to back: " + " ".join(f"{x:.3f}" for x in hot) + " s")
    cold = []
    for _ in range(4):
        time.sleep(pause)
        cold.append(write_once())
    print(f"the same after {pause:g} s of sleep:   " + " ".join(f"{x:.3f}" for x in cold) + " s")
    pages = BLOCKS * len(BLOCK) / 4096
    extra = (sorted(cold)[len(cold) // 2] - sorted(hot)[len(hot) // 2]) / pages
    print(f"median difference: {extra * 1e6:.1f} µs a 4 KiB page")


if __name__ == "__main__":
    main(sys.argv[1:])
