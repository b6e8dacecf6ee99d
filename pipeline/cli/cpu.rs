//! The processor check at start: a build that assumes instructions the processor lacks
//! stops with a clear message instead of dying with "illegal instruction" somewhere.
//!
//! On Linux x86-64 the project builds for x86-64-v3 (AVX2, FMA, BMI1/2, LZCNT, MOVBE,
//! F16C: Intel since Haswell, 2013, AMD since Excavator, 2015), by `.cargo/config.toml`:
//! about 8 % faster end to end than the x86-64 baseline, every output byte-identical
//! (Rust never fuses or reorders floating-point operations on its own; ARCHITECTURE.md,
//! issue 12, "The build's target"). `RUSTFLAGS="-C target-cpu=x86-64" cargo build
//! --release` builds for any x86-64 processor, `-C target-cpu=native` for the one it runs
//! on; the check follows whatever the build assumed.
//!
//! Every feature of [`FEATURES`] the compiler was told it may use (`cfg!(target_feature =
//! …)`) is looked up with `cpuid`, and for the AVX and AVX-512 ones whether the operating
//! system saves their registers (`xgetbv`). Features outside the table are not checked.
//! `std::is_x86_feature_detected!` cannot do this: it answers `true` without asking for a
//! feature enabled at compile time. Nor can ordinary Rust: this crate is compiled with
//! those very instructions (a first version died on a `shrx` of its own bit test, under
//! `qemu-x86_64 -cpu Nehalem`), so the lookup and the decision are written in assembly,
//! and the message is written with `write(2)`. What runs before is the standard library's
//! start-up, compiled for the baseline. Elsewhere than Linux x86-64 nothing is checked (the
//! build is the target's default there).

/// Stops the process (exit code 1, `imp::MESSAGE` on stderr) when the build assumes
/// instructions the processor lacks. Called first thing in `main`, before any code
/// compiled for those instructions runs.
pub fn require_compiled_features() {
    #[cfg(all(target_arch = "x86_64", target_os = "linux"))]
    if imp::lacking(imp::registers()) {
        imp::fail(imp::MESSAGE);
    }
}

#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
mod imp {
    use std::arch::asm;

    /// The message of a processor lacking what the build assumes.
    pub const MESSAGE: &[u8] = b"error: this build of pipeline uses processor instructions this processor lacks.\n\
    The project builds for x86-64-v3 (AVX2, FMA, BMI1/2, LZCNT, MOVBE, F16C: .cargo/config.toml;\n\
    a build with its own RUSTFLAGS assumes what they say). Rebuild it for any x86-64 processor:\n    \
    RUSTFLAGS=\"-C target-cpu=x86-64\" cargo build --release\n\
    (the same outputs, about 8 % slower; README, \"Speed\").\n";

    /// Where `cpuid` reports a feature: leaf 1's ECX, leaf 7's EBX, leaf 0x8000_0001's ECX.
    #[derive(Clone, Copy, Debug, PartialEq)]
    #[repr(u8)]
    pub enum Reg {
        Leaf1Ecx,
        Leaf7Ebx,
        Ext1Ecx,
    }

    /// A feature: its `target_feature` name, whether the build assumes it, where `cpuid`
    /// reports it (Intel SDM vol. 2A, "CPUID"; AMD APM vol. 3 for leaf 0x8000_0001), the
    /// bits of XCR0 the OS sets when it saves the registers it uses, and its name in
    /// Linux's `/proc/cpuinfo` flags.
    pub struct Feature {
        #[cfg_attr(not(test), allow(dead_code, reason = "read by the tests"))]
        pub name: &'static str,
        pub assumed: bool,
        pub reg: Reg,
        pub bit: u32,
        pub xcr0: u32,
        #[cfg_attr(not(test), allow(dead_code, reason = "read by the tests"))]
        pub linux: &'static str,
    }

    macro_rules! feature {
        ($name:tt, $reg:ident, $bit:expr, $xcr0:expr, $linux:expr) => {
            Feature {
                name: $name,
                assumed: cfg!(target_feature = $name),
                reg: Reg::$reg,
                bit: $bit,
                xcr0: $xcr0,
                linux: $linux,
            }
        };
    }

    /// XCR0's bits for the SSE and AVX registers (1–2), and the AVX-512 ones as well (5–7).
    const AVX: u32 = 0b110;
    const AVX512: u32 = 0b1110_0110;

    pub const FEATURES: [Feature; 20] = [
        feature!("sse3", Leaf1Ecx, 0, 0, "pni"),
        feature!("ssse3", Leaf1Ecx, 9, 0, "ssse3"),
        feature!("fma", Leaf1Ecx, 12, AVX, "fma"),
        feature!("cmpxchg16b", Leaf1Ecx, 13, 0, "cx16"),
        feature!("sse4.1", Leaf1Ecx, 19, 0, "sse4_1"),
        feature!("sse4.2", Leaf1Ecx, 20, 0, "sse4_2"),
        feature!("movbe", Leaf1Ecx, 22, 0, "movbe"),
        feature!("popcnt", Leaf1Ecx, 23, 0, "popcnt"),
        feature!("xsave", Leaf1Ecx, 26, 0, "xsave"),
        feature!("avx", Leaf1Ecx, 28, AVX, "avx"),
        feature!("f16c", Leaf1Ecx, 29, AVX, "f16c"),
        feature!("bmi1", Leaf7Ebx, 3, 0, "bmi1"),
        feature!("avx2", Leaf7Ebx, 5, AVX, "avx2"),
        feature!("bmi2", Leaf7Ebx, 8, 0, "bmi2"),
        feature!("avx512f", Leaf7Ebx, 16, AVX512, "avx512f"),
        feature!("avx512dq", Leaf7Ebx, 17, AVX512, "avx512dq"),
        feature!("avx512cd", Leaf7Ebx, 28, AVX512, "avx512cd"),
        feature!("avx512bw", Leaf7Ebx, 30, AVX512, "avx512bw"),
        feature!("avx512vl", Leaf7Ebx, 31, AVX512, "avx512vl"),
        feature!("lzcnt", Ext1Ecx, 5, 0, "abm"),
    ];

    /// The bits of `reg` the build assumes set.
    const fn assumed_bits(reg: Reg) -> u32 {
        let (mut m, mut i) = (0, 0);
        while i < FEATURES.len() {
            let f = &FEATURES[i];
            if f.assumed && f.reg as u8 == reg as u8 {
                m |= 1 << f.bit;
            }
            i += 1;
        }
        m
    }

    /// The bits of XCR0 the build assumes set.
    const fn assumed_xcr0() -> u32 {
        let (mut m, mut i) = (0, 0);
        while i < FEATURES.len() {
            if FEATURES[i].assumed {
                m |= FEATURES[i].xcr0;
            }
            i += 1;
        }
        m
    }

    const LEAF1_ECX: u32 = assumed_bits(Reg::Leaf1Ecx);
    const LEAF7_EBX: u32 = assumed_bits(Reg::Leaf7Ebx);
    const EXT1_ECX: u32 = assumed_bits(Reg::Ext1Ecx);
    const XCR0: u32 = assumed_xcr0();

    /// What the processor and the OS report: 0 for a leaf above the highest one reported,
    /// and XCR0 0 without OSXSAVE.
    #[derive(Clone, Copy, Debug)]
    pub struct Registers {
        pub leaf1_ecx: u32,
        pub leaf7_ebx: u32,
        pub ext1_ecx: u32,
        pub xcr0: u32,
    }

    /// The processor's registers, read in assembly (nothing compiled for other
    /// instructions runs).
    pub fn registers() -> Registers {
        let (leaf1_ecx, leaf7_ebx, ext1_ecx, xcr0): (u32, u32, u32, u32);
        // SAFETY: `cpuid` exists on every x86-64 processor; no leaf above the highest one
        // reported is asked; `xgetbv` only when leaf 1 says the OS enabled it (OSXSAVE,
        // bit 27); RBX, which `cpuid` writes and LLVM reserves, is saved and restored.
        unsafe {
            asm!(
                "mov {save}, rbx",
                // the highest leaf
                "xor eax, eax",
                "xor ecx, ecx",
                "cpuid",
                "mov {top:e}, eax",
                "mov eax, 1",
                "xor ecx, ecx",
                "cpuid",
                "mov {l1:e}, ecx",
                "xor ebx, ebx",
                "cmp {top:e}, 7",
                "jb 2f",
                "mov eax, 7",
                "xor ecx, ecx",
                "cpuid",
                "2:",
                "mov {l7:e}, ebx",
                // the highest extended leaf
                "mov eax, 0x80000000",
                "xor ecx, ecx",
                "cpuid",
                "mov ecx, 0",
                "cmp eax, 0x80000001",
                "jb 3f",
                "mov eax, 0x80000001",
                "xor ecx, ecx",
                "cpuid",
                "3:",
                "mov {e1:e}, ecx",
                "xor eax, eax",
                "bt {l1:e}, 27",
                "jnc 4f",
                "xor ecx, ecx",
                "xgetbv",
                "4:",
                "mov {x:e}, eax",
                "mov rbx, {save}",
                save = out(reg) _,
                top = out(reg) _,
                l1 = out(reg) leaf1_ecx,
                l7 = out(reg) leaf7_ebx,
                e1 = out(reg) ext1_ecx,
                x = out(reg) xcr0,
                out("eax") _,
                out("ecx") _,
                out("edx") _,
                options(nostack, nomem),
            );
        }
        Registers {
            leaf1_ecx,
            leaf7_ebx,
            ext1_ecx,
            xcr0,
        }
    }

    /// Whether `r` lacks a bit the build assumes, decided in assembly.
    pub fn lacking(r: Registers) -> bool {
        let bad: u32;
        // SAFETY: arithmetic on registers only
        unsafe {
            asm!(
                "and {a:e}, {m1}",
                "xor {a:e}, {m1}",
                "and {b:e}, {m7}",
                "xor {b:e}, {m7}",
                "or {a:e}, {b:e}",
                "and {c:e}, {me}",
                "xor {c:e}, {me}",
                "or {a:e}, {c:e}",
                "and {d:e}, {mx}",
                "xor {d:e}, {mx}",
                "or {a:e}, {d:e}",
                a = inout(reg) r.leaf1_ecx => bad,
                b = inout(reg) r.leaf7_ebx => _,
                c = inout(reg) r.ext1_ecx => _,
                d = inout(reg) r.xcr0 => _,
                m1 = const LEAF1_ECX,
                m7 = const LEAF7_EBX,
                me = const EXT1_ECX,
                mx = const XCR0,
                options(pure, nomem, nostack),
            );
        }
        bad != 0
    }

    /// `message` on stderr, then exit code 1, by the C library alone.
    pub fn fail(message: &[u8]) -> ! {
        unsafe extern "C" {
            fn write(fd: i32, buf: *const u8, count: usize) -> isize;
            fn _exit(status: i32) -> !;
        }
        // SAFETY: a valid buffer of that length; `_exit` does not return
        unsafe {
            write(2, message.as_ptr(), message.len());
            _exit(1)
        }
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        fn bit(r: &Registers, f: &Feature) -> bool {
            let v = match f.reg {
                Reg::Leaf1Ecx => r.leaf1_ecx,
                Reg::Leaf7Ebx => r.leaf7_ebx,
                Reg::Ext1Ecx => r.ext1_ecx,
            };
            v & (1 << f.bit) != 0
        }

        #[test]
        fn the_registers_say_what_the_kernel_reports() {
            // /proc/cpuinfo's flags: the kernel's own reading of cpuid (std cannot be
            // asked: it answers true for every feature the build assumes)
            let info = std::fs::read_to_string("/proc/cpuinfo").expect("/proc/cpuinfo");
            let flags: Vec<&str> = info
                .lines()
                .find_map(|l| l.strip_prefix("flags"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, f)| f.split_whitespace().collect())
                .expect("a flags line");
            let r = registers();
            for f in &FEATURES {
                let usable = bit(&r, f) && r.xcr0 & f.xcr0 == f.xcr0;
                assert_eq!(usable, flags.contains(&f.linux), "{}", f.name);
            }
            assert!(!lacking(r), "the tests run where the build runs");
        }

        #[test]
        fn a_missing_bit_is_lacking_exactly_when_the_build_assumes_it() {
            let all = Registers {
                leaf1_ecx: !0,
                leaf7_ebx: !0,
                ext1_ecx: !0,
                xcr0: !0,
            };
            assert!(!lacking(all));
            for f in &FEATURES {
                let mut r = all;
                match f.reg {
                    Reg::Leaf1Ecx => r.leaf1_ecx &= !(1 << f.bit),
                    Reg::Leaf7Ebx => r.leaf7_ebx &= !(1 << f.bit),
                    Reg::Ext1Ecx => r.ext1_ecx &= !(1 << f.bit),
                }
                assert_eq!(lacking(r), f.assumed, "{}", f.name);
            }
            // the OS not saving the YMM registers
            let r = Registers { xcr0: 0b1, ..all };
            assert_eq!(lacking(r), FEATURES.iter().any(|f| f.assumed && f.xcr0 != 0));
            // nor the AVX-512 ones
            let r = Registers { xcr0: AVX, ..all };
            assert_eq!(lacking(r), FEATURES.iter().any(|f| f.assumed && f.xcr0 == AVX512));
        }
    }
}
