//! The files `servod run` writes (`--record`, `--summary-json`), checked
//! before the socket opens: each in a directory that exists, none the same
//! file as another output or as one of the files the run reads (its
//! config, rig or `csv:` reference), so that a slip of the shell never
//! overwrites a configuration with a recording.

use std::path::{Path, PathBuf};

use anyhow::{bail, Result};

/// A file by the flag or key it came from.
pub type Named<'a> = (&'a str, &'a Path);

/// Where `path` is, as far as the file system can tell: the canonical path
/// of the file, or of its directory joined with its name when the file
/// does not exist yet.
fn resolved(path: &Path) -> Option<PathBuf> {
    if let Ok(p) = path.canonicalize() {
        return Some(p);
    }
    let name = path.file_name()?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    dir.canonicalize().ok().map(|d| d.join(name))
}

/// Checks the outputs against each other and the inputs.
pub fn check(outputs: &[Named], inputs: &[Named]) -> Result<()> {
    for (i, &(flag, path)) in outputs.iter().enumerate() {
        let Some(here) = resolved(path) else {
            bail!("{flag} {}: its directory does not exist", path.display());
        };
        if here.is_dir() {
            bail!("{flag} {} is a directory; give a file name", path.display());
        }
        let others = outputs[..i].iter().chain(inputs);
        for &(other_flag, other) in others {
            if resolved(other).is_some_and(|o| o == here) {
                bail!(
                    "{flag} {} is the same file as {other_flag} {}: servod would overwrite it",
                    path.display(),
                    other.display()
                );
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_file_by_two_spellings_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let config = dir.path().join("servod.toml");
        std::fs::write(&config, "").unwrap();
        let spelled = dir.path().join(".").join("servod.toml");
        let e = check(&[("--record", &spelled)], &[("--config", &config)]).unwrap_err();
        assert!(format!("{e}").contains("same file as --config"), "{e}");
        let a = dir.path().join("a.csv");
        let e = check(&[("--record", &a), ("--summary-json", &a)], &[]).unwrap_err();
        assert!(format!("{e}").contains("--summary-json"), "{e}");
        let missing = dir.path().join("no/such/dir/x.csv");
        let e = check(&[("--record", &missing)], &[]).unwrap_err();
        assert!(format!("{e}").contains("directory does not exist"), "{e}");
        check(&[("--record", &a)], &[("--config", &config)]).unwrap();
    }
}
