//! `pipeline check [STUDY]`: validates a study (every expanded variant included) without
//! reading any data and reports every problem at once; lists the sessions and variants.

use std::path::PathBuf;
use std::process::ExitCode;

use super::exit;

#[derive(clap::Args)]
pub struct CheckArgs {
    /// The study file (without it: the embedded default study).
    study: Option<PathBuf>,
}

pub fn exec(args: &CheckArgs) -> ExitCode {
    let loaded = match exit::load(args.study.as_deref()) {
        Ok(l) => l,
        Err(e) => return exit::study_error(&e),
    };
    let s = &loaded.study;
    for w in &loaded.warnings {
        eprintln!("{}", w.render(&s.file));
    }
    for p in &loaded.file_problems {
        eprintln!("{}", p.render(&s.file));
    }
    println!("study {:?} ({}): {} session(s)", s.name, s.file, s.sessions.len());
    for sess in &s.sessions {
        let t = &sess.tracker;
        let lists: Vec<String> = {
            let mut distinct: Vec<&Vec<u16>> = t.lists.values().collect();
            distinct.dedup();
            distinct.iter().map(|l| format!("{l:?}")).collect()
        };
        println!(
            "  {:<16} {:<12} {:<40} {} list {} {}",
            sess.id,
            sess.role.name(),
            sess.file,
            t.format.name(),
            lists.join("/"),
            t.units.map_or("", |u| u.name())
        );
    }
    println!("{} variant(s):", s.variants.len());
    for v in &s.variants {
        let params: Vec<String> = v.params.iter().map(|(k, val)| format!("{k}={val}")).collect();
        println!(
            "  {:<40} {}{}",
            v.name,
            v.sweep.as_ref().map_or(String::new(), |w| format!("[sweep {w}] ")),
            if params.is_empty() {
                "(the stages as written)".to_string()
            } else {
                params.join(" ")
            }
        );
    }
    println!("output: {}", s.output_dir.display());
    if loaded.file_problems.is_empty() {
        println!("ok");
        ExitCode::SUCCESS
    } else {
        eprintln!("\n{} file problem(s).", loaded.file_problems.len());
        ExitCode::from(exit::INVALID_STUDY)
    }
}
