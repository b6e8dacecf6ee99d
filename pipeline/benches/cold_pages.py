#!/usr/bin/env python3
"""What a fresh page costs on this machine: writes 189 MB (45 × 4 MiB) to a new temporary file (its
page cache pages newly allocated, as the fit's spilled Householder vectors are), five
times back to back, then after sleeps of SECONDS (default 5); then the same written 1 MiB
at a time, as `fit::qr` writes them since 2026-12-25.

A write of 4 MiB lets ext4 cache the file in folios of 2 MiB, and those are what is
slow to allocate here: written 1 MiB (or 256 KiB) at a time, the same 189 MB take the
same time back to back and after a sleep.

On a virtual machine whose kernel reports free memory back to the host (Firecracker's
`page_reporting.page_reporting_order` on the kernel's command line, `cat /proc/cmdline`),
pages freed more than a moment ago are faulted in from the host again when they are next
allocated: ARCHITECTURE.md (issue 12, "This machine") has the figures it printed, and
why they make this host's timings vary from one hour to the next; the journal in
pipeline/benches/end_to_end.md ("Fresh pages") how they were found.

    python3 pipeline/benches/cold_pages.py [SECONDS]
"""
import os
import sys
import tempfile
import time

BLOCK = os.urandom(4 << 20)
BLOCKS = 45  # 180 MiB


def write_once(piece=len(BLOCK)):
    t = time.perf_counter()
    block = memoryview(BLOCK)
    with tempfile.TemporaryFile() as f:
        for _ in range(BLOCKS):
            for at in range(0, len(block), piece):
                f.write(block[at:at + piece])
    return time.perf_counter() - t


def main(argv):
    pause = float(argv[0]) if argv else 5.0
    mb = BLOCKS * len(BLOCK) / 1e6
    for piece in (len(BLOCK), 1 << 20):
        what = f"{piece >> 20} MiB a write"
        hot = [write_once(piece) for _ in range(5)]
        print(f"{mb:.0f} MB to a new file, {what}, back to back: " + " ".join(f"{x:.3f}" for x in hot) + " s")
        cold = []
        for _ in range(4):
            time.sleep(pause)
            cold.append(write_once(piece))
        print(f"the same after {pause:g} s of sleep: " + " ".join(f"{x:.3f}" for x in cold) + " s")
        pages = BLOCKS * len(BLOCK) / 4096
        extra = (sorted(cold)[len(cold) // 2] - sorted(hot)[len(hot) // 2]) / pages
        print(f"median difference: {extra * 1e6:.1f} µs a 4 KiB page")


if __name__ == "__main__":
    main(sys.argv[1:])
