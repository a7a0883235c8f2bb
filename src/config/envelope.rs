//! `[safety]`: the envelope enforced below the agent (`instrument::safety::Guarded`), with the
//! hard outer bounds no config can exceed and the ramp rules for bias and setpoint (docs/safety.md).

use super::error::{ConfigError, positive};
use serde::{Deserialize, Serialize};

/// Outer bounds of the safety envelope that no config can exceed (docs/safety.md): the bias
/// output range of the controllers (±10 V), mV.
pub const HARD_MAX_BIAS_MV: f64 = 10_000.0;
/// Largest approach below imaging height any config may allow, nm (beyond it the tip crashes).
pub const HARD_MAX_APPROACH_NM: f64 = 2.0;
/// Largest current any config may allow, pA: the range of a 10^8 V/A preamplifier (±10 V out).
pub const HARD_MAX_CURRENT_PA: f64 = 100_000.0;
/// Largest drag speed any config may allow, nm/s (lateral manipulation runs at 0.1–10 nm/s).
pub const HARD_MAX_DRAG_SPEED_NM_S: f64 = 50.0;

/// Values beyond which `check` warns (far from what manipulation uses): (key, usual limit, unit).
const USUAL: [(&str, f64, &str); 4] = [
    ("safety.max_bias_mV", 5_000.0, "mV"),
    ("safety.max_approach_nm", 1.0, "nm"),
    ("safety.i_max_pA", 10_000.0, "pA"),
    ("safety.max_drag_speed_nm_s", 20.0, "nm/s"),
];

/// `[safety]`: the envelope enforced below the agent.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
#[allow(non_snake_case)]
pub struct SafetySettings {
    /// Largest |bias|, mV.
    pub max_bias_mV: f64,
    /// Largest approach below imaging height, nm.
    pub max_approach_nm: f64,
    /// Hard current cap, pA (input.json's vertical.i_max_pA must not exceed it).
    pub i_max_pA: f64,
    /// Largest drag speed, nm/s.
    pub max_drag_speed_nm_s: f64,
    /// Allowed area for the tip and scans: [x_min, y_min, x_max, y_max], nm.
    pub area_nm: [f64; 4],
    /// Most manipulations in one run.
    pub max_manipulations: u64,
    /// Largest current setpoint of a lateral manipulation (a drag in constant-current mode needs
    /// tens of nA, far above the pulse threshold `i_max_pA`), pA; hard bound 100 nA.
    pub max_drag_current_pA: f64,
    /// Largest bias step of a ramp, mV (bias changes go in steps: docs/safety.md, "Ramps").
    pub max_bias_step_mV: f64,
    /// Largest ratio between consecutive setpoints of a ramp (> 1).
    pub max_setpoint_ratio_per_step: f64,
    /// Wait after each ramp step, ms.
    pub ramp_dwell_ms: u64,
}

impl Default for SafetySettings {
    fn default() -> Self {
        Self {
            max_bias_mV: 1000.0,
            max_approach_nm: 0.6,
            i_max_pA: 1000.0,
            max_drag_speed_nm_s: 10.0,
            area_nm: [-20.0, -20.0, 20.0, 20.0],
            max_manipulations: 1_000_000,
            max_drag_current_pA: 50_000.0,
            max_bias_step_mV: 20.0,
            max_setpoint_ratio_per_step: 1.26,
            ramp_dwell_ms: 10,
        }
    }
}

impl SafetySettings {
    /// Checks every limit against its hard bound and the ramp rules against their ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let s = self;
        for (key, v, hard, unit) in [
            ("safety.max_bias_mV", s.max_bias_mV, HARD_MAX_BIAS_MV, "mV (the controller's ±10 V)"),
            ("safety.max_approach_nm", s.max_approach_nm, HARD_MAX_APPROACH_NM, "nm"),
            ("safety.i_max_pA", s.i_max_pA, HARD_MAX_CURRENT_PA, "pA (the preamplifier's range)"),
            ("safety.max_drag_speed_nm_s", s.max_drag_speed_nm_s, HARD_MAX_DRAG_SPEED_NM_S, "nm/s"),
            (
                "safety.max_drag_current_pA",
                s.max_drag_current_pA,
                HARD_MAX_CURRENT_PA,
                "pA (the preamplifier's range)",
            ),
        ] {
            positive(key, v)?;
            if v > hard {
                return Err(ConfigError::field(
                    key,
                    v,
                    &format!("> 0 and <= {hard} {unit}, the hard bound (docs/safety.md)"),
                ));
            }
        }
        let [x0, y0, x1, y1] = s.area_nm;
        if !(x0 < x1 && y0 < y1) {
            return Err(ConfigError::field(
                "safety.area_nm",
                format!("{:?}", s.area_nm),
                "[x_min, y_min, x_max, y_max] with x_min < x_max, y_min < y_max",
            ));
        }
        if !(s.max_bias_step_mV.is_finite() && (1.0..=1000.0).contains(&s.max_bias_step_mV)) {
            return Err(ConfigError::field("safety.max_bias_step_mV", s.max_bias_step_mV, "1 … 1000 mV"));
        }
        let r = s.max_setpoint_ratio_per_step;
        if !(r.is_finite() && r > 1.0 && r <= 10.0) {
            return Err(ConfigError::field(
                "safety.max_setpoint_ratio_per_step",
                r,
                "> 1 and <= 10 (10 = a decade per step)",
            ));
        }
        if s.ramp_dwell_ms > 1000 {
            return Err(ConfigError::field("safety.ramp_dwell_ms", s.ramp_dwell_ms, "0 … 1000 ms"));
        }
        Ok(())
    }

    /// Limits far beyond what manipulation usually needs (`check` warns).
    pub fn warnings(&self) -> Vec<String> {
        let s = self;
        let values = [s.max_bias_mV, s.max_approach_nm, s.i_max_pA, s.max_drag_speed_nm_s];
        USUAL
            .iter()
            .zip(values)
            .filter(|((_, usual, _), v)| v > usual)
            .map(|((key, usual, unit), v)| {
                format!("{key} = {v} {unit} is far beyond the usual (<= {usual} {unit}); is that what the tip and sample can take?")
            })
            .collect()
    }
}
