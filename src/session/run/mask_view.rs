//! The ASM table a snapshot shows: each (v, z) pair measured, allowed or excluded.

use super::super::snapshot::{MaskCell, MaskView};
use crate::config::input::{Input, Mode};

/// The (v, z) grid for the ASM table: the verdicts of a measured mask file when input.json's
/// `mask` points to one, else the mask's pairs allowed and the rest excluded.
pub fn mask_view(input: &Input, mode: Mode) -> MaskView {
    let a = input.actions_for(mode);
    let measured = measured_verdicts(input, mode);
    let cells = (0..a.z.len)
        .map(|zi| {
            (0..a.v.len)
                .map(|vi| {
                    let p = crate::config::space::VzPair { v: vi, z: zi };
                    let verdict = measured
                        .iter()
                        .find(|(v, z, _)| a.v.index_of(*v) == Some(vi) && a.z.index_of(*z) == Some(zi));
                    match verdict {
                        Some((_, _, v)) => MaskCell::Measured(*v),
                        None if a.mask.allows(p) => MaskCell::Allowed,
                        None => MaskCell::Excluded,
                    }
                })
                .collect()
        })
        .collect();
    MaskView {
        mode,
        v_mv: a.v.values(),
        z_nm: a.z.values(),
        cells,
    }
}

/// (v mV, z nm, verdict) of every pair in the mask file input.json points to, if any.
fn measured_verdicts(input: &Input, mode: Mode) -> Vec<(f64, f64, crate::config::mask_file::Verdict)> {
    let crate::config::input::MaskFile::Path(p) = input.raw.mask.of(mode) else {
        return vec![];
    };
    if p == "all" {
        return vec![];
    }
    let base = input.path.as_deref().and_then(|p| p.parent()).unwrap_or(std::path::Path::new("."));
    let Ok(text) = std::fs::read_to_string(base.join(p)) else {
        return vec![];
    };
    let Ok(doc) = serde_json::from_str::<crate::config::mask_file::MaskFileDoc>(&text) else {
        return vec![];
    };
    doc.pairs.iter().map(|r| (r.v_mV, r.z_nm, r.verdict)).collect()
}
