//! Small shared helpers: atomic file writes, bounded file reads.

use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

/// Seconds as a Duration that never panics: NaN and negatives are zero, anything over 10⁷ s
/// (four months) is 10⁷ s, so adding it to a timeout cannot overflow either.
pub fn secs(v: f64) -> Duration {
    Duration::try_from_secs_f64(v.clamp(0.0, 1e7)).unwrap_or(Duration::ZERO)
}

/// A line on stderr that never panics: a session's notes are not worth a crash when stderr is
/// a full disk (a detached host's host.log) or closed (`2>/dev/full`).
pub fn note_line(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "{}", printable(line));
}

/// `s` safe for a terminal: control characters escaped (`\u{1b}`), so a run directory's name or
/// a status.json from someone else cannot move the cursor, retitle the window or clear the screen;
/// the invisible format characters too (bidi overrides, zero widths), so that what is shown is
/// what is there.
pub fn printable(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        if c.is_control() || invisible(c) {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

/// Unicode's invisible format characters that reorder or hide text: bidi embeddings, overrides
/// and isolates, zero-width spaces and joiners, the word joiner, the byte-order mark.
fn invisible(c: char) -> bool {
    matches!(c, '\u{061C}' | '\u{200B}'..='\u{200F}' | '\u{202A}'..='\u{202E}' | '\u{2060}'..='\u{2064}' | '\u{2066}'..='\u{2069}' | '\u{FEFF}')
}

/// The value this process was given for a long flag (`--flag V` or `--flag=V`), before any `--`.
pub fn flag_value(args: impl Iterator<Item = std::ffi::OsString>, flag: &str) -> Option<String> {
    let mut args = args.skip(1).map(|a| a.to_string_lossy().into_owned());
    let with_eq = format!("{flag}=");
    while let Some(a) = args.next() {
        if a == "--" {
            break;
        }
        if a == flag {
            return args.next();
        }
        if let Some(v) = a.strip_prefix(&with_eq) {
            return Some(v.to_string());
        }
    }
    None
}

/// `s` as one word for a POSIX shell: as it is when plain, else in single quotes.
pub fn shell_word(s: &str) -> String {
    let plain = !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || "/._-+:=,@%".contains(c));
    if plain {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// How long a refused rename is retried on Windows before it is reported.
pub const RENAME_RETRY: Duration = Duration::from_secs(2);

/// A number as an error message shows it: plain when ordinary, in exponent form when tiny or
/// huge (1e-300 would otherwise print 300 digits).
pub fn short_num(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-3..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// Writes `bytes` to `path` atomically: a temporary file beside it, fsync, rename, fsync of the
/// directory (Unix). A crash leaves either the old file or the new one, never a torn one. On
/// Windows the rename is retried for [`RENAME_RETRY`] while another program (a backup tool, an
/// editor, a virus scanner) has the target open without sharing deletion; see docs/windows.md
/// for the durability each system gives.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    crate::blocking::off_runtime(|| write_then_rename(path, bytes))
}

/// [`atomic_write`]'s steps, on the calling thread.
fn write_then_rename(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().ok_or_else(|| std::io::Error::other("no file name"))?;
    let tmp = dir.join(format!(".{}.tmp-{}-{:016x}", name.to_string_lossy(), std::process::id(), unpredictable()));
    let result = (|| {
        // A new file of its own (O_EXCL / CREATE_NEW: never an existing file, never through a
        // link) under a name nobody can guess, so no one can plant the temporary beforehand.
        let mut f = std::fs::OpenOptions::new().write(true).create_new(true).open(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        rename_retrying(&tmp, path, RENAME_RETRY)?;
        #[cfg(unix)]
        if let Ok(d) = std::fs::File::open(dir) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// 64 bits nobody else can predict: std's hash keys come from the operating system's random
/// source. Not the session's seeded RNG, whose draws must replay; a temporary's name never
/// affects a run.
fn unpredictable() -> u64 {
    use std::hash::BuildHasher;
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    std::collections::hash_map::RandomState::new().hash_one(nanos)
}

/// `rename(from, to)`, retried with growing pauses for up to `budget` while the error is one a
/// briefly open target causes on Windows (sharing violation, access denied); then the error says
/// so. Elsewhere a failed rename is final at once.
pub fn rename_retrying(from: &Path, to: &Path, budget: Duration) -> std::io::Result<()> {
    let t0 = Instant::now();
    let mut pause = Duration::from_millis(5);
    loop {
        match std::fs::rename(from, to) {
            Ok(()) => return Ok(()),
            Err(e) if retryable(&e) && t0.elapsed() < budget => {
                std::thread::sleep(pause.min(budget.saturating_sub(t0.elapsed())));
                pause = (pause * 2).min(Duration::from_millis(200));
            }
            Err(e) if retryable(&e) => {
                return Err(std::io::Error::new(
                    e.kind(),
                    format!(
                        "cannot replace {}: {e}; retried for {:.1} s (another program has it open?)",
                        to.display(),
                        budget.as_secs_f64()
                    ),
                ));
            }
            Err(e) => return Err(e),
        }
    }
}

/// Largest text file read (input.json, mamstm.toml, goals, mask files): far above any real one.
pub const MAX_TEXT_BYTES: u64 = 64 << 20;

/// Reads at most `cap` bytes of a regular file (a FIFO or a device is refused at once, see
/// [`crate::plain_file::input`]); a longer one is refused with `InvalidData`, "larger than …",
/// instead of filling memory.
pub fn read_capped(path: &Path, cap: u64) -> std::io::Result<Vec<u8>> {
    read_at_most(crate::plain_file::input(path)?, cap)
}

/// [`read_capped`] of a fixed name in a run directory: a link there is refused, not followed
/// (see [`crate::plain_file::member`]).
pub fn read_member(path: &Path, cap: u64) -> std::io::Result<Vec<u8>> {
    read_at_most(crate::plain_file::member(path)?, cap)
}

/// [`read_member`] at [`MAX_TEXT_BYTES`], as UTF-8 text.
pub fn read_member_text(path: &Path) -> std::io::Result<String> {
    utf8(read_member(path, MAX_TEXT_BYTES)?)
}

/// At most `cap` bytes of an open file, or `InvalidData` when it holds more.
fn read_at_most(f: std::fs::File, cap: u64) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let mut bytes = Vec::new();
    f.take(cap + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > cap {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("larger than {} MiB (not a regular file?)", cap >> 20),
        ));
    }
    Ok(bytes)
}

/// [`read_capped`] at [`MAX_TEXT_BYTES`], as UTF-8 text.
pub fn read_text(path: &Path) -> std::io::Result<String> {
    utf8(read_capped(path, MAX_TEXT_BYTES)?)
}

/// Bytes as UTF-8 text, or `InvalidData`.
fn utf8(bytes: Vec<u8>) -> std::io::Result<String> {
    String::from_utf8(bytes).map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidData, "stream did not contain valid UTF-8"))
}

/// Whether a rename failure is the transient kind: Windows' ERROR_ACCESS_DENIED (5) and
/// ERROR_SHARING_VIOLATION (32) while the target is open elsewhere.
fn retryable(e: &std::io::Error) -> bool {
    cfg!(windows) && matches!(e.raw_os_error(), Some(5 | 32))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn printable_escapes_controls_and_invisible_reordering_characters() {
        assert_eq!(printable("run\u{1b}[2J"), "run\\u{1b}[2J");
        assert_eq!(printable("a\u{202E}b\u{200B}c"), "a\\u{202e}b\\u{200b}c");
        assert_eq!(printable("Å 1.5 nm"), "Å 1.5 nm");
    }

    #[test]
    fn a_flag_value_is_found_in_both_spellings_and_not_after_a_double_dash() {
        let args = |v: &[&str]| v.iter().map(std::ffi::OsString::from).collect::<Vec<_>>().into_iter();
        assert_eq!(
            flag_value(args(&["mamstm", "run", "--config", "a b.toml"]), "--config").as_deref(),
            Some("a b.toml")
        );
        assert_eq!(flag_value(args(&["mamstm", "--input=x.json"]), "--input").as_deref(), Some("x.json"));
        assert_eq!(flag_value(args(&["mamstm", "--", "--input", "x"]), "--input"), None);
        assert_eq!(flag_value(args(&["mamstm", "--inputs", "x"]), "--input"), None);
        assert_eq!(shell_word("runs/2026-ab"), "runs/2026-ab");
        assert_eq!(shell_word("it's here"), "'it'\\''s here'");
    }

    #[test]
    fn atomic_write_replaces_and_leaves_no_temporary() {
        let t = tempfile::tempdir().unwrap();
        let p = t.path().join("plan.json");
        atomic_write(&p, b"one").unwrap();
        atomic_write(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(t.path()).unwrap().count(), 1);
    }

    #[cfg(unix)]
    #[test]
    fn a_temporary_planted_at_the_old_predictable_name_is_never_written_through() {
        // `.status.json.tmp-<pid>` planted as a link made atomic_write overwrite its target.
        let t = tempfile::tempdir().unwrap();
        let victim = t.path().join("victim");
        std::fs::write(&victim, b"root's file").unwrap();
        let p = t.path().join("status.json");
        let planted = t.path().join(format!(".status.json.tmp-{}", std::process::id()));
        std::os::unix::fs::symlink(&victim, &planted).unwrap();
        atomic_write(&p, b"new").unwrap();
        atomic_write(&p, b"newer").unwrap();
        assert_eq!(std::fs::read(&victim).unwrap(), b"root's file");
        assert_eq!(std::fs::read(&p).unwrap(), b"newer");
        assert_eq!(
            std::fs::read_dir(t.path()).unwrap().count(),
            3,
            "victim, link, status.json: no temporary left"
        );
    }

    /// Windows: a target held open without FILE_SHARE_DELETE refuses the rename until released.
    #[cfg(windows)]
    #[test]
    fn rename_over_a_file_held_open_is_retried_then_reported() {
        use std::os::windows::fs::OpenOptionsExt;
        let t = tempfile::tempdir().unwrap();
        let p = t.path().join("checkpoint.json");
        std::fs::write(&p, b"old").unwrap();
        // Read sharing only: no FILE_SHARE_DELETE, as many editors and backup tools open files.
        let hold = || std::fs::OpenOptions::new().read(true).share_mode(1).open(&p).unwrap();
        let h = hold();
        let t0 = Instant::now();
        let e = atomic_write(&p, b"new").unwrap_err();
        assert!(e.to_string().contains("another program has it open"), "{e}");
        assert!(t0.elapsed() >= RENAME_RETRY, "gave up after {:?}", t0.elapsed());
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        drop(h);
        let h = hold();
        let release = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(300));
            drop(h);
        });
        atomic_write(&p, b"new").unwrap();
        release.join().unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new");
        assert_eq!(std::fs::read_dir(t.path()).unwrap().count(), 1, "no temporary left");
    }
}
