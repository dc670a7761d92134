//! A test hook: `EDFJ_FAULT` names points at which the process stops as if killed, so that
//! tests can check every kill point deterministically instead of racing a timer
//! (docs/guarantees.md lists the points and the tests that use them).
//!
//! `EDFJ_FAULT` is a comma-separated list of:
//! - a point name (`after-lock`, `after-progress`, `after-chunk-N`, `after-plants-csv`,
//!   `after-stage-commit`, `after-exchange`, `after-old-moved`, `after-publish`): the process
//!   aborts there (SIGABRT: no destructor runs, no file is cleaned up, as with `kill -9`);
//! - `stop-after-lock`: the process stops itself (SIGSTOP) once it holds the output lock, so
//!   a test can start a second run against it and then let it continue (SIGCONT);
//! - `enospc-at-progress`, `enospc-at-chunk-N`, `enospc-at-stage`: that write fails with
//!   "No space left on device" (ENOSPC), as on a full disk;
//! - `no-exchange`: behave as on a file system without `renameat2(RENAME_EXCHANGE)`.
//!
//! Unset (the normal case) every check is one load of a cached empty list.

use std::sync::OnceLock;

fn points() -> &'static [String] {
    static POINTS: OnceLock<Vec<String>> = OnceLock::new();
    POINTS.get_or_init(|| {
        std::env::var("EDFJ_FAULT")
            .map(|v| {
                v.split(',')
                    .map(|s| s.trim().to_string())
                    .filter(|s| !s.is_empty())
                    .collect()
            })
            .unwrap_or_default()
    })
}

/// `EDFJ_FAULT` lists `name`.
pub fn armed(name: &str) -> bool {
    points().iter().any(|p| p == name)
}

/// Aborts the process when `EDFJ_FAULT` lists `name` (a kill point).
pub fn point(name: &str) {
    if armed(name) {
        eprintln!("edfj-mc: EDFJ_FAULT: aborting at {name}");
        std::process::abort();
    }
}

/// Stops the process (SIGSTOP) when `EDFJ_FAULT` lists `stop-{name}`.
pub fn stop(name: &str) {
    if armed(&format!("stop-{name}")) {
        eprintln!("edfj-mc: EDFJ_FAULT: stopping at {name}");
        // SAFETY: raise has no preconditions.
        unsafe {
            libc::raise(libc::SIGSTOP);
        }
    }
}

/// An ENOSPC error when `EDFJ_FAULT` lists `enospc-at-{name}`.
pub fn io(name: &str) -> std::io::Result<()> {
    if armed(&format!("enospc-at-{name}")) {
        return Err(std::io::Error::from_raw_os_error(libc::ENOSPC));
    }
    Ok(())
}
