//! `pipeline schemas [DIR] [--check]`: writes (or checks) the JSON Schemas of `schemas/`.

use std::path::PathBuf;
use std::process::ExitCode;

use super::exit;

#[derive(clap::Args)]
pub struct SchemasArgs {
    /// Target folder.
    #[arg(default_value = "schemas")]
    dir: PathBuf,
    /// Only compare with the files there; exit 1 if they differ.
    #[arg(long)]
    check: bool,
}

pub fn exec(args: &SchemasArgs) -> ExitCode {
    let files = pipeline::schemas::all();
    let mut differ = Vec::new();
    for (name, text) in &files {
        let path = args.dir.join(name);
        if args.check {
            if std::fs::read_to_string(&path).ok().as_deref() != Some(text.as_str()) {
                differ.push(path);
            }
        } else if let Err(e) = pipeline::io::json::write_text(&path, text) {
            eprintln!("error: {e}");
            return ExitCode::from(exit::FAILURE);
        }
    }
    if args.check && !differ.is_empty() {
        for p in &differ {
            eprintln!(
                "out of date: {} (run `pipeline schemas {}`)",
                p.display(),
                args.dir.display()
            );
        }
        return ExitCode::from(exit::FAILURE);
    }
    if !args.check {
        println!("wrote {} schema(s) to {}", files.len(), args.dir.display());
    }
    ExitCode::SUCCESS
}
