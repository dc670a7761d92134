//! [`OutputError`]: why an output directory cannot be used. A leaf of
//! [`crate::report::output`]; every variant is bad input (exit code 2).

use std::path::PathBuf;

/// Why an output directory cannot be used (bad input: exit code 2).
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The directory already holds the results of an earlier edfj-mc run and `--force` was
    /// not given.
    #[error("{0}: already holds the results of an edfj-mc {1} (manifest.json); pass --force to replace them or choose another --out")]
    HoldsResults(PathBuf, String),
    /// The directory holds files that are not an edfj-mc output: never replaced.
    #[error("{0}: holds files that are not the output of edfj-mc ({1}); edfj-mc replaces only an empty directory or an earlier edfj-mc output (recognised by its manifest.json), even with --force: choose another --out or move them away")]
    Foreign(PathBuf, String),
    /// The path exists and is not a directory.
    #[error("{0}: exists and is not a directory")]
    NotADirectory(PathBuf),
    /// Another process holds the output's lock.
    #[error("{0}: in use by another edfj-mc process ({1}; lock file {2}); wait for it to finish or choose another --out")]
    Locked(PathBuf, String, PathBuf),
    /// The path cannot be an output directory (the root, a directory holding the inputs,
    /// a dangling link, a path inside a file…), in words.
    #[error("{0}: {1}")]
    Refused(PathBuf, String),
    /// The directory cannot be created, read or written.
    #[error("{0}: {1}")]
    Io(PathBuf, std::io::Error),
}
