//! What the benchmarks that run the `pipeline` binary share (included with `#[path]`).

/// The run's peak memory in MiB, from its last lines (`peak memory: 123.4 MiB`); NaN when
/// it did not say.
pub fn peak_memory_mib(stdout: &str) -> f64 {
    stdout
        .lines()
        .find_map(|l| l.strip_prefix("peak memory: "))
        .and_then(|l| l.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN)
}
