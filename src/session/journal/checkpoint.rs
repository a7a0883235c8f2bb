//! Q-table checkpoints: `q-<mode>-<n>.bin` (species k ≥ 1 of a mixed build:
//! `q-s<k>-<mode>-<n>.bin`) written atomically, then `checkpoint.json` (atomic too)
//! naming the files and the last record each covers, then older tables removed. A crash at any
//! point leaves a checkpoint.json whose tables exist and match the record count it states.

use super::layout::{CHECKPOINT, RunDir};
use crate::learn::Agent;
use crate::learn::qfile::TableHeader;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Schema of checkpoint.json.
pub const CHECKPOINT_SCHEMA: u32 = 1;

/// One mode's table in the checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TableRef {
    /// `vertical` or `lateral`.
    pub mode: String,
    /// The species of a mixed build (absent: 0, the only species of every other run).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub species: usize,
    /// The Q-table's file name in the run directory (absent for the model agent, which keeps no
    /// table; its checkpoints before 2026-12-24 named a table of zeros).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// Records with n up to this are learnt into the table.
    pub through_n: u64,
    /// How long writing it took, ms (for the docs' figures).
    pub write_ms: f64,
    /// The model agent's statistics covering the same records, `e-<mode>-<n>.bin` (absent for
    /// the paper's agent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effects: Option<String>,
}

/// `checkpoint.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// Schema version.
    pub schema: u32,
    /// One entry per mode that has a table.
    pub tables: Vec<TableRef>,
}

impl Default for Checkpoint {
    fn default() -> Self {
        Self {
            schema: CHECKPOINT_SCHEMA,
            tables: Vec::new(),
        }
    }
}

fn is_zero(k: &usize) -> bool {
    *k == 0
}

impl Checkpoint {
    /// The entry of a mode (species 0).
    pub fn table(&self, mode: &str) -> Option<&TableRef> {
        self.table_of(0, mode)
    }

    /// The entry of a species' mode.
    pub fn table_of(&self, species: usize, mode: &str) -> Option<&TableRef> {
        self.tables.iter().find(|t| t.mode == mode && t.species == species)
    }
}

/// How the files of a species' mode begin: `<mode>` for species 0, `s<k>-<mode>` after.
pub fn file_stem(species: usize, mode: &str) -> String {
    if species == 0 { mode.to_string() } else { format!("s{species}-{mode}") }
}

/// Reads checkpoint.json (default when absent); every table it names must be a plain file
/// name in the run directory, `q-<mode>-<n>.bin`, one per known mode.
pub fn read(dir: &RunDir) -> Result<Checkpoint, String> {
    let p = dir.file(CHECKPOINT);
    let cp: Checkpoint = match crate::util::read_member(&p, crate::util::MAX_TEXT_BYTES) {
        Ok(b) => serde_json::from_slice(&b).map_err(|e| format!("{}: {e}", p.display()))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Checkpoint::default()),
        Err(e) => return Err(format!("{}: {e}", p.display())),
    };
    for (i, t) in cp.tables.iter().enumerate() {
        let bad = |m: String| format!("{}: tables[{i}].{m}", p.display());
        let twice = cp.tables[..i].iter().any(|u| u.mode == t.mode && u.species == t.species);
        if !["vertical", "lateral"].contains(&t.mode.as_str()) || twice {
            return Err(bad(format!(
                "mode = {:?}: allowed: \"vertical\" or \"lateral\", each once per species",
                t.mode
            )));
        }
        let stem = file_stem(t.species, &t.mode);
        if t.file.is_none() && t.effects.is_none() {
            return Err(bad(format!("file: missing: allowed: q-{stem}-<n>.bin (or effects: e-{stem}-<n>.bin)")));
        }
        if let Some(f) = &t.file {
            dir.member(f).map_err(|e| bad(format!("file: {e}")))?;
            if !(f.starts_with(&format!("q-{stem}-")) && f.ends_with(".bin")) {
                return Err(bad(format!("file = {f:?}: allowed: q-{stem}-<n>.bin")));
            }
        }
        if let Some(e) = &t.effects {
            dir.member(e).map_err(|m| bad(format!("effects: {m}")))?;
            if !(e.starts_with(&format!("e-{stem}-")) && e.ends_with(".bin")) {
                return Err(bad(format!("effects = {e:?}: allowed: e-{stem}-<n>.bin")));
            }
        }
    }
    Ok(cp)
}

/// Saves an agent's table as covering records up to `through_n` and points checkpoint.json at it.
pub fn save(dir: &RunDir, cp: &mut Checkpoint, agent: &Agent, through_n: u64) -> std::io::Result<()> {
    let effects = agent.effects_bytes();
    save_values(
        dir,
        cp,
        &agent.table_header(),
        agent.species,
        effects.is_none().then(|| agent.q.values()),
        effects.as_deref(),
        through_n,
    )
}

/// An error that names the file it happened to (the kind kept: a full disk stays one).
fn at(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> std::io::Error + '_ {
    move |e| std::io::Error::new(e.kind(), format!("{}: {e}", path.display()))
}

/// [`save`] from a copy of the paper agent's values (action-major; None for the model agent,
/// which keeps no table) or of the model agent's statistics file (None for the paper's agent),
/// as the background writer has them.
pub fn save_values(
    dir: &RunDir,
    cp: &mut Checkpoint,
    header: &TableHeader,
    species: usize,
    values: Option<&[f32]>,
    effects: Option<&[u8]>,
    through_n: u64,
) -> std::io::Result<()> {
    let t0 = Instant::now();
    let mode = header.mode.clone();
    let stem = file_stem(species, &mode);
    let file = values.map(|_| format!("q-{stem}-{through_n:09}.bin"));
    if let (Some(f), Some(v)) = (&file, values) {
        crate::learn::qfile::save_values(&dir.file(f), header, v).map_err(at(&dir.file(f)))?;
    }
    let effects_file = format!("e-{stem}-{through_n:09}.bin");
    if let Some(bytes) = effects {
        crate::util::atomic_write(&dir.file(&effects_file), bytes).map_err(at(&dir.file(&effects_file)))?;
    }
    let entry = TableRef {
        mode: mode.clone(),
        species,
        file: file.clone(),
        through_n,
        write_ms: (t0.elapsed().as_secs_f64() * 1e4).round() / 10.0,
        effects: effects.map(|_| effects_file.clone()),
    };
    let old_effects = cp.table_of(species, &mode).and_then(|t| t.effects.clone());
    let old = cp.table_of(species, &mode).and_then(|t| t.file.clone());
    cp.tables.retain(|t| t.mode != mode || t.species != species);
    cp.tables.push(entry);
    let json = serde_json::to_vec_pretty(cp).map_err(std::io::Error::other)?;
    crate::util::atomic_write(&dir.file(CHECKPOINT), &json).map_err(at(&dir.file(CHECKPOINT)))?;
    // Only now is the old table unreferenced.
    if let Some(o) = old.filter(|o| Some(o) != file.as_ref()) {
        let _ = std::fs::remove_file(dir.file(&o));
    }
    if let Some(o) = old_effects.filter(|o| *o != effects_file) {
        let _ = std::fs::remove_file(dir.file(&o));
    }
    Ok(())
}
