//! Output directories that never lose results: refuse to overwrite an earlier run unless
//! asked, stage every file in a hidden sibling directory, and move it into place only when
//! the whole output is complete (each file by an atomic rename).

use std::io;
use std::path::{Path, PathBuf};

/// Files whose presence means "this directory holds results".
pub const RESULT_MARKERS: &[&str] = &[
    "metrics.json",
    "trajectory.csv",
    "manifest.json",
    "summary.json",
    "plants.csv",
];

/// Why an output directory cannot be used (bad input: exit code 2).
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The directory already holds results and `--force` was not given.
    #[error("{0}: already holds results ({1}); pass --force to overwrite or choose another --out")]
    HoldsResults(PathBuf, String),
    /// The path exists and is not a directory.
    #[error("{0}: exists and is not a directory")]
    NotADirectory(PathBuf),
    /// The directory cannot be created or written.
    #[error("{0}: {1}")]
    Io(PathBuf, io::Error),
}

/// Checks that `dir` may receive results: absent, empty of results, or `force`.
pub fn check_writable(dir: &Path, force: bool) -> Result<(), OutputError> {
    if !dir.exists() {
        let parent = dir
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        if !parent.exists() {
            std::fs::create_dir_all(parent).map_err(|e| OutputError::Io(parent.into(), e))?;
        }
        return Ok(());
    }
    if !dir.is_dir() {
        return Err(OutputError::NotADirectory(dir.into()));
    }
    if !force {
        let found: Vec<&str> = RESULT_MARKERS
            .iter()
            .copied()
            .filter(|m| dir.join(m).exists())
            .collect();
        if !found.is_empty() {
            return Err(OutputError::HoldsResults(dir.into(), found.join(", ")));
        }
    }
    Ok(())
}

/// A staging area for one output directory.
pub struct Staged {
    target: PathBuf,
    stage: PathBuf,
}

impl Staged {
    /// Creates the hidden staging directory next to `target`.
    pub fn new(target: &Path) -> io::Result<Self> {
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_else(|| "out".into());
        let parent = target
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let stage = parent.join(format!(".{name}.partial-{}", std::process::id()));
        if stage.exists() {
            std::fs::remove_dir_all(&stage)?;
        }
        std::fs::create_dir_all(&stage)?;
        Ok(Self {
            target: target.to_path_buf(),
            stage,
        })
    }

    /// Where to write a file (relative path inside the output).
    pub fn path(&self, rel: &str) -> PathBuf {
        let p = self.stage.join(rel);
        if let Some(parent) = p.parent() {
            let _ = std::fs::create_dir_all(parent);
        }
        p
    }

    /// Moves everything into the target directory: the whole directory at once when the
    /// target does not exist, else file by file (each rename atomic).
    pub fn commit(self) -> io::Result<PathBuf> {
        if !self.target.exists() {
            std::fs::rename(&self.stage, &self.target)?;
        } else {
            move_tree(&self.stage, &self.target)?;
            std::fs::remove_dir_all(&self.stage)?;
        }
        Ok(self.target.clone())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        // Left over only when commit was not reached: remove the partial output.
        let _ = std::fs::remove_dir_all(&self.stage);
    }
}

fn move_tree(from: &Path, to: &Path) -> io::Result<()> {
    std::fs::create_dir_all(to)?;
    for entry in std::fs::read_dir(from)? {
        let entry = entry?;
        let dest = to.join(entry.file_name());
        if entry.file_type()?.is_dir() {
            move_tree(&entry.path(), &dest)?;
        } else {
            std::fs::rename(entry.path(), dest)?;
        }
    }
    Ok(())
}

/// Writes `bytes` to `path` atomically: to a temporary file in the same directory
/// (`name.ext.tmp`), flushed to disk, then renamed over `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    use std::io::Write as _;
    let tmp = path.with_extension(format!(
        "{}.tmp",
        path.extension()
            .map(|e| e.to_string_lossy().to_string())
            .unwrap_or_default()
    ));
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)
}
