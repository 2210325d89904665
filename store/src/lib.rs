//! sa2co-store: what a run leaves on disk, named once.
//!
//! A run folder (what `sa2co train` writes, what `eval`, `run` and `reproduce` read):
//!
//! ```text
//! RUN/config.json        how it was trained          RunFolder::config
//! RUN/metrics.csv        one row per episode         RunFolder::metrics
//! RUN/policy/            the deployable actor        RunFolder::policy      -> PolicyFolder
//! RUN/security/          the frozen security network RunFolder::security    -> SecurityFolder
//! RUN/checkpoint/        where training stands       RunFolder::checkpoint  -> Checkpoint
//! RUN/checkpoint.tmp/    the one being written       (swapped in by RunFolder::swap_in_checkpoint)
//! RUN/checkpoint.old/    the one it replaces
//! ```
//!
//! Every file is written through [`atomic`], so a crash leaves the old file or the new one.

pub mod atomic;
mod json_out;

pub use json_out::JsonOut;

use std::io;
use std::path::{Component, Path, PathBuf};

/// A training run's folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunFolder(PathBuf);

impl RunFolder {
    pub fn new(root: impl Into<PathBuf>) -> Self {
        RunFolder(root.into())
    }
    pub fn root(&self) -> &Path {
        &self.0
    }
    pub fn config(&self) -> PathBuf {
        self.0.join("config.json")
    }
    pub fn metrics(&self) -> PathBuf {
        self.0.join("metrics.csv")
    }
    pub fn policy(&self) -> PolicyFolder {
        PolicyFolder(self.0.join("policy"))
    }
    pub fn security(&self) -> SecurityFolder {
        SecurityFolder(self.0.join("security"))
    }
    /// The guard the run trained under and the one its policy deploys with.
    pub fn guard(&self) -> PathBuf {
        self.0.join("guard.json")
    }
    pub fn checkpoint(&self) -> Checkpoint {
        Checkpoint(self.0.join("checkpoint"))
    }
    /// Where the processes of a co-simulated training write their parts before the swap.
    pub fn checkpoint_tmp(&self) -> Checkpoint {
        Checkpoint(self.0.join("checkpoint.tmp"))
    }
    fn checkpoint_old(&self) -> Checkpoint {
        Checkpoint(self.0.join("checkpoint.old"))
    }

    /// Lets `write` fill `checkpoint.tmp/`, then swaps it in for `checkpoint/`, so a crash at
    /// any moment leaves one whole checkpoint (`checkpoint/`, or `checkpoint.old/` between the
    /// two renames).
    pub fn swap_in_checkpoint<E: From<io::Error>>(&self, write: impl FnOnce(&Checkpoint) -> Result<(), E>) -> Result<(), E> {
        let (tmp, old, ck) = (self.checkpoint_tmp(), self.checkpoint_old(), self.checkpoint());
        let _ = std::fs::remove_dir_all(tmp.dir());
        std::fs::create_dir_all(tmp.dir())?;
        write(&tmp)?;
        atomic::sync_tree(tmp.dir())?;
        let _ = std::fs::remove_dir_all(old.dir());
        if ck.dir().exists() {
            std::fs::rename(ck.dir(), old.dir())?;
        }
        std::fs::rename(tmp.dir(), ck.dir())?;
        atomic::sync_dir(&self.0)?;
        let _ = std::fs::remove_dir_all(old.dir());
        Ok(())
    }

    /// The checkpoint to resume from, after removing what a writer killed half-way left: the
    /// folder is renamed whole, its files atomically, so this is `checkpoint/` or, after a crash
    /// between the two renames, `checkpoint.old/`.
    pub fn latest_checkpoint(&self) -> io::Result<Checkpoint> {
        atomic::remove_stale(&self.0)?;
        let (ck, old) = (self.checkpoint(), self.checkpoint_old());
        Ok(if !ck.dir().exists() && old.dir().exists() { old } else { ck })
    }
}

/// A SAC policy: `sac.json` (sizes, settings, observation normalisation) and the actor's
/// weights, which is all deployment loads; a checkpoint's copy adds the training state.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PolicyFolder(PathBuf);

impl PolicyFolder {
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        PolicyFolder(dir.into())
    }
    pub fn dir(&self) -> &Path {
        &self.0
    }
    pub fn meta(&self) -> PathBuf {
        self.0.join("sac.json")
    }
    pub fn actor(&self) -> PathBuf {
        self.0.join("actor.safetensors")
    }
    /// Critics, targets, temperature and the optimisers' moments.
    pub fn train_state(&self) -> PathBuf {
        self.0.join("train_state.safetensors")
    }
    /// A policy is there once its metadata is (written last).
    pub fn exists(&self) -> bool {
        self.meta().is_file()
    }
}

/// A frozen security-assessment network: `security.json` (buses, scalers, held-out error) and its weights.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SecurityFolder(PathBuf);

impl SecurityFolder {
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        SecurityFolder(dir.into())
    }
    pub fn dir(&self) -> &Path {
        &self.0
    }
    pub fn meta(&self) -> PathBuf {
        self.0.join("security.json")
    }
    pub fn weights(&self) -> PathBuf {
        self.0.join("security.safetensors")
    }
    pub fn exists(&self) -> bool {
        self.meta().is_file()
    }
}

/// Where training stands: the learner's part (SAC, replay), the assessor's part (the security
/// trainer, where it stands) and the run's progress.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Checkpoint(PathBuf);

impl Checkpoint {
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Checkpoint(dir.into())
    }
    pub fn dir(&self) -> &Path {
        &self.0
    }
    pub fn sac(&self) -> PolicyFolder {
        PolicyFolder(self.0.join("sac"))
    }
    pub fn replay(&self) -> PathBuf {
        self.0.join("replay.safetensors")
    }
    pub fn progress(&self) -> PathBuf {
        self.0.join("progress.json")
    }
    pub fn security_trainer(&self) -> PathBuf {
        self.0.join("security_state.safetensors")
    }
    pub fn guard(&self) -> PathBuf {
        self.0.join("guard.json")
    }
}

/// The SA2CO model shipped for a scenario file: `models/<file stem>-sa2co`, beside the scenarios folder.
pub fn shipped_model(scenario: &Path) -> RunFolder {
    let stem = scenario.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
    RunFolder(scenario.parent().unwrap_or(Path::new(".")).join("..").join("models").join(format!("{stem}-sa2co")))
}

/// A path as a user reads it: `.` and `..` resolved by name, relative to the working folder when
/// it lies below it. For what is printed and recorded; the processes are given the path itself.
pub fn shown(p: &Path) -> String {
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            Component::ParentDir if matches!(out.components().next_back(), Some(Component::Normal(_))) => {
                out.pop();
            }
            Component::CurDir => {}
            c => out.push(c),
        }
    }
    let cwd = std::env::current_dir().unwrap_or_default();
    match out.strip_prefix(&cwd) {
        Ok(r) if !r.as_os_str().is_empty() => r.display().to_string(),
        _ => out.display().to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_path_is_shown_without_dots_and_relative_to_the_working_folder() {
        let cwd = std::env::current_dir().unwrap();
        assert_eq!(shown(&cwd.join("scenarios/../models/ieee33-sa2co/./policy")), "models/ieee33-sa2co/policy");
        assert_eq!(shown(Path::new("/elsewhere/a/../b")), "/elsewhere/b");
        assert_eq!(shown(Path::new("../up/x")), "../up/x", "a relative path that climbs keeps its climb");
        assert_eq!(shown(&cwd), cwd.display().to_string());
    }

    #[test]
    fn a_crash_between_the_renames_resumes_from_the_old_checkpoint() {
        let dir = tempfile::tempdir().unwrap();
        let run = RunFolder::new(dir.path());
        run.swap_in_checkpoint(|ck| std::fs::write(ck.progress(), b"1")).unwrap();
        assert_eq!(std::fs::read(run.latest_checkpoint().unwrap().progress()).unwrap(), b"1");
        // What the first rename of the next swap leaves if the process dies before the second.
        std::fs::rename(run.checkpoint().dir(), dir.path().join("checkpoint.old")).unwrap();
        assert_eq!(std::fs::read(run.latest_checkpoint().unwrap().progress()).unwrap(), b"1");
        std::fs::rename(dir.path().join("checkpoint.old"), run.checkpoint().dir()).unwrap();
        // A writer that fails leaves the previous checkpoint in place.
        let r = run.swap_in_checkpoint(|ck| {
            std::fs::write(ck.progress(), b"half")?;
            Err(io::Error::other("simulated crash"))
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read(run.latest_checkpoint().unwrap().progress()).unwrap(), b"1");
        run.swap_in_checkpoint(|ck| std::fs::write(ck.progress(), b"2")).unwrap();
        assert_eq!(std::fs::read(run.latest_checkpoint().unwrap().progress()).unwrap(), b"2");
        assert!(!dir.path().join("checkpoint.old").exists() && !dir.path().join("checkpoint.tmp").exists());
    }
}
