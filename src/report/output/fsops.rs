//! File-system steps that are atomic: writing a file (temporary + rename), swapping two
//! directories (`renameat2(RENAME_EXCHANGE)` on Linux), and flushing a directory entry.

use super::fault;
use std::io::{self, Write};
use std::path::Path;

/// Writes `bytes` to `path` atomically: to a temporary file in the same directory
/// (`name.ext.tmp`), flushed to disk, then renamed over `path`. A failure (a full disk)
/// removes the temporary file and leaves `path` as it was.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    write_renamed(path, bytes, true)
}

/// Writes `bytes` to a temporary file and renames it over `path`, flushed to disk first
/// when `sync`. Without `sync` a kill still leaves either the old file or the whole new one;
/// only a power loss may leave it short, which is for files whose reader checks their size
/// (a campaign's chunk files: `--resume` recomputes a chunk whose files do not check out).
pub fn write_renamed(path: &Path, bytes: &[u8], sync: bool) -> io::Result<()> {
    let tmp = path.with_extension(format!(
        "{}.tmp",
        path.extension()
            .map(|e| e.to_string_lossy().to_string())
            .unwrap_or_default()
    ));
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        if sync {
            f.sync_all()?;
        }
        Ok(())
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, path)
}

/// [`write_atomic`], failing with ENOSPC when `EDFJ_FAULT` lists `enospc-at-{fault_name}`.
pub fn write_atomic_at(path: &Path, bytes: &[u8], fault_name: &str) -> io::Result<()> {
    fault::io(fault_name)?;
    write_atomic(path, bytes)
}

/// [`write_renamed`] without a flush to disk, with the fault hook of [`write_atomic_at`].
pub fn write_renamed_at(path: &Path, bytes: &[u8], fault_name: &str) -> io::Result<()> {
    fault::io(fault_name)?;
    write_renamed(path, bytes, false)
}

/// Swaps `a` and `b` (both must exist) in one step. `Ok(false)` when the file system or
/// the kernel cannot (then nothing changed).
pub fn exchange(a: &Path, b: &Path) -> io::Result<bool> {
    if fault::armed("no-exchange") {
        return Ok(false);
    }
    exchange_impl(a, b)
}

#[cfg(target_os = "linux")]
fn exchange_impl(a: &Path, b: &Path) -> io::Result<bool> {
    use std::ffi::CString;
    use std::os::unix::ffi::OsStrExt;
    let ca = CString::new(a.as_os_str().as_bytes())?;
    let cb = CString::new(b.as_os_str().as_bytes())?;
    // SAFETY: both paths are NUL-terminated strings that outlive the call.
    let r = unsafe {
        libc::syscall(
            libc::SYS_renameat2,
            libc::AT_FDCWD,
            ca.as_ptr(),
            libc::AT_FDCWD,
            cb.as_ptr(),
            libc::RENAME_EXCHANGE,
        )
    };
    if r == 0 {
        return Ok(true);
    }
    let e = io::Error::last_os_error();
    match e.raw_os_error() {
        Some(libc::EINVAL) | Some(libc::ENOSYS) | Some(libc::EOPNOTSUPP) => Ok(false),
        _ => Err(e),
    }
}

#[cfg(not(target_os = "linux"))]
fn exchange_impl(_: &Path, _: &Path) -> io::Result<bool> {
    Ok(false)
}

/// Flushes the entries of directory `dir` (after a rename in it) to disk.
pub fn sync_dir(dir: &Path) -> io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
}

/// Removes `p` (a file or a directory tree) if it exists. A tree with read-only
/// directories in it (an earlier output someone made read-only) is made writable by its
/// owner first.
pub fn remove_any(p: &Path) -> io::Result<()> {
    match std::fs::symlink_metadata(p) {
        Ok(m) if m.is_dir() => std::fs::remove_dir_all(p).or_else(|e| {
            if e.kind() != io::ErrorKind::PermissionDenied {
                return Err(e);
            }
            let _ = make_dirs_writable(p);
            std::fs::remove_dir_all(p)
        }),
        Ok(_) => std::fs::remove_file(p),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e),
    }
}

fn make_dirs_writable(dir: &Path) -> io::Result<()> {
    use std::os::unix::fs::PermissionsExt;
    let mut perm = std::fs::metadata(dir)?.permissions();
    perm.set_mode(perm.mode() | 0o700);
    std::fs::set_permissions(dir, perm)?;
    for e in std::fs::read_dir(dir)? {
        let e = e?;
        if e.file_type()?.is_dir() {
            make_dirs_writable(&e.path())?;
        }
    }
    Ok(())
}

/// Has every allocation of `bytes` or more mapped on its own, so that freeing it returns it
/// to the system at once: glibc otherwise raises this threshold to the largest block freed
/// so far (up to 32 MB), after which the large buffers of the aggregation's sorts come from
/// its arenas and their freed space is still counted in the peak RSS of the phase after.
/// A no-op elsewhere.
pub fn map_large_allocations(bytes: usize) {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes the allocator's policy for later allocations.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, bytes.min(i32::MAX as usize) as i32);
    }
}

/// Returns freed heap memory to the system (glibc keeps it in its per-thread arenas, so a
/// phase that freed its buffers would otherwise still count them in the peak RSS of the
/// next). A no-op elsewhere.
pub fn release_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only returns free memory of the allocator's own arenas.
    unsafe {
        libc::malloc_trim(0);
    }
}
