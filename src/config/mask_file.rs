//! The mask file written by the Action Space Mask routine (`mask.json`).

use serde::{Deserialize, Serialize};
use std::path::Path;

/// Verdict on one (v, z) pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The moiety moved: the pair stays in the action space.
    Moved,
    /// The moiety did not move.
    Unchanged,
    /// The moiety jumped onto the tip: never safe.
    PickedUp,
    /// Skipped (a gentler pair at this bias already picked it up).
    NotMeasured,
}

/// One measured pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
pub struct PairRecord {
    /// Bias, mV.
    pub v_mV: f64,
    /// Approach, nm.
    pub z_nm: f64,
    /// Drags after which it moved.
    pub moved: u32,
    /// Drags after which it stayed.
    pub unchanged: u32,
    /// Drags after which it was picked up.
    pub picked_up: u32,
    /// The verdict.
    pub verdict: Verdict,
}

/// The whole mask file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaskFileDoc {
    /// Schema tag, `mamstm.mask/1`.
    pub schema: String,
    /// Drag length, nm.
    pub d_lat_nm: f64,
    /// Repeats per pair.
    pub repeats: u32,
    /// Fraction of d_lat that counts as moved.
    pub moved_fraction: f64,
    /// Every pair, in the order measured (pairs not reached are "not_measured").
    pub pairs: Vec<PairRecord>,
    /// The two fixed points the moiety shuttled between, lab nm (eqs 3–4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fixed_points_nm: Option<[[f64; 2]; 2]>,
    /// Why the sweep ended early (`None`: every pair was measured or skipped by rule).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stopped: Option<String>,
}

/// The (v_mV, z_nm) pairs whose verdict is "moved".
pub fn moved_pairs(path: &Path) -> Result<Vec<[f64; 2]>, String> {
    Ok(moved_pairs_indexed(path)?.into_iter().map(|(_, p)| p).collect())
}

/// The moved pairs, each with its index in the file's `pairs` (so that an error can name the
/// pair where the user will look for it); unknown keys are refused.
pub fn moved_pairs_indexed(path: &Path) -> Result<Vec<(usize, [f64; 2])>, String> {
    let text = crate::util::read_text(path).map_err(|e| format!("cannot read the mask file: {e}"))?;
    moved_pairs_indexed_in(&text)
}

/// The name input.json uses for the lateral mask shipped with mamstm, measured by `mamstm mask`
/// on the built-in simulator's default surface (config/masks/sim_lateral.json).
pub const BUILTIN_SIM_LATERAL: &str = "builtin:sim-lateral";

/// The text of the built-in lateral mask.
pub const SIM_LATERAL_JSON: &str = include_str!("../../config/masks/sim_lateral.json");

/// The "moved" pairs of a mask file's text.
pub fn moved_pairs_in(text: &str) -> Result<Vec<[f64; 2]>, String> {
    Ok(moved_pairs_indexed_in(text)?.into_iter().map(|(_, p)| p).collect())
}

/// The moved pairs of a mask file's text, each with its index in `pairs`.
pub fn moved_pairs_indexed_in(text: &str) -> Result<Vec<(usize, [f64; 2])>, String> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let de = &mut serde_json::Deserializer::from_str(text);
    let doc: MaskFileDoc = serde_path_to_error::deserialize(&mut *de).map_err(|e| {
        let at = e.path().to_string();
        let at = at.trim_end_matches('?').trim_end_matches('.');
        match at {
            "" | "." => format!("not a mask file: {}", e.inner()),
            _ => format!("not a mask file: {at}: {}", e.inner()),
        }
    })?;
    de.end()
        .map_err(|e| format!("not a mask file: text after the end of the JSON document: {e}"))?;
    if doc.schema != "mamstm.mask/1" {
        return Err(format!("schema `{}`, expected `mamstm.mask/1`", doc.schema));
    }
    Ok(doc
        .pairs
        .iter()
        .enumerate()
        .filter(|(_, p)| p.verdict == Verdict::Moved)
        .map(|(i, p)| (i, [p.v_mV, p.z_nm]))
        .collect())
}

/// One cell of the ASM table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MaskCell {
    /// Measured by the ASM routine.
    Measured(Verdict),
    /// In the action space (no measurement known).
    Allowed,
    /// Excluded by the mask.
    Excluded,
}

/// The (v, z) grid for the ASM table.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MaskView {
    /// The mode whose mask this is (each mode has its own).
    #[serde(default)]
    pub mode: super::input::Mode,
    /// Bias values, mV (columns).
    pub v_mv: Vec<f64>,
    /// Approach values, nm (rows).
    pub z_nm: Vec<f64>,
    /// cells[z][v].
    pub cells: Vec<Vec<MaskCell>>,
}
