//! One process per run directory: an advisory lock on `DIR/.lock`, held by the value that
//! [`run::start`](crate::store::run::start), [`run::resume`](crate::store::run::resume) and
//! their RPO/PPO twins return ([`Locked`]) until it is dropped, which
//! [`run::run_to_end`](crate::store::run::run_to_end) does when the run ends.
//!
//! The lock is the operating system's (`flock(2)` on Linux, through [`std::fs::File::try_lock`]),
//! so it dies with its process: a run killed with `kill -9` leaves its `.lock` file behind, but
//! not locked, and the next `train --resume` takes it at once. The holder writes its pid into the
//! file after locking, so that a refused process can say who holds it. The file is never removed
//! (removing a lock file while another process waits on it would let two hold "the" lock).
//!
//! Every kind of run starts through [`claim_new_run_dir`]: refuse a directory holding a run, build
//! the trainer, create, lock, refuse again.

use anyhow::Context as _;
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::ops::{Deref, DerefMut};
use std::path::{Path, PathBuf};

/// The lock file inside a locked directory.
pub const LOCK: &str = ".lock";

/// Why a directory could not be locked.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another process holds it.
    #[error(
        "{}: in use by another dtpo-train process{}; wait for it to end (or stop it) and try again",
        dir.display(),
        pid.map_or_else(String::new, |p| format!(" (pid {p})"))
    )]
    Held {
        /// The directory.
        dir: PathBuf,
        /// The holder's pid, as it wrote it into the lock file (`None` if not written yet).
        pid: Option<u32>,
    },
    /// The lock file could not be opened or locked.
    #[error("{}: cannot lock ({source})", path.display())]
    Io {
        /// The lock file.
        path: PathBuf,
        /// What failed.
        source: std::io::Error,
    },
}

/// An exclusive lock on a directory, released when dropped (or when its process ends).
#[derive(Debug)]
pub struct DirLock {
    dir: PathBuf,
    // Held open: closing the file releases the lock.
    _file: File,
}

impl DirLock {
    /// Locks the existing directory `dir` without waiting: refused with [`LockError::Held`]
    /// when another process holds it (or another `DirLock` of this process).
    pub fn acquire(dir: &Path) -> Result<DirLock, LockError> {
        let path = dir.join(LOCK);
        let io = |source| LockError::Io {
            path: path.clone(),
            source,
        };
        // Not truncated on open: the holder's pid must survive a refused opener.
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut text = String::new();
                let pid = file
                    .read_to_string(&mut text)
                    .ok()
                    .and_then(|_| text.trim().parse().ok());
                return Err(LockError::Held {
                    dir: dir.to_path_buf(),
                    pid,
                });
            }
            Err(TryLockError::Error(e)) => return Err(io(e)),
        }
        // The pid is a courtesy for the refused: failing to write it does not fail the lock.
        let _ = file
            .set_len(0)
            .and_then(|()| file.rewind())
            .and_then(|()| writeln!(file, "{}", std::process::id()))
            .and_then(|()| file.flush());
        Ok(DirLock {
            dir: dir.to_path_buf(),
            _file: file,
        })
    }

    /// The locked directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

/// Locks `dir` if it is a run directory (it holds a tree run's, an RPO/PPO run's or a
/// distillation's checkpoint, or a lock file): what `polish --out` writes into. `None` for any other directory, which is
/// left as it is.
pub fn lock_if_run_dir(dir: &Path) -> Result<Option<DirLock>, LockError> {
    let names = [
        LOCK,
        crate::store::layout::TREE_CHECKPOINT,
        crate::store::layout::BASELINE_CHECKPOINT,
        crate::store::layout::DISTILL_CHECKPOINT,
    ];
    if names.iter().any(|n| dir.join(n).exists()) {
        DirLock::acquire(dir).map(Some)
    } else {
        Ok(None)
    }
}

/// Claims `dir` for a new run of either kind: refuses a directory that holds a run already,
/// builds the trainer with `make` before creating the directory (a config that does not fit the
/// plant leaves no empty directory behind), creates and locks it, then refuses again (a run may
/// have started there meanwhile). The caller writes the run's first files under the lock.
pub fn claim_new_run_dir<T>(dir: &Path, make: impl FnOnce() -> anyhow::Result<T>) -> anyhow::Result<Locked<T>> {
    let refuse_a_run = || -> anyhow::Result<()> {
        if crate::store::layout::run_kind(dir).is_some() {
            anyhow::bail!(
                "{}: already holds a run; continue it with --resume {0}, or choose another --out",
                dir.display()
            );
        }
        Ok(())
    };
    refuse_a_run()?;
    let trainer = make()?;
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let lock = DirLock::acquire(dir)?;
    refuse_a_run()?;
    Ok(Locked::new(trainer, lock))
}

/// A trainer (or anything else) together with the lock on the run directory it writes to:
/// derefs to the trainer, so it is used like one, and holds the lock until dropped.
#[derive(Debug)]
pub struct Locked<T> {
    inner: T,
    lock: DirLock,
}

impl<T> Locked<T> {
    /// `inner`, holding `lock`.
    pub fn new(inner: T, lock: DirLock) -> Self {
        Locked { inner, lock }
    }

    /// The locked directory.
    pub fn dir(&self) -> &Path {
        self.lock.dir()
    }

    /// The value and the lock apart (drop the lock to release it).
    pub fn into_parts(self) -> (T, DirLock) {
        (self.inner, self.lock)
    }
}

impl<T> Deref for Locked<T> {
    type Target = T;
    fn deref(&self) -> &T {
        &self.inner
    }
}

impl<T> DerefMut for Locked<T> {
    fn deref_mut(&mut self) -> &mut T {
        &mut self.inner
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_is_refused_naming_the_holder_and_freed_on_drop() {
        let dir = tempfile::tempdir().unwrap();
        let first = DirLock::acquire(dir.path()).unwrap();
        let err = DirLock::acquire(dir.path()).unwrap_err();
        let pid = std::process::id();
        assert!(
            matches!(err, LockError::Held { pid: Some(p), .. } if p == pid),
            "{err:?}"
        );
        let line = err.to_string();
        assert!(
            line.contains(&format!("pid {pid}")) && line.contains(&dir.path().display().to_string()),
            "{line}"
        );
        drop(first);
        let again = DirLock::acquire(dir.path()).unwrap();
        assert_eq!(again.dir(), dir.path());
        assert_eq!(
            std::fs::read_to_string(dir.path().join(LOCK)).unwrap().trim(),
            pid.to_string()
        );
    }

    #[test]
    fn a_missing_directory_is_an_io_error() {
        let dir = tempfile::tempdir().unwrap();
        let err = DirLock::acquire(&dir.path().join("nope")).unwrap_err();
        assert!(matches!(err, LockError::Io { .. }), "{err:?}");
    }
}
