//! The output lock: an exclusive `flock(2)` on a lock file beside the output directory
//! (`PARENT/.NAME.lock`), held by the process for as long as it works on the output. The
//! kernel releases it when the process ends in any way (a crash or `kill -9` included), so a
//! stale lock never blocks a later run.
//!
//! The file holds the holder's pid, so that a refused run can name it. It is removed when
//! the holder releases it. Removing a lock file is safe only with the check below: after
//! locking, the holder verifies that the path still names the inode it locked (another
//! process may have removed and re-created it in between), and starts over if not.

use std::fs::File;
use std::io::{self, Read, Seek, Write};
use std::os::unix::fs::MetadataExt;
use std::os::unix::io::AsRawFd;
use std::path::{Path, PathBuf};

/// A held lock (released, and its file removed, on drop).
#[derive(Debug)]
pub struct Lock {
    path: PathBuf,
    file: Option<File>,
}

/// Why a lock could not be taken.
#[derive(Debug)]
pub enum LockError {
    /// Another process holds it: its pid, in words (`pid 1234`, or `pid unknown`).
    Held(String),
    /// The lock file cannot be created or locked.
    Io(io::Error),
}

fn flock(f: &File, op: libc::c_int) -> io::Result<bool> {
    // SAFETY: flock on an open descriptor has no memory-safety preconditions.
    if unsafe { libc::flock(f.as_raw_fd(), op | libc::LOCK_NB) } == 0 {
        return Ok(true);
    }
    let e = io::Error::last_os_error();
    if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
        Ok(false)
    } else {
        Err(e)
    }
}

fn same_file(f: &File, path: &Path) -> io::Result<bool> {
    let a = f.metadata()?;
    match std::fs::metadata(path) {
        Ok(b) => Ok(a.dev() == b.dev() && a.ino() == b.ino()),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(false),
        Err(e) => Err(e),
    }
}

/// The holder's pid as written in its lock file (it writes it right after locking, so a
/// reader may briefly find the file empty).
fn holder(f: &mut File) -> String {
    for _ in 0..50 {
        let mut s = String::new();
        if f.rewind().is_ok() && f.read_to_string(&mut s).is_ok() {
            if let Ok(pid) = s.trim().parse::<u32>() {
                return format!("pid {pid}");
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    "pid unknown".into()
}

impl Lock {
    /// Takes the exclusive lock on `path`, creating the file; `Held` when another process
    /// holds it.
    pub fn exclusive(path: &Path) -> Result<Lock, LockError> {
        loop {
            let mut f = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(path)
                .map_err(LockError::Io)?;
            if !flock(&f, libc::LOCK_EX).map_err(LockError::Io)? {
                return Err(LockError::Held(holder(&mut f)));
            }
            if !same_file(&f, path).map_err(LockError::Io)? {
                continue; // removed by its last holder after we opened it: try again
            }
            f.set_len(0).map_err(LockError::Io)?;
            f.rewind().map_err(LockError::Io)?;
            writeln!(f, "{}", std::process::id()).map_err(LockError::Io)?;
            return Ok(Lock {
                path: path.to_path_buf(),
                file: Some(f),
            });
        }
    }

    /// Takes a shared lock on `path` (`merge` reading a shard), creating the file where it
    /// can; `Ok(None)` when it can neither create nor find it (a place no run can write
    /// either). `Held` when a process holds it exclusively.
    pub fn shared(path: &Path) -> Result<Option<Lock>, LockError> {
        loop {
            let opened = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(path)
                .or_else(|e| match e.kind() {
                    io::ErrorKind::PermissionDenied | io::ErrorKind::ReadOnlyFilesystem => {
                        File::open(path)
                    }
                    _ => Err(e),
                });
            let mut f = match opened {
                Ok(f) => f,
                Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
                Err(e) => return Err(LockError::Io(e)),
            };
            if !flock(&f, libc::LOCK_SH).map_err(LockError::Io)? {
                return Err(LockError::Held(holder(&mut f)));
            }
            if same_file(&f, path).map_err(LockError::Io)? {
                return Ok(Some(Lock {
                    path: path.to_path_buf(),
                    file: Some(f),
                }));
            }
        }
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for Lock {
    fn drop(&mut self) {
        let Some(f) = self.file.take() else { return };
        // Remove the file only while holding it exclusively (a shared holder upgrades,
        // and leaves the file to the others when it cannot).
        if flock(&f, libc::LOCK_EX).unwrap_or(false) && same_file(&f, &self.path).unwrap_or(false) {
            let _ = std::fs::remove_file(&self.path);
        }
        drop(f); // closing the descriptor releases the lock
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_holder_is_refused_with_the_pid_and_the_file_goes_with_the_lock() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(".out.lock");
        let a = Lock::exclusive(&p).unwrap();
        assert_eq!(
            std::fs::read_to_string(&p).unwrap().trim(),
            std::process::id().to_string()
        );
        // flock locks belong to the open file description: a second open conflicts even
        // within one process.
        match Lock::exclusive(&p) {
            Err(LockError::Held(who)) => assert_eq!(who, format!("pid {}", std::process::id())),
            other => panic!("expected Held, got {other:?}"),
        }
        assert!(matches!(Lock::shared(&p), Err(LockError::Held(_))));
        drop(a);
        assert!(!p.exists(), "the lock file is removed with the lock");
        // Shared holders coexist and keep out an exclusive one; the last one removes the file.
        let r1 = Lock::shared(&p).unwrap().unwrap();
        let r2 = Lock::shared(&p).unwrap().unwrap();
        assert!(matches!(Lock::exclusive(&p), Err(LockError::Held(_))));
        drop(r1);
        drop(r2);
        assert!(!p.exists());
        let b = Lock::exclusive(&p).unwrap();
        drop(b);
        assert!(!p.exists());
    }
}
