//! Atomic file writes: a temporary file beside the target, then a rename.
//!
//! A result file is either its old complete version or its new complete one,
//! never a truncated mix: a full disk or a crash mid-write leaves the previous
//! version (if any) in place and no stray temporary file behind.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;

/// The temporary name used while `path` is written: hidden, beside it (same
/// file system, so the rename is atomic), tagged with the process id (two
/// processes writing the same folder do not share one), and keeping the
/// extension (the image encoder picks the format from it).
pub fn temp_path(path: &Path) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "file".into());
    let ext = path
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    path.with_file_name(format!(".{stem}.{}.tmp{ext}", std::process::id()))
}

/// Writes `path` by letting `write` fill a temporary file, then renaming it
/// over `path`. On any error the temporary file is removed, `path` keeps its
/// previous content, and the error says that `path` was not written.
pub fn write_with(
    path: &Path,
    write: impl FnOnce(&Path) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let tmp = temp_path(path);
    let result = write(&tmp)
        .and_then(|()| sync(&tmp))
        .and_then(|()| std::fs::rename(&tmp, path).context("cannot rename the temporary file"));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.with_context(|| format!("{} was not written", path.display()))
}

/// Writes `bytes` to `path` atomically (see [`write_with`]).
pub fn write(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    write_with(path, |tmp| {
        let mut f = std::fs::File::create(tmp)?;
        f.write_all(bytes)?;
        Ok(())
    })
}

/// Flushes a written temporary file to the disk, so that the rename never
/// publishes a file whose data is still only in memory.
fn sync(tmp: &Path) -> anyhow::Result<()> {
    std::fs::File::open(tmp)
        .and_then(|f| f.sync_all())
        .with_context(|| format!("cannot flush {}", tmp.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("gpomcp-atomic-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_failed_write_keeps_the_old_file_and_leaves_no_temporary() {
        let d = dir("fail");
        let p = d.join("episode.json");
        write(&p, b"old, complete").unwrap();
        // A writer that dies half-way, as on a full disk.
        let err = write_with(&p, |tmp| {
            std::fs::write(tmp, b"new, trunc")?;
            anyhow::bail!("No space left on device")
        })
        .unwrap_err();
        let msg = format!("{err:#}");
        assert!(msg.contains("episode.json was not written"), "{msg}");
        assert!(msg.contains("No space left"), "{msg}");
        assert_eq!(std::fs::read(&p).unwrap(), b"old, complete");
        let names: Vec<String> = std::fs::read_dir(&d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["episode.json"]);
        write(&p, b"new").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_path_taken_by_a_folder_is_reported_not_written() {
        let d = dir("collide");
        let p = d.join("index.html");
        std::fs::create_dir(&p).unwrap();
        let msg = format!("{:#}", write(&p, b"x").unwrap_err());
        assert!(msg.contains("index.html was not written"), "{msg}");
        assert!(!temp_path(&p).exists());
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn the_temporary_name_keeps_the_extension() {
        let t = temp_path(Path::new("/r/step_001.png"));
        let name = t.file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            name.starts_with(".step_001.") && name.ends_with(".tmp.png"),
            "{name}"
        );
        assert_eq!(t.parent(), Some(Path::new("/r")));
    }
}
