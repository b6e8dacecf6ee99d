//! Property tests of the study loader: random bytes, and random mutations of the default
//! study (lines deleted, duplicated, re-indented, values replaced, bytes flipped), never
//! panic, and every problem reported has its line. Seeded (ChaCha8).

use crate::common::random::Rng;
use crate::config::{load::DEFAULT_STUDY, load::StudyError, load::load_str};

const CASES: u64 = 300;

/// One to three line-level or byte-level mutations of `text`.
fn mutate(rng: &mut Rng, text: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for _ in 0..1 + rng.below(3) {
        let i = rng.below(lines.len().max(1) as u64) as usize;
        if lines.is_empty() {
            break;
        }
        match rng.below(6) {
            0 => {
                lines.remove(i);
            }
            1 => {
                let l = lines[i].clone();
                lines.insert(i, l);
            }
            2 => lines[i] = format!("  {}", lines[i]),
            3 => lines[i] = lines[i].trim_start().to_string(),
            4 => {
                // a value replaced by something of another type
                if let Some((k, _)) = lines[i].split_once(": ") {
                    let v = ["9", "-1", "[]", "{}", "null", "x y", "'", "[1, [2]]", "1e400"][rng.below(9) as usize];
                    lines[i] = format!("{k}: {v}");
                }
            }
            _ => {
                let mut b = lines[i].clone().into_bytes();
                if !b.is_empty() {
                    let j = rng.below(b.len() as u64) as usize;
                    b[j] = b"{}[]:,-#&*!|>'\"%@` \t"[rng.below(20) as usize];
                }
                lines[i] = String::from_utf8_lossy(&b).into_owned();
            }
        }
    }
    lines.join("\n")
}

#[test]
fn studies_never_panic_and_every_problem_has_its_line() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    assert!(load_str(DEFAULT_STUDY, "default.yaml", &dir).is_ok());
    let mut rng = Rng::derived(11, "study");
    let (mut valid, mut invalid) = (0, 0);
    for k in 0..CASES {
        let text = if k.is_multiple_of(6) {
            let n = rng.below(600) as usize;
            (0..n)
                .map(|_| char::from(b" \n-:[]{}abc019#\"'"[rng.below(17) as usize]))
                .collect()
        } else {
            mutate(&mut rng, DEFAULT_STUDY)
        };
        match load_str(&text, "mutated.yaml", &dir) {
            Ok(_) => valid += 1,
            Err(StudyError::Invalid { problems, .. }) => {
                invalid += 1;
                assert!(!problems.is_empty(), "case {k}");
                for p in &problems {
                    assert!(p.line > 0, "case {k}: a problem without its line: {p:?}\n{text}");
                    assert!(!p.message.is_empty(), "case {k}");
                }
            }
            Err(e) => panic!("case {k}: {e}"),
        }
    }
    assert!(valid > 0 && invalid > CASES / 3, "{valid} valid, {invalid} invalid");
}
