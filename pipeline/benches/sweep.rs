//! Issue 4's target: the frames sweep (11 sizes × 3 repeats, `configs/thesis-frames.yaml`,
//! sweep `frames-ridge`) on the sample sessions, end to end, in under 10 s on this
//! 2-core machine. Prints the wall time (best of 3 fresh runs), the time per variant, and
//! the share of the tasks' time spent outside the fits.
//!
//! `cargo bench --bench sweep`

use std::collections::BTreeMap;
use std::process::Command;
use std::time::Instant;

fn main() {
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut best = f64::INFINITY;
    let mut by_stage = BTreeMap::new();
    let mut variants = 0;
    for _ in 0..3 {
        let out = tempfile::tempdir().expect("a temporary folder");
        let t = Instant::now();
        let o = Command::new(env!("CARGO_BIN_EXE_pipeline"))
            .current_dir(repo)
            .args([
                "run",
                "configs/thesis-frames.yaml",
                "--variant",
                "frames-ridge",
                "--progress",
                "lines",
                "--out",
            ])
            .arg(out.path())
            .output()
            .expect("the pipeline binary runs");
        let wall = t.elapsed().as_secs_f64();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        if wall < best {
            best = wall;
            by_stage.clear();
            variants = 0;
            for line in String::from_utf8_lossy(&o.stderr).lines() {
                let words: Vec<&str> = line.split_whitespace().collect();
                if words.len() > 3 && words.contains(&"ok") && words.last() == Some(&"s") {
                    let secs: f64 = words[words.len() - 2].parse().unwrap_or(0.0);
                    *by_stage.entry(words[0].to_string()).or_insert(0.0) += secs;
                    if words[0] == "fit" {
                        variants += 1;
                    }
                }
            }
        }
    }
    let total: f64 = by_stage.values().sum();
    let fits = by_stage.get("fit").copied().unwrap_or(0.0);
    println!("frames sweep, {variants} variants, 2 threads: {best:.2} s wall (target < 10 s)");
    println!("  {:.3} s wall per variant", best / variants as f64);
    for (stage, secs) in &by_stage {
        println!(
            "  {stage:<10} {secs:6.2} s of task time ({:4.1}%)",
            100.0 * secs / total
        );
    }
    println!(
        "  outside the fits: {:.1}% of the task time",
        100.0 * (total - fits) / total
    );
}
