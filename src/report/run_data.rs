//! A run directory read back for its report: the journal's steps, the goals reached, the plan,
//! a build's report, a measured mask, the settings and the kept images. The directory is
//! untrusted: every fixed name is opened as a plain file (no link followed), every file is read
//! up to a cap, and a line that does not parse is counted, not fatal.

use crate::config::mask_file::MaskFileDoc;
use crate::session::journal::images::parse_name;
use crate::session::journal::layout::{BUILD_JOURNAL, CONFIG, EVENTS, IMAGES, INPUT, JOURNAL, PLAN, RunDir};
use crate::session::journal::status::Status;
use serde::Deserialize;
use std::io::{BufRead, Read};
use std::path::{Path, PathBuf};

/// Largest journal or event file read, bytes (a 100 000-step journal is about 60 MB).
const MAX_LINES_FILE: u64 = 1 << 30;
/// Largest settings file shown, bytes.
const MAX_TEXT: u64 = 1 << 20;

/// A moiety's position as the journal has it.
#[derive(Debug, Clone, Copy, Default, Deserialize)]
pub struct Seen {
    /// x, lab nm.
    pub x_nm: f64,
    /// y, lab nm.
    pub y_nm: f64,
}

/// One manipulation: the journal record's fields the report draws.
#[derive(Debug, Clone, Deserialize)]
pub struct Step {
    /// Manipulation number, from 1.
    pub n: u64,
    /// Which moiety.
    #[serde(default)]
    pub moiety: usize,
    /// Index of its goal.
    #[serde(default)]
    pub goal_index: usize,
    /// The goal, lab nm.
    pub goal_nm: [f64; 2],
    /// Distance to the goal after the manipulation, nm.
    pub d_after_nm: f64,
    /// Reward.
    pub reward: f64,
    /// Where the moiety was before.
    pub before: Seen,
    /// Where it was after.
    pub after: Seen,
    /// Vertical or lateral.
    #[serde(default)]
    pub mode: String,
    /// Instrument time since the previous record, s (0 in journals from before it was kept).
    #[serde(default)]
    pub instrument_s: f64,
    /// Of it, imaging, s.
    #[serde(default)]
    pub imaging_s: f64,
}

/// A goal reached, from events.jsonl.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reached {
    /// Manipulations it took.
    pub manipulations: u64,
    /// After which manipulation.
    pub after_n: u64,
}

/// One image the run kept.
#[derive(Debug, Clone, PartialEq)]
pub struct Kept {
    /// Manipulation it followed.
    pub n: u64,
    /// Scan number within it.
    pub k: u32,
    /// Whether it is an overview.
    pub overview: bool,
    /// Its file.
    pub path: PathBuf,
}

/// Everything the report shows of one run directory.
#[derive(Debug, Default)]
pub struct RunData {
    /// The directory.
    pub dir: PathBuf,
    /// Its name.
    pub id: String,
    /// status.json, when it parses.
    pub status: Option<Status>,
    /// Journal steps in order.
    pub steps: Vec<Step>,
    /// Journal and event lines that did not parse.
    pub unreadable: usize,
    /// Goals reached, in order.
    pub reached: Vec<Reached>,
    /// The text of the last event that ended a segment (finished, aborted, …).
    pub ending: Option<String>,
    /// Moieties' starting positions and goals (plan.json).
    pub goals: Vec<Vec<[f64; 2]>>,
    /// The goal radius, nm (input.json).
    pub radius_nm: f64,
    /// build-report.json's `build` object, for a build.
    pub build: Option<serde_json::Value>,
    /// Whether the directory is a build's (build.jsonl).
    pub is_build: bool,
    /// A measured mask (mask/mask.json or mask.json), if any.
    pub mask: Option<MaskFileDoc>,
    /// input.json, config.toml and (a build) structure.toml as stored, with their names.
    pub settings: Vec<(String, String)>,
    /// Kept images, in the order taken.
    pub images: Vec<Kept>,
}

impl RunData {
    /// Reads `path`; fails only when it is not a directory mamstm can read as a run (no journal,
    /// no status, no build report).
    pub fn load(path: &Path) -> Result<Self, String> {
        let dir = RunDir::open(path)?;
        let mut d = RunData {
            dir: path.to_path_buf(),
            id: dir.id(),
            radius_nm: 0.3,
            ..Default::default()
        };
        d.status = crate::runs::summary::recognised_status(&dir);
        d.read_journal(&dir);
        d.read_events(&dir);
        d.read_plan(&dir);
        d.read_build(&dir);
        d.read_mask(&dir);
        d.read_settings(&dir);
        d.images = kept_images(&dir.file(IMAGES));
        if d.status.is_none() && d.steps.is_empty() && d.build.is_none() && d.mask.is_none() {
            return Err(format!(
                "{}: not a run directory (no readable status.json, journal.jsonl, build-report.json or mask.json)",
                path.display()
            ));
        }
        Ok(d)
    }

    /// journal.jsonl's steps.
    fn read_journal(&mut self, dir: &RunDir) {
        let (steps, bad) = json_lines::<Step>(&dir.file(JOURNAL));
        self.steps = steps;
        self.unreadable += bad;
    }

    /// events.jsonl: goals reached and the last ending.
    fn read_events(&mut self, dir: &RunDir) {
        let (events, bad) = json_lines::<serde_json::Value>(&dir.file(EVENTS));
        self.unreadable += bad;
        for e in events {
            match e["kind"].as_str() {
                Some("goal_reached") => {
                    let r = Reached {
                        manipulations: e["manipulations"].as_u64().unwrap_or(0),
                        after_n: e["after_n"].as_u64().unwrap_or(0),
                    };
                    // A resume may repeat the last event: one per point in the journal.
                    if self.reached.last() != Some(&r) {
                        self.reached.push(r);
                    }
                }
                Some("finished" | "aborted" | "failed" | "stopped" | "step_limit" | "crashed") => {
                    self.ending = e["text"].as_str().map(crate::util::printable);
                }
                _ => {}
            }
        }
    }

    /// plan.json's goals per moiety.
    fn read_plan(&mut self, dir: &RunDir) {
        let Some(v) = json_file(&dir.file(PLAN)) else { return };
        let moieties = v["moieties"].as_array().cloned().unwrap_or_default();
        self.goals = moieties
            .iter()
            .map(|m| m["goals"].as_array().map(|g| g.iter().filter_map(point).collect()).unwrap_or_default())
            .collect();
        if let Some(r) = json_file(&dir.file(INPUT)).and_then(|i| i["goal"]["radius_nm"].as_f64()) {
            self.radius_nm = r;
        }
    }

    /// build-report.json and whether this is a build.
    fn read_build(&mut self, dir: &RunDir) {
        self.is_build = std::fs::symlink_metadata(dir.file(BUILD_JOURNAL)).is_ok_and(|m| m.is_file());
        self.build = json_file(&dir.file("build-report.json")).and_then(|v| v.get("build").cloned());
        if let Some(r) = self.build.as_ref().and_then(|b| b["radius_nm"].as_f64()) {
            self.radius_nm = r;
        }
    }

    /// A mask the run measured (`A` in the TUI writes mask/mask.json), or the directory's own
    /// mask.json (`mamstm mask`'s output directory).
    fn read_mask(&mut self, dir: &RunDir) {
        for p in [dir.file("mask").join("mask.json"), dir.file("mask.json")] {
            let text = crate::util::read_member(&p, MAX_TEXT).ok().and_then(|b| String::from_utf8(b).ok());
            if let Some(doc) = text.and_then(|t| serde_json::from_str::<MaskFileDoc>(&t).ok()) {
                self.mask = Some(doc);
                return;
            }
        }
    }

    /// The settings files as stored.
    fn read_settings(&mut self, dir: &RunDir) {
        for name in [INPUT, CONFIG, crate::assembly::resume::STRUCTURE_COPY] {
            if let Ok(b) = crate::util::read_member(&dir.file(name), MAX_TEXT) {
                self.settings.push((name.to_string(), String::from_utf8_lossy(&b).into_owned()));
            }
        }
    }
}

/// `[x, y]` from a JSON pair of numbers.
fn point(v: &serde_json::Value) -> Option<[f64; 2]> {
    Some([v.get(0)?.as_f64()?, v.get(1)?.as_f64()?])
}

/// A JSON file of the run directory (no link, at most 16 MiB), when it parses.
fn json_file(p: &Path) -> Option<serde_json::Value> {
    let b = crate::util::read_member(p, 16 << 20).ok()?;
    serde_json::from_slice(&b).ok()
}

/// The lines of a JSON-lines file that parse as `T`, and how many did not (a torn last line
/// after a crash, a hand edit). Missing file: none of either.
fn json_lines<T: serde::de::DeserializeOwned>(p: &Path) -> (Vec<T>, usize) {
    let Ok(f) = crate::plain_file::member(p) else { return (Vec::new(), 0) };
    let (mut out, mut bad) = (Vec::new(), 0);
    for line in std::io::BufReader::new(f.take(MAX_LINES_FILE)).split(b'\n') {
        let Ok(line) = line else { break };
        if line.iter().all(u8::is_ascii_whitespace) {
            continue;
        }
        match serde_json::from_slice::<T>(&line) {
            Ok(v) => out.push(v),
            Err(_) => bad += 1,
        }
    }
    (out, bad)
}

/// The images in `dir` named as a run names them, in the order taken; links and other files
/// are left out.
fn kept_images(dir: &Path) -> Vec<Kept> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
    let mut out: Vec<Kept> = entries
        .flatten()
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let (n, k, overview) = match parse_name(&name) {
                Some((n, k, purpose)) => (n, k, purpose.is_overview()),
                None => old_name(&name).map(|(n, k)| (n, k, false))?,
            };
            Some(Kept {
                n,
                k,
                overview,
                path: e.path(),
            })
        })
        .collect();
    out.sort_by_key(|i| (i.n, i.k));
    out
}

/// `m<n>-<k>.f32`, the name of a frame kept by runs from before the .gsf files → (n, k).
fn old_name(name: &str) -> Option<(u64, u32)> {
    let (n, k) = name.strip_prefix('m')?.strip_suffix(".f32")?.split_once('-')?;
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    (digits(n) && digits(k)).then(|| Some((n.parse().ok()?, k.parse().ok()?)))?
}
