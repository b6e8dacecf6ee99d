//! Paths as a study names them: session ids usable as folder names, file stems, lexical
//! cleaning, and paths shown relative to the study (the same on every machine).

use std::path::{Path, PathBuf};

/// A session id must be usable as a folder name everywhere.
pub fn valid_id(id: &str) -> bool {
    !id.is_empty()
        && !id.starts_with('.')
        && id.len() <= 128
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
}

/// The file name without its extensions (`val_01.log.zst` → `val_01`).
pub fn stem(path: &Path) -> String {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    name.split('.').next().unwrap_or("").to_string()
}

/// `a/b/../c` → `a/c`, lexically (no file system access), keeping leading `..`s.
pub fn clean_path(path: &Path) -> PathBuf {
    use std::path::Component;
    let mut out: Vec<Component> = Vec::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir if matches!(out.last(), Some(Component::Normal(_))) => {
                out.pop();
            }
            c => out.push(c),
        }
    }
    if out.is_empty() {
        PathBuf::from(".")
    } else {
        out.iter().collect()
    }
}

///
/// Callers show a study's files with [`as_written`], which knows how the study named them.
pub fn relative_display(path: &Path, base: &Path) -> String {
    pathdiff(path, &clean_path(base)).to_string_lossy().replace('\\', "/")
}

/// A file the study names as `written` (a path or a glob pattern), resolved to `path`
/// against the study's folder `base`, as the study's provenance shows it: relative to the
/// study's folder when written relative, absolute (cleaned) when written absolute. So the
/// same study shows the same whether it is opened by a relative or an absolute path, from
/// any working directory (the stamps hold it: a study of absolute paths opened once as
/// `dir/study.yaml` and once as `/abs/dir/study.yaml` showed `/abs/dir/cal.log` the first
/// time and `cal.log` the second, and every task ran again).
pub fn as_written(path: &Path, written: &str, base: &Path) -> String {
    if Path::new(written).is_absolute() {
        clean_path(path).to_string_lossy().replace('\\', "/")
    } else {
        relative_display(path, base)
    }
}

/// `path` relative to `base` when both are relative or both absolute (`../x` allowed).
pub fn pathdiff(path: &Path, base: &Path) -> PathBuf {
    use std::path::Component;
    let (p, b): (Vec<Component>, Vec<Component>) = (path.components().collect(), base.components().collect());
    if p.first().map(|c| matches!(c, Component::RootDir)) != b.first().map(|c| matches!(c, Component::RootDir)) {
        return path.to_path_buf();
    }
    let common = p.iter().zip(&b).take_while(|(x, y)| x == y).count();
    if b[common..].iter().any(|c| matches!(c, Component::ParentDir)) {
        return path.to_path_buf();
    }
    let mut out = PathBuf::new();
    for _ in common..b.len() {
        out.push("..");
    }
    for c in &p[common..] {
        out.push(c);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths() {
        assert_eq!(clean_path(Path::new("configs/../out")), PathBuf::from("out"));
        assert_eq!(clean_path(Path::new("../a/./b/../c")), PathBuf::from("../a/c"));
        assert_eq!(clean_path(Path::new("a/..")), PathBuf::from("."));
        assert_eq!(
            pathdiff(Path::new("sample_sessions/cal.log"), Path::new("configs")),
            PathBuf::from("../sample_sessions/cal.log")
        );
        assert_eq!(
            pathdiff(Path::new("configs/x.log"), Path::new("configs")),
            PathBuf::from("x.log")
        );
        // as the study wrote it, whether the study's folder is relative or absolute
        for base in [
            Path::new("target/e2e").to_path_buf(),
            Path::new("/w/target/e2e").to_path_buf(),
        ] {
            assert_eq!(as_written(&base.join("cal.log"), "cal.log", &base), "cal.log");
            assert_eq!(
                as_written(&clean_path(&base.join("../s/v.log")), "../s/v.log", &base),
                "../s/v.log"
            );
            assert_eq!(
                as_written(Path::new("/w/target/e2e/cal.log"), "/w/target/e2e/cal.log", &base),
                "/w/target/e2e/cal.log"
            );
            assert_eq!(as_written(Path::new("/w/a/x.log"), "/w/a/*.log", &base), "/w/a/x.log");
        }
        assert_eq!(stem(Path::new("d/val_01.log.zst")), "val_01");
        assert!(valid_id("cal-01.a") && !valid_id(".hidden") && !valid_id("a b") && !valid_id(""));
    }
}
