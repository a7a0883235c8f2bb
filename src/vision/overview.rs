//! The adsorbates of an overview scan file, found with a session's detector settings.

use anyhow::Context;

/// The adsorbates of an overview scan, lab nm (instrument coordinates of the scan frame), found
/// with the session's detector settings.
pub fn overview_adsorbates(path: &std::path::Path, params: &crate::vision::DetectParams) -> anyhow::Result<Vec<(f64, f64)>> {
    let scan = crate::formats::read(path)?;
    let ch = scan.channel(None, crate::formats::Direction::Forward).with_context(|| {
        format!(
            "{}: no topography channel (channels: {})",
            path.display(),
            scan.channel_names().join(", ")
        )
    })?;
    let found = crate::vision::detect_all(&ch.image, params);
    Ok(found.iter().map(|d| (d.x_nm, d.y_nm)).collect())
}
