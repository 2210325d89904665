//! Atomic file writes: a crash leaves either the old file or the new one, never half of one.
//! Write beside the target, fsync, rename over it, fsync the directory.

use std::io::Write;
use std::path::{Path, PathBuf};

/// Temporary sibling of `path` that keeps its extension (some writers choose a format by it).
fn tmp_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".tmp-{}-{name}", std::process::id()))
}

/// Lets `write` produce the file at a temporary path, then moves it into place.
pub fn write_with<E>(path: &Path, write: impl FnOnce(&Path) -> Result<(), E>) -> std::io::Result<()>
where
    E: std::fmt::Display,
{
    let tmp = tmp_path(path);
    if let Err(e) = write(&tmp) {
        let _ = std::fs::remove_file(&tmp);
        return Err(std::io::Error::other(format!("writing {}: {e}", path.display())));
    }
    std::fs::File::open(&tmp)?.sync_all()?;
    std::fs::rename(&tmp, path)?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::File::open(dir)?.sync_all()?;
    }
    Ok(())
}

pub fn write_bytes(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_with(path, |tmp| std::fs::File::create(tmp).and_then(|mut f| f.write_all(bytes)))
}

/// fsyncs every file under `dir` and the folders themselves, so that a folder written file by
/// file and then renamed into place (a training checkpoint) is whole on disk before the rename.
pub fn sync_tree(dir: &Path) -> std::io::Result<()> {
    for entry in std::fs::read_dir(dir)? {
        let p = entry?.path();
        if p.is_dir() {
            sync_tree(&p)?;
        } else {
            std::fs::File::open(&p)?.sync_all()?;
        }
    }
    sync_dir(dir)
}

/// fsyncs a folder, so that the renames inside it are on disk.
pub fn sync_dir(dir: &Path) -> std::io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
}

/// Removes the temporaries of [`write_with`] (`.tmp-PID-…`) that a writer killed half-way left
/// in `dir`, when no process with that pid runs any more. Returns what it removed.
pub fn remove_stale(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut gone = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let p = entry?.path();
        let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let Some(pid) = name.strip_prefix(".tmp-").and_then(|r| r.split_once('-')).and_then(|(pid, _)| pid.parse::<u32>().ok()) else { continue };
        if !Path::new(&format!("/proc/{pid}")).exists() && p.is_file() {
            std::fs::remove_file(&p)?;
            gone.push(p);
        }
    }
    Ok(gone)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_leaves_the_old_file_and_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.json");
        write_bytes(&p, b"old").unwrap();
        let r = write_with(&p, |tmp| {
            std::fs::write(tmp, b"half").unwrap();
            Err("simulated crash")
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        write_bytes(&p, b"new").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new");
    }

    #[test]
    fn stale_temporaries_of_dead_writers_are_removed_live_ones_kept() {
        let dir = tempfile::tempdir().unwrap();
        // pid_max is at most 2^22 on Linux: no process has this pid.
        let dead = dir.path().join(".tmp-4294967295-metrics.csv");
        let live = tmp_path(&dir.path().join("progress.json"));
        let other = dir.path().join(".tmp-notes");
        for p in [&dead, &live, &other] {
            std::fs::write(p, b"half").unwrap();
        }
        assert_eq!(remove_stale(dir.path()).unwrap(), vec![dead.clone()]);
        assert!(!dead.exists() && live.exists() && other.exists());
        sync_tree(dir.path()).unwrap();
    }
}
