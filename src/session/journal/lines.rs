//! Append-only JSON-lines files: every append is one `write` of a whole line followed by
//! `fdatasync`; a failed append is cut back so the file only ever holds complete lines plus, after
//! a kill mid-write, at most one torn tail that readers detect and drop.

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Where a line log writes: a file, or an injected writer in fault tests.
pub trait Sink: Send {
    /// Appends bytes at the end and makes them durable.
    fn append(&mut self, bytes: &[u8]) -> io::Result<()>;
    /// Current size in bytes.
    fn size(&mut self) -> io::Result<u64>;
    /// Cuts the file back to `len` bytes.
    fn truncate(&mut self, len: u64) -> io::Result<()>;
}

impl Sink for File {
    fn append(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.write_all(bytes)?;
        // Data only: the size change is metadata fdatasync still flushes (it is needed to read the data back).
        self.sync_data()
    }
    fn size(&mut self) -> io::Result<u64> {
        Ok(self.metadata()?.len())
    }
    fn truncate(&mut self, len: u64) -> io::Result<()> {
        self.set_len(len)?;
        self.sync_data()
    }
}

/// An append-only file of lines.
pub struct LineLog {
    path: PathBuf,
    sink: Box<dyn Sink>,
    /// Bytes known to be complete lines.
    len: u64,
}

impl std::fmt::Debug for LineLog {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LineLog").field("path", &self.path).field("len", &self.len).finish()
    }
}

/// Opens `path` for appending, creating it (never through a link, see
/// [`crate::plain_file::member_with`]); the caller has cut any torn tail first.
pub fn open_append(path: &Path) -> io::Result<File> {
    crate::plain_file::member_with(path, OpenOptions::new().create(true).append(true))
}

impl LineLog {
    /// Opens (or creates) a log whose content is all complete lines.
    pub fn open(path: &Path) -> io::Result<Self> {
        let mut f = open_append(path)?;
        let len = f.size()?;
        Ok(Self::with_sink(path, Box::new(f), len))
    }

    /// A log on an injected writer that already holds `len` bytes of complete lines.
    pub fn with_sink(path: &Path, sink: Box<dyn Sink>, len: u64) -> Self {
        Self {
            path: path.to_path_buf(),
            sink,
            len,
        }
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one line (without its newline) durably; on failure the file is cut back to its
    /// last complete line so that nothing already written is damaged by a partial write.
    /// The write and its fsync run off the async runtime ([`crate::blocking`]).
    pub fn append(&mut self, line: &str) -> io::Result<()> {
        crate::blocking::off_runtime(|| self.append_here(line))
    }

    fn append_here(&mut self, line: &str) -> io::Result<()> {
        self.repair()?;
        let mut buf = Vec::with_capacity(line.len() + 1);
        buf.extend_from_slice(line.as_bytes());
        buf.push(b'\n');
        match self.sink.append(&buf) {
            Ok(()) => {
                self.len += buf.len() as u64;
                Ok(())
            }
            Err(e) => {
                let _ = self.repair();
                Err(e)
            }
        }
    }

    /// Cuts a partial line left by a failed append (a no-op when there is none).
    fn repair(&mut self) -> io::Result<()> {
        if self.sink.size()? != self.len {
            self.sink.truncate(self.len)?;
        }
        Ok(())
    }
}

/// The complete lines of a file and what follows the last one. The lines stay one text: a file
/// of 30 million one-byte lines costs its 60 MB, not 30 million Strings (1.9 GB).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Lines {
    /// Complete lines, each with its newline.
    text: String,
    /// Bytes of complete lines.
    pub good_len: u64,
    /// Bytes after the last newline: a line torn by a kill mid-write.
    pub torn_bytes: u64,
}

impl Lines {
    /// The complete lines, without their newlines, in file order.
    pub fn iter(&self) -> std::str::SplitTerminator<'_, char> {
        self.text.split_terminator('\n')
    }

    /// How many complete lines there are.
    pub fn len(&self) -> usize {
        self.text.bytes().filter(|&b| b == b'\n').count()
    }

    /// Whether there is no complete line.
    pub fn is_empty(&self) -> bool {
        self.text.is_empty()
    }
}

/// Reads a lines file (absent = empty); invalid UTF-8 is an error naming the line.
pub fn read_lines(path: &Path) -> Result<Lines, String> {
    read_lines_capped(path, u64::MAX / 2, usize::MAX)
}

/// [`read_lines`] of a file of at most `max_bytes`, each line at most `max_line` bytes: a file
/// or a line beyond them is refused before it fills memory (a tampered build.jsonl held one
/// line of 400 MB).
pub fn read_lines_capped(path: &Path, max_bytes: u64, max_line: usize) -> Result<Lines, String> {
    let f = match crate::plain_file::member(path) {
        Ok(f) => f,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(Lines::default()),
        Err(e) => return Err(format!("{}: cannot open: {e}", path.display())),
    };
    let mut bytes = Vec::new();
    f.take(max_bytes.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    if bytes.len() as u64 > max_bytes {
        return Err(format!(
            "{}: larger than {} MiB; allowed: at most {} MiB",
            path.display(),
            max_bytes >> 20,
            max_bytes >> 20
        ));
    }
    if let Some((i, l)) = bytes.split(|&b| b == b'\n').enumerate().find(|(_, l)| l.len() > max_line) {
        return Err(format!(
            "{} line {}: {} bytes; allowed: at most {} KiB a line",
            path.display(),
            i + 1,
            l.len(),
            max_line >> 10
        ));
    }
    let good = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let torn_bytes = (bytes.len() - good) as u64;
    bytes.truncate(good);
    let text = String::from_utf8(bytes).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        let line = e.as_bytes()[..at].iter().filter(|&&b| b == b'\n').count() + 1;
        format!("{} line {line}: not UTF-8", path.display())
    })?;
    Ok(Lines {
        text,
        good_len: good as u64,
        torn_bytes,
    })
}

/// Cuts a file to `len` bytes durably (drops a torn tail before appending).
pub fn cut(path: &Path, len: u64) -> io::Result<()> {
    let f = crate::plain_file::member_with(path, OpenOptions::new().write(true))?;
    f.set_len(len)?;
    f.sync_data()
}

/// The last complete line of a file, read from its end (cheap on long journals).
pub fn last_line(path: &Path) -> Option<String> {
    let mut f = crate::plain_file::member(path).ok()?;
    let size = f.metadata().ok()?.len();
    let from = size.saturating_sub(64 * 1024);
    f.seek(SeekFrom::Start(from)).ok()?;
    let mut tail = Vec::new();
    f.read_to_end(&mut tail).ok()?;
    let end = tail.iter().rposition(|&b| b == b'\n')?;
    let start = tail[..end].iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    String::from_utf8(tail[start..end].to_vec()).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A file that accepts half of the next append and then reports a full disk.
    struct HalfThenFull(std::fs::File, bool);

    impl Sink for HalfThenFull {
        fn append(&mut self, bytes: &[u8]) -> io::Result<()> {
            if self.1 {
                self.1 = false;
                self.0.write_all(&bytes[..bytes.len() / 2])?;
                // The system's "disk full": ENOSPC on Unix, ERROR_DISK_FULL on Windows.
                return Err(io::Error::from_raw_os_error(if cfg!(windows) { 112 } else { 28 }));
            }
            self.0.append(bytes)
        }
        fn size(&mut self) -> io::Result<u64> {
            self.0.size()
        }
        fn truncate(&mut self, len: u64) -> io::Result<()> {
            Sink::truncate(&mut self.0, len)
        }
    }

    #[test]
    fn torn_tail_is_separated_from_complete_lines() {
        let t = tempfile::tempdir().unwrap();
        let p = t.path().join("j.jsonl");
        std::fs::write(&p, b"{\"a\":1}\n{\"a\":2}\n{\"a\"").unwrap();
        let l = read_lines(&p).unwrap();
        assert_eq!(l.iter().collect::<Vec<_>>(), vec!["{\"a\":1}", "{\"a\":2}"]);
        assert_eq!(l.len(), 2);
        assert_eq!((l.good_len, l.torn_bytes), (16, 4));
        cut(&p, l.good_len).unwrap();
        assert_eq!(read_lines(&p).unwrap().torn_bytes, 0);
        assert_eq!(last_line(&p).as_deref(), Some("{\"a\":2}"));
        assert_eq!(read_lines(&t.path().join("absent")).unwrap(), Lines::default());
    }

    #[test]
    fn failed_append_leaves_only_complete_lines() {
        let t = tempfile::tempdir().unwrap();
        let p = t.path().join("j.jsonl");
        let mut log = LineLog::open(&p).unwrap();
        log.append("one").unwrap();
        let f = open_append(&p).unwrap();
        let mut log = LineLog::with_sink(&p, Box::new(HalfThenFull(f, true)), 4);
        assert!(log.append("two-two-two").is_err());
        assert_eq!(std::fs::read(&p).unwrap(), b"one\n");
        log.append("three").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"one\nthree\n");
    }
}
