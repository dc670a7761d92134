//! Which directory `--out` names, checked before anything is written: the path is resolved
//! (symbolic links followed, missing parents noted) and refused when it cannot be an output:
//! the root, a directory holding an input, the current directory or one above it, a path
//! inside a regular file, a dangling link, a link loop, a read-only or unreachable place.
//! [`inspect`] then says what an existing directory holds.

use super::error::OutputError;
use std::ffi::OsString;
use std::io;
use std::path::{Component, Path, PathBuf};

/// A resolved output directory.
#[derive(Clone, Debug)]
pub struct Target {
    /// The path as given (for messages).
    pub given: PathBuf,
    /// Its resolved parent (which may not exist yet).
    pub parent: PathBuf,
    /// Its final name.
    pub name: OsString,
    /// Ancestors that do not exist yet, outermost first (created when the output is opened).
    pub missing: Vec<PathBuf>,
}

impl Target {
    /// The resolved path.
    pub fn real(&self) -> PathBuf {
        self.parent.join(&self.name)
    }

    /// A sibling of the output: `PARENT/.NAME<suffix>`.
    pub fn sibling(&self, suffix: &str) -> PathBuf {
        let mut n = OsString::from(".");
        n.push(&self.name);
        n.push(suffix);
        self.parent.join(n)
    }
}

/// What an existing output directory holds.
#[derive(Clone, Debug, PartialEq)]
pub enum OutState {
    /// It does not exist.
    Absent,
    /// An empty directory.
    Empty,
    /// An earlier edfj-mc output: its manifest.json names this tool (and the command).
    Results(String),
    /// Anything else: the first few entries, in words.
    Foreign(String),
}

fn refused(p: &Path, why: impl Into<String>) -> OutputError {
    OutputError::Refused(p.to_path_buf(), why.into())
}

/// Maps the error of looking up `p` (or a path below it) into words.
fn lookup_error(given: &Path, e: io::Error) -> OutputError {
    match e.raw_os_error() {
        Some(libc::ENOTDIR) => refused(
            given,
            "lies inside a regular file (a component of the path is not a directory)",
        ),
        Some(libc::ELOOP) => refused(given, "cannot be resolved: a symbolic link loop"),
        Some(libc::EACCES) => refused(given, "cannot be reached (permission denied)"),
        Some(libc::ENAMETOOLONG) => refused(given, "the path is too long"),
        _ => OutputError::Io(given.to_path_buf(), e),
    }
}

/// Checks `given` and resolves it (see the module docs). Writes nothing.
pub fn resolve(given: &Path, inputs: &[&Path]) -> Result<Target, OutputError> {
    if given.as_os_str().is_empty() {
        return Err(refused(given, "an empty path"));
    }
    let target = match std::fs::symlink_metadata(given) {
        Ok(_) => existing(given)?,
        Err(e) if e.kind() == io::ErrorKind::NotFound => absent(given)?,
        Err(e) => return Err(lookup_error(given, e)),
    };
    check_writable(&target)?;
    check_not_an_input(&target, inputs)?;
    Ok(target)
}

/// An existing path (or link): it must be a directory.
fn existing(given: &Path) -> Result<Target, OutputError> {
    let md = match std::fs::metadata(given) {
        Ok(md) => md,
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            return Err(refused(
                given,
                "is a dangling symbolic link (its target does not exist)",
            ))
        }
        Err(e) => return Err(lookup_error(given, e)),
    };
    if !md.is_dir() {
        return Err(OutputError::NotADirectory(given.to_path_buf()));
    }
    let real = std::fs::canonicalize(given).map_err(|e| lookup_error(given, e))?;
    split(given, &real, Vec::new())
}

/// A path that does not exist: its nearest existing ancestor must be a directory, and the
/// rest plain names.
fn absent(given: &Path) -> Result<Target, OutputError> {
    let mut missing = Vec::new();
    let mut p = given.to_path_buf();
    let ancestor = loop {
        let parent = match p.parent() {
            Some(q) if !q.as_os_str().is_empty() => q.to_path_buf(),
            _ => PathBuf::from("."),
        };
        match std::fs::symlink_metadata(&parent) {
            Ok(_) => match std::fs::metadata(&parent) {
                Ok(md) if md.is_dir() => break parent,
                Ok(_) => {
                    return Err(refused(
                        given,
                        format!("lies inside a regular file ({})", parent.display()),
                    ))
                }
                Err(e) if e.kind() == io::ErrorKind::NotFound => {
                    return Err(refused(
                        given,
                        format!("{} is a dangling symbolic link", parent.display()),
                    ))
                }
                Err(e) => return Err(lookup_error(given, e)),
            },
            Err(e) if e.kind() == io::ErrorKind::NotFound => missing.push(parent.clone()),
            Err(e) => return Err(lookup_error(given, e)),
        }
        p = parent;
    };
    missing.reverse();
    let rest = given.strip_prefix(&ancestor).unwrap_or(given);
    if rest
        .components()
        .any(|c| !matches!(c, Component::Normal(_)))
    {
        return Err(refused(
            given,
            "has `.` or `..` after a directory that does not exist; give a plain path",
        ));
    }
    let base = std::fs::canonicalize(&ancestor).map_err(|e| lookup_error(given, e))?;
    let real = base.join(rest);
    let missing = missing
        .iter()
        .map(|m| base.join(m.strip_prefix(&ancestor).unwrap_or(m)))
        .collect();
    split(given, &real, missing)
}

fn split(given: &Path, real: &Path, missing: Vec<PathBuf>) -> Result<Target, OutputError> {
    match (real.parent(), real.file_name()) {
        (Some(parent), Some(name)) => Ok(Target {
            given: given.to_path_buf(),
            parent: parent.to_path_buf(),
            name: name.to_os_string(),
            missing,
        }),
        _ => Err(refused(
            given,
            "is the root directory; an output needs a directory of its own",
        )),
    }
}

fn access(p: &Path, mode: libc::c_int) -> io::Result<()> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(p.as_os_str().as_bytes())?;
    // SAFETY: a NUL-terminated path that outlives the call.
    if unsafe { libc::access(c.as_ptr(), mode) } == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// The place where files will be created (the nearest existing directory) and the output
/// itself, when it exists, must be writable.
fn check_writable(t: &Target) -> Result<(), OutputError> {
    let real = t.real();
    let base = t
        .missing
        .first()
        .and_then(|m| m.parent())
        .unwrap_or(&t.parent)
        .to_path_buf();
    let mut places = vec![(base, "directory")];
    if t.missing.is_empty() && real.exists() {
        places.push((real, "output directory"));
    }
    for (p, what) in places {
        if let Err(e) = access(&p, libc::W_OK | libc::X_OK) {
            let why = match e.raw_os_error() {
                Some(libc::EROFS) => format!("{} is on a read-only file system", p.display()),
                Some(libc::EACCES) | Some(libc::EPERM) => {
                    format!("the {what} {} is not writable", p.display())
                }
                _ => format!("{}: {e}", p.display()),
            };
            return Err(refused(&t.given, why));
        }
    }
    Ok(())
}

/// The output must not hold the inputs (nor be the current directory or above it): it may
/// be replaced as a whole.
fn check_not_an_input(t: &Target, inputs: &[&Path]) -> Result<(), OutputError> {
    let real = t.real();
    for input in inputs {
        if let Ok(i) = std::fs::canonicalize(input) {
            if i.starts_with(&real) {
                return Err(refused(
                    &t.given,
                    format!(
                        "holds the input {}; write the output elsewhere (an output directory is replaced as a whole)",
                        input.display()
                    ),
                ));
            }
        }
    }
    if std::env::current_dir().is_ok_and(|cwd| cwd.starts_with(&real)) {
        return Err(refused(
            &t.given,
            "is the current directory or one above it; choose a directory of its own",
        ));
    }
    Ok(())
}

/// What `dir` holds (see [`OutState`]).
pub fn inspect(dir: &Path) -> Result<OutState, OutputError> {
    let entries = match std::fs::read_dir(dir) {
        Ok(d) => d,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(OutState::Absent),
        Err(e) => return Err(OutputError::Io(dir.to_path_buf(), e)),
    };
    let mut names: Vec<String> = entries
        .map(|e| e.map(|e| e.file_name().to_string_lossy().into_owned()))
        .collect::<Result<_, _>>()
        .map_err(|e| OutputError::Io(dir.to_path_buf(), e))?;
    if names.is_empty() {
        return Ok(OutState::Empty);
    }
    if let Some(command) = our_manifest(dir) {
        return Ok(OutState::Results(command));
    }
    names.sort();
    let shown: Vec<String> = names
        .iter()
        .take(5)
        .map(|n| {
            if n == ".partial" {
                format!("{n}, an interrupted run of an earlier edfj-mc version")
            } else {
                n.clone()
            }
        })
        .collect();
    let more = if names.len() > 5 {
        format!(" and {} more", names.len() - 5)
    } else {
        String::new()
    };
    Ok(OutState::Foreign(format!("{}{more}", shown.join(", "))))
}

/// The command named by `dir/manifest.json` when it is a manifest of this tool.
fn our_manifest(dir: &Path) -> Option<String> {
    let bytes = std::fs::read(dir.join("manifest.json")).ok()?;
    let v: serde_json::Value = serde_json::from_slice(&bytes).ok()?;
    (v.get("tool")?.as_str()? == env!("CARGO_PKG_NAME")).then(|| {
        v.get("command")
            .and_then(|c| c.as_str())
            .unwrap_or("command")
            .to_string()
    })
}
