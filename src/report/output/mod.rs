//! Output directories that are owned, staged and published in one step (docs/guarantees.md).
//!
//! An output `PARENT/NAME` is worked on through an [`OutDir`]:
//!
//! 1. **Resolve** ([`target::resolve`]): the path is checked before anything is written
//!    (exit 2 for the root, a directory holding an input, a path inside a file, a dangling
//!    link, a link loop, a read-only place).
//! 2. **Lock** ([`lock::Lock`]): missing parents are created and an exclusive `flock` is
//!    taken on `PARENT/.NAME.lock` for the whole command; a second process is refused
//!    naming the holder's pid. A kill releases the lock; the file is removed on exit.
//! 3. **Work** in `PARENT/.NAME.partial/`: a campaign's `progress.json` and chunk files
//!    (what `--resume` continues), and `stage/`, where the whole result is assembled.
//! 4. **Publish** ([`OutDir::publish`]) with one rename: `stage/` becomes `NAME` when
//!    `NAME` is absent or an empty directory; an earlier edfj-mc output (replaced only with
//!    `--force`) is swapped with it by `renameat2(RENAME_EXCHANGE)`, or, where the file
//!    system cannot swap, moved into the work directory first. Then the work directory goes.
//!
//! What is never replaced, even with `--force`: a directory that is not empty and has no
//! manifest.json of edfj-mc ([`OutState::Foreign`]). A work directory without a
//! `progress.json` holds no finished work (an interrupted stage) and is removed by the next
//! command on that output; one with a `progress.json` is an interrupted run, continued by
//! `run --resume` or discarded with `--force`.
//!
//! [`check_writable`] and [`Staged::new`]/[`Staged::commit`] are the older two-call form
//! of the same (lock taken at `Staged::new`).

pub mod error;
pub mod fault;
pub mod fsops;
pub mod lock;
pub mod target;

pub use error::OutputError;
pub use fsops::write_atomic;
pub use target::{OutState, Target};

use lock::{Lock, LockError};
use std::io;
use std::path::{Path, PathBuf};

/// The progress file of an interrupted campaign run, in the work directory.
pub const PROGRESS: &str = "progress.json";

/// An output directory held by this process (see the module docs).
#[derive(Debug)]
pub struct OutDir {
    target: Target,
    lock: Option<Lock>,
    /// Parents this process created, outermost first (removed again on a refusal).
    created: Vec<PathBuf>,
    /// Keep what was created (set once work worth keeping exists, or after publishing).
    keep: bool,
}

impl OutDir {
    /// Resolves `given`, creates its missing parents and takes its lock. `inputs` are
    /// paths the output must not contain (the scenario, shards, a campaign).
    pub fn open(given: &Path, inputs: &[&Path]) -> Result<OutDir, OutputError> {
        let target = target::resolve(given, inputs)?;
        let mut out = OutDir {
            lock: None,
            created: Vec::new(),
            keep: false,
            target,
        };
        for m in out.target.missing.clone() {
            match std::fs::create_dir(&m) {
                Ok(()) => out.created.push(m),
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {}
                Err(e) => return Err(OutputError::Io(m, e)),
            }
        }
        let lock_path = out.target.sibling(".lock");
        match Lock::exclusive(&lock_path) {
            Ok(l) => out.lock = Some(l),
            Err(LockError::Held(who)) => {
                return Err(OutputError::Locked(given.to_path_buf(), who, lock_path))
            }
            Err(LockError::Io(e)) => return Err(OutputError::Io(lock_path, e)),
        }
        fault::point("after-lock");
        fault::stop("after-lock");
        Ok(out)
    }

    /// The path as given.
    pub fn path(&self) -> &Path {
        &self.target.given
    }

    /// The resolved path.
    pub fn real(&self) -> PathBuf {
        self.target.real()
    }

    /// The work directory `PARENT/.NAME.partial`.
    pub fn work(&self) -> PathBuf {
        self.target.sibling(".partial")
    }

    /// What the output directory holds now.
    pub fn state(&self) -> Result<OutState, OutputError> {
        target::inspect(&self.real())
    }

    /// Refuses an output that must not be replaced: foreign files always, an earlier
    /// result without `force`.
    pub fn check_replaceable(&self, state: &OutState, force: bool) -> Result<(), OutputError> {
        match state {
            OutState::Absent | OutState::Empty => Ok(()),
            OutState::Results(_) if force => Ok(()),
            OutState::Results(cmd) => Err(OutputError::HoldsResults(
                self.path().to_path_buf(),
                cmd.clone(),
            )),
            OutState::Foreign(what) => Err(OutputError::Foreign(
                self.path().to_path_buf(),
                what.clone(),
            )),
        }
    }

    /// The work directory holds an interrupted campaign run (a `progress.json`).
    pub fn has_interrupted_run(&self) -> bool {
        self.work().join(PROGRESS).exists()
    }

    /// For commands without chunks (`simulate`, `replay`, `merge`): checks the output may
    /// be replaced (an earlier result only with `force`) and clears the work directory
    /// ([`clear_work`](Self::clear_work)).
    pub fn prepare(&mut self, force: bool) -> Result<(), OutputError> {
        let state = self.state()?;
        self.check_replaceable(&state, force)?;
        self.clear_work(force)
    }

    /// Removes an interrupted stage from the work directory. An interrupted campaign run
    /// there is refused unless `discard_run` (then removed too).
    pub fn clear_work(&mut self, discard_run: bool) -> Result<(), OutputError> {
        if self.has_interrupted_run() && !discard_run {
            return Err(OutputError::Refused(
                self.path().to_path_buf(),
                format!(
                    "holds an interrupted campaign run ({}); continue it with `edfj-mc run … --resume` or pass --force to discard it",
                    self.work().display()
                ),
            ));
        }
        self.remove_work()
            .map_err(|e| OutputError::Io(self.work(), e))
    }

    /// Removes the work directory (if any).
    pub fn remove_work(&self) -> io::Result<()> {
        fsops::remove_any(&self.work())
    }

    /// Creates the work directory and keeps it (and the parents) from now on.
    pub fn create_work(&mut self) -> io::Result<PathBuf> {
        let w = self.work();
        std::fs::create_dir_all(&w)?;
        self.keep = true;
        Ok(w)
    }

    /// A fresh `stage/` in the work directory.
    pub fn stage(&mut self) -> io::Result<Staged> {
        let w = self.work();
        let fresh = !w.exists();
        std::fs::create_dir_all(&w)?;
        let stage = w.join("stage");
        fsops::remove_any(&stage)?;
        fsops::remove_any(&w.join("old"))?;
        std::fs::create_dir(&stage)?;
        Ok(Staged {
            dir: stage,
            work: fresh.then_some(w),
            owner: None,
        })
    }

    /// Publishes `stage` as the output (see the module docs), then removes the work
    /// directory. A failure to remove the work directory's remains (e.g. the replaced
    /// output) is reported on stderr, not as an error: the result is in place.
    pub fn publish(&mut self, mut stage: Staged) -> io::Result<PathBuf> {
        fault::point("after-stage-commit");
        let real = self.real();
        let from = stage.dir.clone();
        match target::inspect(&real).map_err(io::Error::other)? {
            OutState::Absent | OutState::Empty => std::fs::rename(&from, &real)?,
            OutState::Results(_) => {
                if fsops::exchange(&from, &real)? {
                    fault::point("after-exchange");
                } else {
                    // Two renames: from here on the work directory holds the old output.
                    self.keep = true;
                    let old = self.work().join("old");
                    std::fs::rename(&real, &old)?;
                    fault::point("after-old-moved");
                    if let Err(e) = std::fs::rename(&from, &real) {
                        std::fs::rename(&old, &real)?;
                        return Err(e);
                    }
                }
            }
            OutState::Foreign(what) => {
                return Err(io::Error::other(format!(
                "files that are not edfj-mc's appeared in the output while it was written ({what})"
            )))
            }
        }
        stage.work = None;
        stage.dir = PathBuf::new();
        self.keep = true;
        fsops::sync_dir(&self.target.parent)?;
        fault::point("after-publish");
        if let Err(e) = self.remove_work() {
            eprintln!(
                "edfj-mc: warning: {} is in place, but its work directory {} could not be removed: {e}",
                self.path().display(),
                self.work().display()
            );
        }
        Ok(self.path().to_path_buf())
    }
}

impl Drop for OutDir {
    fn drop(&mut self) {
        if self.lock.is_none() {
            // Refused at the lock: the output belongs to another process.
            for d in self.created.iter().rev() {
                let _ = std::fs::remove_dir(d);
            }
            return;
        }
        if !self.keep && !self.has_interrupted_run() {
            // Nothing worth keeping: leave the file system as it was.
            let _ = self.remove_work();
        }
        drop(self.lock.take());
        if !self.keep {
            for d in self.created.iter().rev() {
                let _ = std::fs::remove_dir(d);
            }
        }
    }
}

/// A staging directory: the whole output is written here, then published in one step.
/// Dropped unpublished, it is removed (with its work directory when it created it).
pub struct Staged {
    dir: PathBuf,
    /// The work directory, when this stage created it.
    work: Option<PathBuf>,
    /// The output it belongs to, for [`Staged::commit`] (the two-call form).
    owner: Option<Box<OutDir>>,
}

impl Staged {
    /// Opens `target` (resolve, lock) and stages its output: the two-call form, after
    /// [`check_writable`]. An earlier edfj-mc output is replaced at [`commit`](Self::commit)
    /// (the caller checked `--force`); foreign files and an interrupted campaign run are
    /// refused.
    pub fn new(target: &Path) -> io::Result<Self> {
        let mut out = OutDir::open(target, &[]).map_err(io::Error::other)?;
        let state = out.state().map_err(io::Error::other)?;
        out.check_replaceable(&state, true)
            .and_then(|()| out.clear_work(false))
            .map_err(io::Error::other)?;
        let mut s = out.stage()?;
        s.owner = Some(Box::new(out));
        Ok(s)
    }

    /// Where to write a file (relative path inside the output); its directories are created.
    pub fn path(&self, rel: &str) -> PathBuf {
        let p = self.dir.join(rel);
        if let Some(parent) = p.parent() {
            let _ = std::fs::create_dir_all(parent);
        }
        p
    }

    /// Publishes the output opened by [`Staged::new`].
    pub fn commit(mut self) -> io::Result<PathBuf> {
        let mut owner = self.owner.take().ok_or_else(|| {
            io::Error::other("a stage of an OutDir is published by OutDir::publish")
        })?;
        owner.publish(self)
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.dir.as_os_str().is_empty() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
        if let Some(w) = &self.work {
            let _ = std::fs::remove_dir(w);
        }
    }
}

/// A shared lock on the existing output `dir` while it is read (`merge` reading a shard):
/// refused when a process is writing it; `None` when `dir` does not exist or its lock file
/// can be neither created nor found.
pub fn read_lock(dir: &Path) -> Result<Option<Lock>, OutputError> {
    let Ok(real) = std::fs::canonicalize(dir) else {
        return Ok(None); // not there: the command reading it says so
    };
    let (Some(parent), Some(name)) = (real.parent(), real.file_name()) else {
        return Ok(None);
    };
    let mut n = std::ffi::OsString::from(".");
    n.push(name);
    n.push(".lock");
    let path = parent.join(n);
    match Lock::shared(&path) {
        Ok(l) => Ok(l),
        Err(LockError::Held(who)) => Err(OutputError::Locked(dir.to_path_buf(), who, path)),
        Err(LockError::Io(e)) => Err(OutputError::Io(path, e)),
    }
}

/// Checks that `dir` may receive results (absent, empty, or an earlier edfj-mc output with
/// `force`) without writing anything; the two-call form with [`Staged::new`].
pub fn check_writable(dir: &Path, force: bool) -> Result<(), OutputError> {
    let t = target::resolve(dir, &[])?;
    let state = target::inspect(&t.real())?;
    match state {
        OutState::Absent | OutState::Empty => Ok(()),
        OutState::Results(_) if force => Ok(()),
        OutState::Results(cmd) => Err(OutputError::HoldsResults(dir.to_path_buf(), cmd)),
        OutState::Foreign(what) => Err(OutputError::Foreign(dir.to_path_buf(), what)),
    }
}
