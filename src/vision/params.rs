//! What the detector looks for and how: the expected adsorbate, its polarity and the thresholds.

/// Whether adsorbates appear above or below the background.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Polarity {
    /// Decided per image from which tail of the height distribution is heavier.
    Auto,
    /// Protrusions.
    Bump,
    /// Depressions (e.g. an inverted Z channel).
    Depression,
}

/// The adsorbate the detector looks for: input.json's `moiety` (apparent size, nm).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Expected {
    /// Apparent extent along the molecule's axis, nm (= width for a round one).
    pub length_nm: f64,
    /// Apparent extent across it (diameter of a round adsorbate), nm.
    pub width_nm: f64,
    /// Round (an adatom): never an orientation, touching neighbours always split.
    pub isotropic: bool,
}

/// Detector settings.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectParams {
    /// Adsorbate polarity.
    pub polarity: Polarity,
    /// The expected adsorbate; sets the working pixel, blob scale and splitting rule.
    pub expected: Expected,
    /// Smallest accepted feature (equivalent diameter at the threshold), nm.
    pub min_size_nm: f64,
    /// Largest accepted feature, nm.
    pub max_size_nm: f64,
    /// Segmentation threshold above the levelled background, in noise σ (MAD estimate).
    pub threshold_sigma: f64,
    /// Expected number of pure-noise features accepted per scan: a feature's matched-filter peak
    /// must reach z = Φ⁻¹(1 − p / N) of that filter's noise σ, N the working pixels (`significance.rs`).
    pub false_alarms: f64,
    /// Alternatively a feature is accepted when its smoothed peak reaches this many σ: the
    /// shape-agnostic test for adsorbates the expected Gaussian does not match (a bright and
    /// dark pair, for one), which the matched filter averages away.
    pub min_peak_sigma: f64,
    /// Below this ratio of principal-axis lengths a feature counts as round (no orientation).
    pub min_elongation: f64,
    /// Gaussian smoothing (σ, nm) of the image used for segmentation; measurement uses the unsmoothed one.
    pub smooth_nm: f64,
    /// Cut a region too large for one anisotropic moiety in two (`split::cut_pairs`), and fit
    /// two molecules of one region together. Off in a mixed image's passes, where `species`
    /// splits joined adsorbates by what each species looks like.
    pub cut_pairs: bool,
}

impl Default for DetectParams {
    fn default() -> Self {
        let m = crate::config::input::MoietyFile::default();
        Self::for_moiety(m.length_nm, m.width_nm, m.isotropic)
    }
}

impl DetectParams {
    /// The settings for an expected moiety of `length_nm` × `width_nm` (input.json `moiety`):
    /// sizes accepted from 0.3 × its width to 5 nm (or 3.3 × its length when larger).
    pub fn for_moiety(length_nm: f64, width_nm: f64, isotropic: bool) -> Self {
        let (w, l) = (width_nm.min(length_nm), width_nm.max(length_nm));
        let l = if isotropic { w } else { l };
        Self {
            polarity: Polarity::Auto,
            expected: Expected {
                length_nm: l,
                width_nm: w,
                isotropic,
            },
            min_size_nm: 0.3 * w,
            max_size_nm: (3.3 * l).max(5.0),
            threshold_sigma: 4.0,
            false_alarms: 0.01,
            min_peak_sigma: 8.0,
            min_elongation: 1.2,
            smooth_nm: 0.1_f64.min(w / 6.0),
            cut_pairs: true,
        }
    }

    /// The settings for input.json's moiety.
    pub fn for_input(m: &crate::config::input::MoietyFile) -> Self {
        Self::for_moiety(m.length_nm, m.width_nm, m.isotropic)
    }
}
