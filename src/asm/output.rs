//! The routine's files (mask.json, mask.csv, drags.csv) and the verdict table printed at the end.

use super::hooks::DragRecord;
use crate::config::mask_file::{MaskFileDoc, Verdict};
use crate::util::atomic_write;
use anyhow::Context;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Writes mask.json (loadable as input.json's `mask`), mask.csv and drags.csv into `dir`.
pub fn write_all(dir: &Path, doc: &MaskFileDoc, drags: &[DragRecord]) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let json = serde_json::to_string_pretty(doc).map_err(std::io::Error::other)?;
    atomic_write(&dir.join("mask.json"), format!("{json}\n").as_bytes())?;
    atomic_write(&dir.join("mask.csv"), mask_csv(doc).as_bytes())?;
    atomic_write(&dir.join("drags.csv"), drags_csv(drags).as_bytes())
}

/// Makes sure `dir` can take the output before a sweep starts: a file written and removed there,
/// the directory left as it was (a sweep on an instrument takes hours; finding out at the end
/// loses it).
pub fn prepare(dir: &Path) -> std::io::Result<()> {
    let existed = dir.exists();
    std::fs::create_dir_all(dir)?;
    let probe = dir.join(format!(".write-test-{}", std::process::id()));
    let written = std::fs::write(&probe, b"").and_then(|()| std::fs::remove_file(&probe));
    if !existed {
        let _ = std::fs::remove_dir(dir);
    }
    written
}

/// The verdict's name as in mask.json.
pub fn verdict_name(v: Verdict) -> &'static str {
    match v {
        Verdict::Moved => "moved",
        Verdict::Unchanged => "unchanged",
        Verdict::PickedUp => "picked_up",
        Verdict::NotMeasured => "not_measured",
    }
}

/// One row per pair: `v_mV,z_nm,moved,unchanged,picked_up,verdict`.
pub fn mask_csv(doc: &MaskFileDoc) -> String {
    let mut s = String::from("v_mV,z_nm,moved,unchanged,picked_up,verdict\n");
    for p in &doc.pairs {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{}",
            p.v_mV,
            p.z_nm,
            p.moved,
            p.unchanged,
            p.picked_up,
            verdict_name(p.verdict)
        );
    }
    s
}

/// One row per drag, in order.
pub fn drags_csv(drags: &[DragRecord]) -> String {
    let mut s = String::from("v_mV,z_nm,repeat,phi_deg,from_x_nm,from_y_nm,start_x_nm,start_y_nm,end_x_nm,end_y_nm,to_x_nm,to_y_nm,outcome\n");
    for d in drags {
        let (tx, ty) = d.to_nm.map_or((String::new(), String::new()), |p| (f4(p.0), f4(p.1)));
        let _ = writeln!(
            s,
            "{},{},{},{:.2},{},{},{},{},{},{},{tx},{ty},{}",
            d.drag.bias_mv,
            d.drag.approach_nm,
            d.repeat,
            d.phi_deg,
            f4(d.from_nm.0),
            f4(d.from_nm.1),
            f4(d.drag.start_nm.0),
            f4(d.drag.start_nm.1),
            f4(d.drag.end_nm.0),
            f4(d.drag.end_nm.1),
            serde_json::to_value(d.outcome)
                .ok()
                .and_then(|v| v.as_str().map(str::to_owned))
                .unwrap_or_default()
        );
    }
    s
}

fn f4(x: f64) -> String {
    format!("{x:.4}")
}

/// One character per verdict, readable without colour.
pub fn glyph(v: Verdict) -> char {
    match v {
        Verdict::Moved => 'M',
        Verdict::Unchanged => '.',
        Verdict::PickedUp => 'P',
        Verdict::NotMeasured => '-',
    }
}

/// The (v × z) table: one row per approach, one column per bias, both ascending.
pub fn table(doc: &MaskFileDoc) -> String {
    use crate::config::mask_file::MaskCell;
    let t = view(doc);
    let mut s = String::from("z_nm \\ v_mV");
    t.v_mv.iter().for_each(|v| {
        let _ = write!(s, "{v:>6}");
    });
    s.push('\n');
    for (z, row) in t.z_nm.iter().zip(&t.cells) {
        let _ = write!(s, "{z:>11.3}");
        for c in row {
            let g = match c {
                MaskCell::Measured(v) => glyph(*v),
                _ => ' ',
            };
            let _ = write!(s, "{g:>6}");
        }
        s.push('\n');
    }
    s.push_str("M moved   . unchanged   P picked up   - not measured\n");
    s
}

/// The doc as the TUI's ASM table (cells[z][v], both ascending); pairs absent from the doc are
/// shown as excluded.
pub fn view(doc: &MaskFileDoc) -> crate::config::mask_file::MaskView {
    use crate::config::mask_file::{MaskCell, MaskView};
    let mut v_mv: Vec<f64> = doc.pairs.iter().map(|p| p.v_mV).collect();
    let mut z_nm: Vec<f64> = doc.pairs.iter().map(|p| p.z_nm).collect();
    for a in [&mut v_mv, &mut z_nm] {
        a.sort_by(f64::total_cmp);
        a.dedup();
    }
    let cell = |v: f64, z: f64| {
        doc.pairs
            .iter()
            .find(|p| p.v_mV == v && p.z_nm == z)
            .map_or(MaskCell::Excluded, |p| MaskCell::Measured(p.verdict))
    };
    let cells = z_nm.iter().map(|&z| v_mv.iter().map(|&v| cell(v, z)).collect()).collect();
    // The sweep measures lateral manipulation (drags).
    MaskView {
        mode: crate::config::input::Mode::Lateral,
        v_mv,
        z_nm,
        cells,
    }
}
/// A new `<runs>/<UTC yyyymmddThhmmssZ>-mask` directory (suffixed if taken).
pub fn new_mask_dir(runs: &Path) -> anyhow::Result<PathBuf> {
    let stamp = crate::utc::utc_stamp(crate::utc::now_s());
    for k in 0..100 {
        let name = if k == 0 { format!("{stamp}-mask") } else { format!("{stamp}-mask-{k}") };
        let dir = runs.join(name);
        if !dir.exists() {
            std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
            return Ok(dir);
        }
    }
    anyhow::bail!("cannot find a free run directory under {}", runs.display())
}
