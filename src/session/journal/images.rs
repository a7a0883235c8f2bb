//! The scans a run keeps: every scan the session takes as `images/m<n>-<k>-<purpose>.gsf`
//! (Gwyddion Simple Field, `formats::gsf`), `n` manipulations done, the `k`-th scan since,
//! within the disk budget `[journal] images_max_mib`: past it the oldest frames are deleted so
//! that the newest are kept, and overviews are never deleted (a scan that still does not fit is
//! not kept). Only the files named so, regular files in the run's own `images` directory (never
//! a link), are counted and deleted.

use super::layout::{IMAGES, RunDir};
use crate::config::settings::JournalSettings;
use crate::formats::gsf;
use crate::image::{ScanImage, ScanPurpose};
use std::path::{Path, PathBuf};

/// One kept file.
#[derive(Debug, Clone, PartialEq)]
struct Kept {
    /// Its name in `images/`.
    name: String,
    /// Its length.
    bytes: u64,
    /// An overview (kept whatever the budget).
    overview: bool,
}

/// The images of one run directory.
#[derive(Debug)]
pub struct Images {
    /// `<run>/images`.
    dir: PathBuf,
    /// `[journal] save_images`.
    enabled: bool,
    /// `[journal] images_max_mib`, bytes.
    budget: u64,
    /// The files kept, oldest first.
    kept: Vec<Kept>,
    /// Their total length.
    used: u64,
    /// The last (n, k) named.
    last: Option<(u64, u32)>,
    /// The notes said this segment: deleting frames, a scan not kept.
    said: (bool, bool),
}

/// `m<n>-<k>-<purpose>.gsf` → (n, k, purpose); None for any other name.
pub fn parse_name(name: &str) -> Option<(u64, u32, ScanPurpose)> {
    let rest = name.strip_prefix('m')?.strip_suffix(".gsf")?;
    let mut parts = rest.splitn(3, '-');
    let (n, k, p) = (parts.next()?, parts.next()?, parts.next()?);
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    if !(digits(n) && digits(k)) {
        return None;
    }
    Some((n.parse().ok()?, k.parse().ok()?, ScanPurpose::of_name(p)?))
}

/// The name of scan k after n manipulations.
pub fn file_name(n: u64, k: u32, purpose: ScanPurpose) -> String {
    format!("m{n:06}-{k}-{}.gsf", purpose.name())
}

impl Images {
    /// The images of `run`: the files an earlier segment kept are counted in the budget (and
    /// named after); temporaries a kill left behind are removed.
    pub fn open(run: &RunDir, settings: &JournalSettings) -> Self {
        let dir = run.file(IMAGES);
        let mut found: Vec<(u64, u32, Kept)> = Vec::new();
        let real_dir = std::fs::symlink_metadata(&dir).is_ok_and(|m| m.is_dir());
        let entries = if real_dir { std::fs::read_dir(&dir).ok() } else { None };
        for e in entries.into_iter().flatten().flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            // The file's own type and length: a link is never followed.
            let Ok(meta) = e.metadata().map(|m| (m.is_file(), m.len())) else {
                continue;
            };
            if !meta.0 || e.file_type().is_ok_and(|t| t.is_symlink()) {
                continue;
            }
            if name.starts_with('.') && name.contains(".tmp-") {
                let _ = std::fs::remove_file(e.path());
            } else if let Some((n, k, p)) = parse_name(&name) {
                let overview = p.is_overview();
                found.push((
                    n,
                    k,
                    Kept {
                        name,
                        bytes: meta.1,
                        overview,
                    },
                ));
            }
        }
        found.sort_by_key(|f| (f.0, f.1));
        let last = found.last().map(|f| (f.0, f.1));
        let kept: Vec<Kept> = found.into_iter().map(|f| f.2).collect();
        Self {
            dir,
            enabled: settings.save_images,
            budget: settings.images_max_mib.saturating_mul(1 << 20),
            used: kept.iter().map(|k| k.bytes).sum(),
            kept,
            last,
            said: (false, false),
        }
    }

    /// Bytes the kept files take.
    pub fn used(&self) -> u64 {
        self.used
    }

    /// Keeps `img`, taken for `purpose` after `n` manipulations, making room within the budget
    /// first. `Ok(Some(note))` the first time this segment frames are deleted or a scan is not
    /// kept, to be said in the run's events.
    pub fn save(&mut self, img: &ScanImage, n: u64, purpose: ScanPurpose) -> Result<Option<String>, String> {
        if !self.enabled {
            return Ok(None);
        }
        match std::fs::symlink_metadata(&self.dir) {
            // A directory of its own only: a link planted at `images` would take the scans elsewhere.
            Ok(m) if !m.is_dir() => {
                return Err(format!(
                    "{}: is not a directory of its own (a link?); scans are not saved",
                    self.dir.display()
                ));
            }
            Ok(_) => {}
            Err(_) => std::fs::create_dir(&self.dir).map_err(|e| io_err(&self.dir, e))?,
        }
        let (k, name) = self.next_name(n, purpose);
        let provenance = gsf::Provenance {
            manipulation: n,
            scan: k,
            purpose: purpose.name(),
        };
        let bytes = gsf::encode(&gsf::from_image(img, &provenance)).map_err(|e| format!("{name}: {e}"))?;
        let size = bytes.len() as u64;
        let mut notes = Vec::new();
        let deleted = self.make_room(size)?;
        if deleted > 0 && !self.said.0 {
            self.said.0 = true;
            notes.push(format!(
                "images: the budget [journal] images_max_mib = {} MiB is reached: the oldest frames are deleted to keep the newest, overviews are kept",
                self.budget >> 20
            ));
        }
        if self.used + size > self.budget {
            if !self.said.1 {
                self.said.1 = true;
                notes.push(format!(
                    "images: {name} is not kept: the overviews fill the budget [journal] images_max_mib = {} MiB (later scans that do not fit are not kept either)",
                    self.budget >> 20
                ));
            }
            return Ok(join(notes));
        }
        let path = self.dir.join(&name);
        crate::util::atomic_write(&path, &bytes).map_err(|e| io_err(&path, e))?;
        self.last = Some((n, k));
        self.used += size;
        self.kept.push(Kept {
            name,
            bytes: size,
            overview: purpose.is_overview(),
        });
        Ok(join(notes))
    }

    /// The next scan's number and name: k counts the scans since manipulation n, and a name in
    /// use (an earlier segment's, a file nobody should have put there) is never overwritten.
    fn next_name(&self, n: u64, purpose: ScanPurpose) -> (u32, String) {
        let mut k = match self.last {
            Some((m, k)) if m == n => k.saturating_add(1),
            _ => 0,
        };
        loop {
            let name = file_name(n, k, purpose);
            let taken = ScanPurpose::ALL
                .iter()
                .any(|&p| std::fs::symlink_metadata(self.dir.join(file_name(n, k, p))).is_ok());
            if !taken || k == u32::MAX {
                return (k, name);
            }
            k += 1;
        }
    }

    /// Deletes the oldest frames (never an overview) until `size` more bytes fit; how many.
    fn make_room(&mut self, size: u64) -> Result<usize, String> {
        let mut deleted = 0;
        while self.used + size > self.budget {
            let Some(i) = self.kept.iter().position(|k| !k.overview) else { break };
            let path = self.dir.join(&self.kept[i].name);
            // remove_file unlinks a link itself, never what it points to.
            match std::fs::remove_file(&path) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => {
                    return Err(format!(
                        "{}: cannot delete it to stay within [journal] images_max_mib: {e}",
                        path.display()
                    ));
                }
            }
            self.used -= self.kept[i].bytes;
            self.kept.remove(i);
            deleted += 1;
        }
        Ok(deleted)
    }
}

fn io_err(path: &Path, e: std::io::Error) -> String {
    format!("{}: {e}", path.display())
}

fn join(notes: Vec<String>) -> Option<String> {
    (!notes.is_empty()).then(|| notes.join("; "))
}
