//! The detection benchmark (docs/detection.md): the conditions of the table, scoring the
//! detector on seeded scenes of each, and the Cramér–Rao bound of the position error that every
//! row is compared with. `mamstm detect-bench` and tests/suite/detect_bench.rs both run it.

use super::params::DetectParams;
use super::pipeline::detect_all;
use super::scenes::{Artefacts, Condition, Profile, scene};
use super::score::{Score, score};

/// One scored condition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// The table section ("atoms", "shapes", "clean", "ghost", …).
    pub set: &'static str,
    /// The condition.
    pub condition: Condition,
    /// Counts and errors over the condition's scenes.
    pub score: Score,
}

impl Row {
    /// The row as one JSON object for scripts.
    pub fn json(&self) -> serde_json::Value {
        let (c, s) = (&self.condition, &self.score);
        let num = |v: f64| if v.is_finite() { serde_json::json!(v) } else { serde_json::Value::Null };
        serde_json::json!({
            "set": self.set, "profile": c.profile.name(), "spacing": c.spacing, "pixel_nm": c.pixel_nm,
            "snr": c.snr, "tp": s.tp, "fp": s.fp, "fn": s.fn_, "merged": s.merged,
            "precision": s.precision(), "recall": s.recall(), "f1": s.f1(), "rmse_nm": num(s.rmse_nm()),
            "crb_nm": num(crb_radial_nm(c)),
        })
    }

    /// The row as one line of the markdown table (`HEADER`).
    pub fn markdown(&self) -> String {
        let (c, s) = (&self.condition, &self.score);
        format!(
            "| {} | {} | {:.2} | {:.3} | {:>4} | {:.3} | {:.3} | {:.3} | {:.4} | {:.4} | {} |",
            self.set,
            c.profile.name(),
            c.spacing,
            c.pixel_nm,
            c.snr,
            s.precision(),
            s.recall(),
            s.f1(),
            s.rmse_nm(),
            crb_radial_nm(c),
            s.merged
        )
    }

    /// Whether the row meets the targets when they apply to it: atoms at SNR ≥ 5 and
    /// spacing ≥ 1.5 sizes give F1 ≥ 0.98 and RMSE ≤ 0.03 nm; no merged pair at spacing ≥ 2.
    pub fn meets_targets(&self) -> Option<bool> {
        let (c, s) = (&self.condition, &self.score);
        let atom = matches!(c.profile, Profile::Gaussian | Profile::Lorentzian | Profile::Halo);
        let applies = atom && c.snr >= 5.0 && c.spacing >= 1.5 && self.set == "atoms";
        applies.then(|| s.f1() >= 0.98 && (s.rmse_nm() <= 0.03 || !self.rmse_attainable()) && (c.spacing < 2.0 || s.merged == 0))
    }

    /// Whether an RMSE of 0.03 nm is above the Cramér–Rao bound of the condition (else no
    /// unbiased estimator can reach it, and the RMSE target is not applied).
    pub fn rmse_attainable(&self) -> bool {
        let b = crb_radial_nm(&self.condition);
        b.is_nan() || b <= 0.03
    }
}

/// The markdown header of [`Row::markdown`].
pub const HEADER: &str = "| set | profile | spacing (d) | pixel nm | SNR | precision | recall | F1 | RMSE nm | CRB nm | merged |\n|---|---|---|---|---|---|---|---|---|---|---|";

/// Scores `images` scenes of condition `c` (seeds `seed`, `seed + 1`, …, wrapping past 2⁶⁴ − 1
/// so that every seed scores as many scenes) with the detector set
/// for the profile's expected moiety; matches within min(0.3 d, 0.4 × spacing × d).
pub fn run(c: &Condition, seed: u64, images: u64) -> Score {
    let e = c.profile.expected();
    let p = DetectParams::for_moiety(e.length_nm, e.width_nm, e.isotropic);
    let d = c.profile.size_nm();
    let radius = (0.3 * d).min(0.4 * c.spacing * d);
    let mut total = Score::default();
    for s in (0..images).map(|i| seed.wrapping_add(i)) {
        let sc = scene(c, s);
        let found: Vec<(f64, f64)> = detect_all(&sc.image, &p).iter().map(|d| (d.frame_x_nm, d.frame_y_nm)).collect();
        total.add(&score(&sc.truth, &found, radius));
    }
    total
}

/// Tilt and per-line offsets of one noise σ: the default imperfections.
pub fn standard() -> Artefacts {
    Artefacts {
        tilt: true,
        line_offsets: 1.0,
        ..Artefacts::default()
    }
}

/// Gaussian atoms with the standard imperfections.
pub fn atoms(spacing: f64, pixel_nm: f64, snr: f64) -> Condition {
    Condition {
        profile: Profile::Gaussian,
        spacing,
        pixel_nm,
        snr,
        artefacts: standard(),
    }
}

/// The conditions of the table: `quick` is the CI subset (seeded, one scene each), else the
/// full table (three scenes each). Returns (set, condition, scenes).
pub fn conditions(quick: bool) -> Vec<(&'static str, Condition, u64)> {
    if quick {
        let mut out: Vec<_> = [(1.5, 0.01, 5.0), (1.5, 0.05, 5.0), (2.0, 0.2, 10.0), (1.5, 0.1, 10.0), (1.5, 0.1, 5.0)]
            .into_iter()
            .map(|(sp, px, snr)| ("atoms", atoms(sp, px, snr), 1))
            .collect();
        out.push((
            "shapes",
            Condition {
                profile: Profile::TwoLobe,
                ..atoms(2.0, 0.05, 10.0)
            },
            1,
        ));
        out.push((
            "ghost far",
            Condition {
                artefacts: ghost_far(),
                ..atoms(2.0, 0.05, 10.0)
            },
            1,
        ));
        return out;
    }
    let mut out = Vec::new();
    for pixel in [0.01, 0.02, 0.05, 0.1, 0.2] {
        for spacing in [1.3, 1.5, 2.0, 3.0, 5.0] {
            for snr in [3.0, 5.0, 10.0, 30.0] {
                out.push(("atoms", atoms(spacing, pixel, snr), 3));
            }
        }
    }
    for profile in Profile::ALL {
        for pixel in [0.02, 0.05, 0.1] {
            for spacing in [1.3, 2.0, 3.0] {
                out.push((
                    "shapes",
                    Condition {
                        profile,
                        ..atoms(spacing, pixel, 10.0)
                    },
                    3,
                ));
            }
        }
    }
    let artefacts = [
        ("clean", Artefacts::default()),
        ("tilt+lines", standard()),
        ("streaks", Artefacts { streaks: 4, ..standard() }),
        ("ghost", Artefacts { ghost: true, ..standard() }),
        ("ghost far", ghost_far()),
    ];
    for (label, a) in artefacts {
        for pixel in [0.02, 0.1] {
            out.push((
                label,
                Condition {
                    artefacts: a,
                    ..atoms(2.0, pixel, 10.0)
                },
                3,
            ));
        }
    }
    out
}

/// A double tip whose ghost is a separate feature: 1.8 sizes away at 45 % of the height.
pub fn ghost_far() -> Artefacts {
    Artefacts {
        far_ghost: true,
        ..standard()
    }
}

/// Scores every condition of the table (seeds from `seed`).
pub fn table(quick: bool, seed: u64) -> Vec<Row> {
    conditions(quick)
        .into_iter()
        .map(|(set, condition, images)| Row {
            set,
            condition,
            score: run(&condition, seed, images),
        })
        .collect()
}

/// The Cramér–Rao bound of the radial position RMSE (nm) for a Gaussian atom of the condition's
/// σ sampled at its pixel in white noise, amplitude and background known: per axis
/// σ_x² ≥ σ_n² / Σ (∂μ/∂x₀)², averaged over the sub-pixel phase of the centre; radially √2 σ_x.
/// (Continuum limit: σ_x = a √(2/π) / SNR; docs/detection.md.) NaN for other profiles.
pub fn crb_radial_nm(c: &Condition) -> f64 {
    if c.profile != Profile::Gaussian {
        return f64::NAN;
    }
    crb_gaussian_nm(c.profile.size_nm() / 3.5, c.pixel_nm, c.snr)
}

/// [`crb_radial_nm`] for a Gaussian of σ `s` nm, pixel `a` nm and peak SNR `snr`.
pub fn crb_gaussian_nm(s: f64, a: f64, snr: f64) -> f64 {
    const PHASES: usize = 8;
    let reach = (6.0 * s / a).ceil() as i64 + 1;
    let mut var = 0.0;
    for i in 0..PHASES {
        for j in 0..PHASES {
            let (fx, fy) = ((i as f64 + 0.5) / PHASES as f64, (j as f64 + 0.5) / PHASES as f64);
            // Fisher information on x₀ per unit (A/σ_n)²: Σ ((x − x₀)/s²)² g².
            let mut info = 0.0;
            for r in -reach..=reach {
                for q in -reach..=reach {
                    let (x, y) = ((q as f64 - fx) * a, (r as f64 - fy) * a);
                    let g = (-0.5 * (x * x + y * y) / (s * s)).exp();
                    info += (x / (s * s) * g).powi(2);
                }
            }
            var += 1.0 / (info * snr * snr);
        }
    }
    (2.0 * var / (PHASES * PHASES) as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bound_approaches_the_continuum_formula_for_fine_pixels() {
        // σ_x = a √(2/π) / SNR per axis, √2 × that radially, when the pixel is much finer than σ.
        let (s, a, snr) = (0.6 / 3.5, 0.01, 5.0);
        let continuum = (2.0f64).sqrt() * a * (2.0 / std::f64::consts::PI).sqrt() / snr;
        let b = crb_gaussian_nm(s, a, snr);
        assert!((b / continuum - 1.0).abs() < 1e-3, "{b} vs {continuum}");
        // Coarse pixels (a > σ): the sampled bound depends on the phase and exceeds the continuum one.
        let coarse = crb_gaussian_nm(s, 0.2, 5.0);
        let cont = (2.0f64).sqrt() * 0.2 * (2.0 / std::f64::consts::PI).sqrt() / 5.0;
        assert!(coarse > cont && coarse < 1.3 * cont, "{coarse} vs {cont}");
    }
}
