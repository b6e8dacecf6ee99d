//! The processor check (`pipeline/cli/cpu.rs`): the binary, built for x86-64-v3 by
//! `.cargo/config.toml`, run under `qemu-x86_64` emulating older processors. `.ci/tools`
//! installs qemu-user and sets `PIPELINE_REQUIRE_QEMU=1`, which makes its absence a
//! failure; elsewhere the test says it skipped.

use std::process::Command;

use crate::util::Run;

/// `pipeline --version` under `qemu-x86_64 -cpu CPU`; None without qemu.
fn under(cpu: &str) -> Option<Run> {
    let o = Command::new("qemu-x86_64")
        .args(["-cpu", cpu, env!("CARGO_BIN_EXE_pipeline"), "--version"])
        .output()
        .ok()?;
    Some(o.into())
}

#[test]
#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
fn a_processor_without_the_builds_instructions_gets_a_message_not_a_crash() {
    let Some(haswell) = under("Haswell") else {
        let required = std::env::var("PIPELINE_REQUIRE_QEMU").is_ok_and(|v| v == "1");
        assert!(!required, "no qemu-x86_64 on the PATH and PIPELINE_REQUIRE_QEMU=1");
        eprintln!(
            "NOTE: SKIPPED the processor-check test: no qemu-x86_64 on the PATH (.ci/tools installs qemu-user; PIPELINE_REQUIRE_QEMU=1 makes this a failure)"
        );
        return;
    };
    // Haswell has every x86-64-v3 instruction
    assert_eq!(haswell.code, 0, "{}", haswell.all());
    assert!(haswell.stdout.starts_with("pipeline "), "{}", haswell.all());
    // Nehalem: no AVX at all (nor XSAVE); Sandy Bridge: AVX but no AVX2, FMA or BMI
    for cpu in ["Nehalem", "SandyBridge"] {
        let r = under(cpu).expect("qemu ran once");
        if cfg!(target_feature = "avx2") {
            assert_eq!(r.code, 1, "{cpu}: {}", r.all());
            assert!(
                r.stderr.contains("uses processor instructions this processor lacks")
                    && r.stderr
                        .contains("RUSTFLAGS=\"-C target-cpu=x86-64\" cargo build --release"),
                "{cpu}: {}",
                r.all()
            );
            assert!(r.stdout.is_empty(), "{cpu}: {}", r.all());
        } else {
            // a build for the baseline (its own RUSTFLAGS) runs anywhere
            assert_eq!(r.code, 0, "{cpu}: {}", r.all());
        }
    }
}
