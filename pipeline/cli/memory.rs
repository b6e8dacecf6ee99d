//! The allocator's settings for a run: glibc's `malloc` told to keep and reuse freed blocks
//! up to 32 MiB instead of handing each back to the kernel, which hands out zeroed pages
//! again at the next allocation (a page fault, and on a virtual machine often a fault of
//! the host too).
//!
//! Every stage decodes and encodes its session chunk by chunk, columns of 0.5–2 MB
//! allocated and freed for each chunk. glibc serves blocks above its mmap threshold (128
//! KiB, growing to at most 32 MiB as it sees them freed) with fresh mappings and returns
//! them at `free`; a run of the e2e bench's study took 164,000–193,000 minor page faults,
//! 670–790 MB of fresh pages. With blocks up to 32 MiB served from the arenas
//! (`M_MMAP_THRESHOLD`) and up to 32 MiB of free space kept at the top of an arena before
//! it is trimmed (`M_TRIM_THRESHOLD`), 100,000–123,000 (the rest is what grows: the fit's
//! kept frames, the summaries' columns); `--jobs 2` about 7 % faster (within the noise at
//! `--jobs 1`), the peak within its run-to-run spread (ARCHITECTURE.md, issue 12's "Where
//! the time goes"). Measured the same hour at `--jobs 2`: a trim threshold of 64 MiB
//! gave a bench run peaking at 392 MiB; single runs with 256 MiB, and with a threshold of
//! 64 MiB and a trim threshold of 128 MiB, 388 and 460 MiB (each thread's arena keeps its
//! own free space); a threshold of 16 MiB as many faults as none (four runs).
//!
//! The price: each arena may hold up to 32 MiB it no longer uses, and glibc gives each
//! allocating thread an arena of its own up to eight per core, so a run at `--jobs N` may
//! hold up to about `N × 32` MiB more than it uses at a moment (at `--jobs 2` the peaks
//! stayed within the spread of runs without it). A node short of memory sets its own.
//!
//! A user's own `GLIBC_TUNABLES` naming a `glibc.malloc.` setting wins: nothing is set
//! then. Elsewhere than glibc (musl, other systems) nothing is set.

/// Blocks up to this size come from the arenas, not from mappings of their own.
pub const MMAP_THRESHOLD: i32 = 32 << 20;
/// Free space an arena keeps at its top before giving it back.
pub const TRIM_THRESHOLD: i32 = 32 << 20;

/// Whether to set the allocator's thresholds, given the environment's `GLIBC_TUNABLES`.
fn wanted(tunables: Option<&str>) -> bool {
    !tunables.is_some_and(|t| t.split(':').any(|s| s.trim_start().starts_with("glibc.malloc.")))
}

/// Sets the thresholds (once, first thing in `main`, before any thread exists).
pub fn tune() {
    let tunables = std::env::var("GLIBC_TUNABLES").ok();
    if wanted(tunables.as_deref()) {
        set();
    }
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn set() {
    // SAFETY: `mallopt` takes two integers and changes the allocator's parameters under its
    // own lock; it is called before any other thread exists, and a refused value (a return
    // of 0) leaves glibc's defaults, which are correct too
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD);
        libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn set() {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_users_malloc_tunables_win() {
        assert!(wanted(None));
        assert!(wanted(Some("")));
        assert!(wanted(Some("glibc.rtld.optional_static_tls=512")));
        assert!(!wanted(Some("glibc.malloc.arena_max=2")));
        assert!(!wanted(Some(
            "glibc.rtld.optional_static_tls=512:glibc.malloc.hugetlb=1"
        )));
    }
}
