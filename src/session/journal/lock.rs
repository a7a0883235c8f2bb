//! One process per run: an exclusive lock on `run.lock` in the run directory, taken before
//! anything else is read or written there and held until its journal is dropped at the end of
//! the session, which in `mamstm run` is the end of the process (std's
//! `File::try_lock`: `flock` on Unix, `LockFileEx` on Windows). The operating system drops the
//! lock when the process dies however it dies, so "is the run's process alive" is "is the lock
//! held" — no process ids, no command lines. See docs/journal.md.

use crate::utc::{now_s, utc_human};
use serde::{Deserialize, Serialize};
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The lock file; it also holds the holder's [`Holder`] line (readable on Unix).
pub const LOCK: &str = "run.lock";
/// The holder line again, for readers on Windows: there the whole locked file is unreadable to
/// other processes (`LockFileEx` locks are mandatory).
pub const HOLDER: &str = "run.lock.holder";

/// How long a refused lock is retried: a `mamstm runs` probing the lock at that very moment must
/// not make a resume fail.
const RETRY: Duration = Duration::from_millis(300);

/// Who holds a run's lock.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Holder {
    /// Process id.
    pub pid: u32,
    /// When it took the lock, Unix s.
    pub started_s: f64,
    /// Host name of the machine.
    pub host: String,
}

impl Holder {
    fn me() -> Self {
        Self {
            pid: std::process::id(),
            started_s: now_s(),
            host: host_name(),
        }
    }

    /// `pid 1234 on host lab-pc since 2026-12-15 04:10:02Z`.
    pub fn describe(&self) -> String {
        format!("pid {} on host {} since {}", self.pid, self.host, utc_human(self.started_s))
    }
}

/// Locks this process holds: (canonical directory, open lock file).
static HELD: Mutex<Vec<(PathBuf, File)>> = Mutex::new(Vec::new());

/// Takes the run's lock for the rest of this process's life (again: no-op). A run held by another
/// process is refused with one line naming the holder.
pub fn hold(dir: &Path) -> Result<(), String> {
    let key = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
    let mut held = HELD.lock().unwrap_or_else(|p| p.into_inner());
    if held.iter().any(|(k, _)| *k == key) {
        return Ok(());
    }
    let path = dir.join(LOCK);
    let bad = |e: std::io::Error| format!("{}: cannot lock the run: {e}", path.display());
    // Never through a link planted at the name (it would truncate the link's target).
    let mut f = crate::plain_file::member_with(&path, OpenOptions::new().read(true).write(true).create(true)).map_err(bad)?;
    let t0 = Instant::now();
    loop {
        // std's file locks are stable since 1.89; rust-version (1.85) is behind the code base
        // already (let chains need 1.88): see the report on raising it.
        #[allow(clippy::incompatible_msrv)]
        match f.try_lock() {
            Ok(()) => break,
            Err(TryLockError::WouldBlock) if t0.elapsed() < RETRY => std::thread::sleep(Duration::from_millis(20)),
            Err(TryLockError::WouldBlock) => return Err(in_use(dir)),
            Err(TryLockError::Error(e)) => return Err(bad(e)),
        }
    }
    let line = serde_json::to_string(&Holder::me()).map_err(|e| e.to_string())? + "\n";
    // Through the locked handle (the only one that may write it on Windows), then the copy.
    f.set_len(0)
        .and_then(|()| f.write_all(line.as_bytes()))
        .and_then(|()| f.sync_all())
        .map_err(bad)?;
    crate::util::atomic_write(&dir.join(HOLDER), line.as_bytes()).map_err(|e| format!("{}: {e}", dir.join(HOLDER).display()))?;
    held.push((key, f));
    Ok(())
}

/// Gives the run's lock up (the run's [`super::Journal`] is dropped: its session is over; a
/// library user may hand the run to another process). Closing the file releases the lock.
pub fn release(dir: &Path) {
    let key = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
    HELD.lock().unwrap_or_else(|p| p.into_inner()).retain(|(k, _)| *k != key);
}

/// The refusal: `runs/X: in use by another mamstm process (pid … on host … since …)`.
fn in_use(dir: &Path) -> String {
    let who = read_holder(dir).map_or("holder not recorded yet".into(), |h| h.describe());
    format!(
        "{}: the run is in use by another mamstm process ({who}); one process per run (lock {})",
        dir.display(),
        dir.join(LOCK).display()
    )
}

/// The holder line recorded in the directory (the lock file, else its copy).
pub fn read_holder(dir: &Path) -> Option<Holder> {
    let parse = |p: PathBuf| -> Option<Holder> {
        let mut s = String::new();
        crate::plain_file::member(&p).ok()?.read_to_string(&mut s).ok()?;
        serde_json::from_str(s.trim()).ok()
    };
    parse(dir.join(LOCK)).or_else(|| parse(dir.join(HOLDER)))
}

/// Whether some process holds the run's lock (this one included). A directory without a lock
/// file has never been locked by a live process of this version.
pub fn is_held(dir: &Path) -> bool {
    let key = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
    if HELD.lock().unwrap_or_else(|p| p.into_inner()).iter().any(|(k, _)| *k == key) {
        return true;
    }
    let Ok(f) = crate::plain_file::member(&dir.join(LOCK)) else {
        return false;
    };
    // A shared lock conflicts with the holder's exclusive one; taken, it is dropped at once.
    #[allow(clippy::incompatible_msrv)]
    match f.try_lock_shared() {
        Ok(()) => false,
        Err(TryLockError::WouldBlock) => true,
        Err(TryLockError::Error(_)) => false,
    }
}

/// This machine's name (for the holder line).
fn host_name() -> String {
    #[cfg(unix)]
    {
        let mut buf = [0u8; 256];
        // SAFETY: gethostname writes at most buf.len() bytes into buf.
        if unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) } == 0 {
            let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
            return String::from_utf8_lossy(&buf[..end]).into_owned();
        }
        "unknown".into()
    }
    #[cfg(not(unix))]
    {
        std::env::var("COMPUTERNAME").unwrap_or_else(|_| "unknown".into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hold_is_idempotent_and_records_the_holder() {
        let t = tempfile::tempdir().unwrap();
        let dir = t.path();
        assert!(!is_held(t.path()), "no lock file yet");
        hold(dir).unwrap();
        hold(dir).unwrap();
        assert!(is_held(t.path()));
        let h = read_holder(t.path()).unwrap();
        assert_eq!(h.pid, std::process::id());
        assert!(!h.host.is_empty());
        assert!(h.describe().starts_with(&format!("pid {} on host ", h.pid)));
    }
}
