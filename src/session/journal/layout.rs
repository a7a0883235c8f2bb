//! The run directory: `runs/<UTC timestamp>-<short id>/` and the names of the files in it.

pub use crate::utc::{now_s, utc_human, utc_stamp};
use std::path::{Path, PathBuf};

/// Step records, one JSON line per manipulation.
pub const JOURNAL: &str = "journal.jsonl";
/// Events, one JSON line each.
pub const EVENTS: &str = "events.jsonl";
/// Run state for `mamstm runs`.
pub const STATUS: &str = "status.json";
/// Which Q-table files are the last checkpoint and which records they cover.
pub const CHECKPOINT: &str = "checkpoint.json";
/// Copy of input.json as given.
pub const INPUT: &str = "input.json";
/// Copy of the mask file input.json names, if any (a resume reads this, not the original).
pub const INPUT_MASK: &str = "input-mask.json";
/// Largest number of species of a mixed build (one input file each in the run directory).
pub const MAX_SPECIES: usize = 16;

/// The input of species k ≥ 1 of a mixed build (species 0's is [`INPUT`]), masks as pairs.
pub fn species_input(k: usize) -> String {
    format!("input-s{k}.json")
}

/// The config as used (defaults filled in).
pub const CONFIG: &str = "config.toml";
/// Moieties, goals, laps, seed.
pub const PLAN: &str = "plan.json";
/// The directory of the kept scans (`[journal] save_images`; see `journal::images`).
pub const IMAGES: &str = "images";
/// A build's own journal (its plans and moves, beside the session's); its presence marks a build.
pub const BUILD_JOURNAL: &str = "build.jsonl";

/// The `--config` and `--input` the run's last segment was started with, as absolute paths, so
/// that a hint printed by another process (`ctl`, `attach`, `runs`) names them too.
pub const LAUNCH: &str = "launch.json";

/// Flags a resume must be given again: without them it reads the defaults (other safety limits,
/// or an input.json whose spaces differ, which it refuses).
const RESUME_FLAGS: [&str; 2] = ["--config", "--input"];

/// Writes [`LAUNCH`] from this process's own flags (a run's start, each resume).
pub fn record_launch(dir: &RunDir) -> std::io::Result<()> {
    let mut flags = serde_json::Map::new();
    for flag in RESUME_FLAGS {
        if let Some(v) = crate::util::flag_value(std::env::args_os(), flag) {
            let abs = std::path::absolute(&v).unwrap_or_else(|_| PathBuf::from(&v));
            flags.insert(flag.into(), abs.display().to_string().into());
        }
    }
    let json = serde_json::to_vec_pretty(&flags).map_err(std::io::Error::other)?;
    crate::util::atomic_write(&dir.file(LAUNCH), &json)
}

/// The flags [`LAUNCH`] holds (none when it is absent, unreadable or not a map of strings).
fn launched_with(dir: &Path) -> serde_json::Map<String, serde_json::Value> {
    let bytes = crate::util::read_member(&dir.join(LAUNCH), 64 << 10).unwrap_or_default();
    serde_json::from_slice(&bytes).unwrap_or_default()
}

/// The command that continues the run in `dir`: `mamstm run|build --resume DIR` with the
/// `--config` and `--input` the run was started with ([`LAUNCH`]), else this process's own.
pub fn resume_command(dir: &Path) -> String {
    let cmd = if dir.join(BUILD_JOURNAL).is_file() { "build" } else { "run" };
    let mut line = format!("mamstm {cmd} --resume {}", crate::util::shell_word(&dir.display().to_string()));
    let launched = launched_with(dir);
    for flag in RESUME_FLAGS {
        let stored = launched.get(flag).and_then(|v| v.as_str()).map(str::to_string);
        if let Some(v) = stored.or_else(|| crate::util::flag_value(std::env::args_os(), flag)) {
            // Read from the run directory: no control character reaches the terminal.
            line.push_str(&format!(" {flag} {}", crate::util::shell_word(&crate::util::printable(&v))));
        }
    }
    line
}

/// A run directory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunDir {
    /// Its path.
    pub path: PathBuf,
}

impl RunDir {
    /// Creates a fresh run directory under `runs_dir`; fails with a clear message when it cannot
    /// be created or written (checked before the instrument is touched).
    pub fn create(runs_dir: &Path) -> Result<Self, String> {
        let bad = |p: &Path, e: std::io::Error| format!("run directory {}: not writable: {e}", p.display());
        if runs_dir.exists() && !runs_dir.is_dir() {
            return Err(format!(
                "runs directory {}: is a file; allowed: a directory (config [journal] runs_dir, --runs-dir)",
                runs_dir.display()
            ));
        }
        std::fs::create_dir_all(runs_dir).map_err(|e| bad(runs_dir, e))?;
        crate::plain_file::check_private_dir(runs_dir, "runs directory")?;
        let path = runs_dir.join(format!("{}-{:04x}", utc_stamp(now_s()), run_id()));
        std::fs::create_dir(&path).map_err(|e| bad(&path, e))?;
        let probe = path.join(".probe");
        std::fs::write(&probe, b"").map_err(|e| bad(&path, e))?;
        let _ = std::fs::remove_file(probe);
        let d = Self { path };
        super::lock::hold(&d.path)?;
        Ok(d)
    }

    /// An existing run directory, locked for this process (see [`super::lock`]): refused while
    /// another process holds it.
    pub fn lock(path: &Path) -> Result<Self, String> {
        let d = Self::open(path)?;
        crate::plain_file::check_private_dir(path, "run directory")?;
        if let Some(parent) = std::fs::canonicalize(path).ok().as_deref().and_then(Path::parent) {
            crate::plain_file::check_private_dir(parent, "runs directory")?;
        }
        super::lock::hold(&d.path)?;
        Ok(d)
    }

    /// An existing run directory (it must hold a status or a journal).
    pub fn open(path: &Path) -> Result<Self, String> {
        let d = Self { path: path.to_path_buf() };
        if !d.file(STATUS).exists() && !d.file(JOURNAL).exists() {
            return Err(format!("{}: not a run directory (no {STATUS} or {JOURNAL})", path.display()));
        }
        Ok(d)
    }

    /// A file in the directory.
    pub fn file(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }

    /// A file named by one of the run directory's own files (checkpoint.json, input.json): a
    /// run directory may come from a colleague or a backup, so only a plain name inside it is
    /// accepted — no separator, no `..`, no drive, not a symbolic link — and nothing outside the
    /// directory can be read, written or deleted through it.
    pub fn member(&self, name: &str) -> Result<PathBuf, String> {
        let plain = !name.is_empty()
            && name != "."
            && name != ".."
            && !name.chars().any(|c| matches!(c, '/' | '\\' | ':' | '\0'))
            && Path::new(name).is_relative();
        if !plain {
            return Err(format!("{name:?} is not a plain file name inside the run directory"));
        }
        let p = self.path.join(name);
        match std::fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => Err(format!("{name:?} is a symbolic link (only files inside the run directory are read)")),
            // A FIFO would block whoever opens it, a device never end: plain files only (a
            // member that does not exist yet is the caller's to make).
            Ok(m) if !m.is_file() => Err(format!("{name:?} is not a regular file")),
            _ => Ok(p),
        }
    }

    /// The directory's name (its id).
    pub fn id(&self) -> String {
        self.path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
    }
}

/// A short id that tells apart runs started in the same second (from the clock's nanoseconds and
/// the process id; no random draw, so seeded runs stay replayable).
fn run_id() -> u16 {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let h = crate::learn::qfile::fnv1a(&[nanos.to_le_bytes(), std::process::id().to_le_bytes()].concat());
    (h ^ (h >> 16) ^ (h >> 32) ^ (h >> 48)) as u16
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamps_known_times() {
        assert_eq!(utc_stamp(0.0), "19700101T000000Z");
        assert_eq!(utc_human(951_782_400.0), "2000-02-29 00:00:00Z");
        assert_eq!(utc_stamp(1_735_689_599.0), "20241231T235959Z");
    }
}
