//! `build.jsonl` as the director writes it: like journal.jsonl, only whole lines (a failed append
//! is cut back to the last complete line), and a line that could not be written is kept and
//! written first at the next try, so a full disk pauses the build instead of tearing its
//! journal for good.

use crate::session::journal::lines::LineLog;
use std::collections::VecDeque;
use std::path::Path;

/// The build's journal file and the lines still to be written to it.
#[derive(Debug)]
pub struct BuildLog {
    log: LineLog,
    pending: VecDeque<String>,
    /// The last write's error while lines are pending.
    error: Option<String>,
}

impl BuildLog {
    /// Opens (or creates) the file for appending, after cutting it to `good_len` bytes when
    /// given (the whole lines a resume read; a torn tail is dropped).
    pub fn open(path: &Path, good_len: Option<u64>) -> Result<Self, String> {
        let bad = |e: std::io::Error| format!("{}: {e}", path.display());
        if let Some(len) = good_len {
            crate::session::journal::lines::cut(path, len).map_err(bad)?;
        }
        Ok(Self {
            log: LineLog::open(path).map_err(bad)?,
            pending: VecDeque::new(),
            error: None,
        })
    }

    /// Queues one line and writes every queued line it can, in order.
    pub fn write(&mut self, line: String) {
        self.pending.push_back(line);
        let _ = self.flush();
    }

    /// Writes the queued lines; Err names the file and the error while any line is left.
    pub fn flush(&mut self) -> Result<(), String> {
        while let Some(line) = self.pending.front() {
            if let Err(e) = self.log.append(line) {
                let why = format!("{}: {e}", self.log.path().display());
                tracing::error!("build journal: {why}");
                self.error = Some(why.clone());
                return Err(why);
            }
            self.pending.pop_front();
        }
        self.error = None;
        Ok(())
    }

    /// Lines not written yet.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::journal::lines::{Sink, read_lines};

    /// A disk that is full for the next `n` appends, writing half of the first.
    struct FullFor(std::fs::File, u32);

    impl Sink for FullFor {
        fn append(&mut self, bytes: &[u8]) -> std::io::Result<()> {
            if self.1 > 0 {
                self.1 -= 1;
                std::io::Write::write_all(&mut self.0, &bytes[..bytes.len() / 2])?;
                return Err(std::io::Error::from_raw_os_error(if cfg!(windows) { 112 } else { 28 }));
            }
            Sink::append(&mut self.0, bytes)
        }
        fn size(&mut self) -> std::io::Result<u64> {
            Sink::size(&mut self.0)
        }
        fn truncate(&mut self, len: u64) -> std::io::Result<()> {
            Sink::truncate(&mut self.0, len)
        }
    }

    #[test]
    fn a_full_disk_keeps_whole_lines_and_the_line_is_written_later() {
        // A plan line torn at 909 bytes, the next appended onto it: `build --resume` refused
        // "line 4: not JSON" for good.
        let t = tempfile::tempdir().unwrap();
        let p = t.path().join("build.jsonl");
        std::fs::write(&p, b"{\"structure\":1}\n").unwrap();
        let f = crate::session::journal::lines::open_append(&p).unwrap();
        let mut b = BuildLog {
            log: LineLog::with_sink(&p, Box::new(FullFor(f, 3)), 16),
            pending: VecDeque::new(),
            error: None,
        };
        b.write("{\"plan\":{\"n\":1,\"long\":\"xxxxxxxxxxxxxxxx\"}}".into());
        b.write("{\"plan\":{\"n\":2}}".into());
        assert_eq!(b.pending(), 2);
        let e = b.flush().unwrap_err();
        assert!(e.contains("build.jsonl"), "{e}");
        let l = read_lines(&p).unwrap();
        assert_eq!((l.len(), l.torn_bytes), (1, 0), "only whole lines on disk");
        b.flush().unwrap();
        let l = read_lines(&p).unwrap();
        assert_eq!(l.len(), 3);
        let lines: Vec<&str> = l.iter().collect();
        assert!(lines[1].contains("\"n\":1") && lines[2].contains("\"n\":2"), "in order: {:?}", lines);
        assert!(l.iter().all(|x| serde_json::from_str::<serde_json::Value>(x).is_ok()));
    }
}
