//! `[instrument.sim.timing]`: how long the simulated instrument takes for each operation, so that
//! its instrument time (`instrument::ledger`) is that of a low-temperature STM. The defaults and
//! where they come from: docs/simulator.md, "Instrument time".

use super::error::{ConfigError, within};
use serde::{Deserialize, Serialize};

/// `[instrument.sim.timing]`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SimTiming {
    /// Tip speed along a scan line, forward and backward alike, nm/s.
    pub line_speed_nm_s: f64,
    /// Shortest time per pixel (the feedback loop's bandwidth), ms: a line takes at least
    /// pixels × this in each direction.
    pub pixel_time_ms: f64,
    /// Settling after the scan frame moved (piezo creep) before the first line, s.
    pub frame_settle_s: f64,
    /// Tip speed of moves with feedback on (to a frame's start, to a drag's start), nm/s.
    pub move_speed_nm_s: f64,
    /// One feedback switch with its wait (off and approach, or retract and on), s.
    pub feedback_settle_s: f64,
}

impl Default for SimTiming {
    fn default() -> Self {
        Self {
            line_speed_nm_s: 30.0,
            pixel_time_ms: 1.0,
            frame_settle_s: 0.5,
            move_speed_nm_s: 20.0,
            feedback_settle_s: 0.2,
        }
    }
}

impl SimTiming {
    /// Every value finite and in range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        within("instrument.sim.timing.line_speed_nm_s", self.line_speed_nm_s, 0.01, 1e4, "nm/s")?;
        within("instrument.sim.timing.pixel_time_ms", self.pixel_time_ms, 0.0, 1e3, "ms")?;
        within("instrument.sim.timing.frame_settle_s", self.frame_settle_s, 0.0, 600.0, "s")?;
        within("instrument.sim.timing.move_speed_nm_s", self.move_speed_nm_s, 0.01, 1e4, "nm/s")?;
        within("instrument.sim.timing.feedback_settle_s", self.feedback_settle_s, 0.0, 60.0, "s")
    }

    /// Time of one scan line, forward and backward, s: a line of `width_nm` at the line speed,
    /// at least `pixels` × the pixel time each way; `fixed_line_s` > 0 overrides both
    /// (`[instrument.sim] line_time_s`).
    pub fn line_s(&self, width_nm: f64, pixels: usize, fixed_line_s: f64) -> f64 {
        if fixed_line_s > 0.0 {
            return fixed_line_s;
        }
        let each_way = (width_nm / self.line_speed_nm_s).max(pixels as f64 * self.pixel_time_ms * 1e-3);
        2.0 * each_way
    }

    /// No time at all (tests that count what happens, not how long it takes).
    pub fn instant() -> Self {
        Self {
            line_speed_nm_s: 1e4,
            pixel_time_ms: 0.0,
            frame_settle_s: 0.0,
            move_speed_nm_s: 1e4,
            feedback_settle_s: 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_frame_takes_a_typical_time_per_line() {
        let t = SimTiming::default();
        // 6 nm at 30 nm/s: 0.2 s each way; 64 px × 1 ms is shorter.
        assert!((t.line_s(6.0, 64, 0.0) - 0.4).abs() < 1e-12);
        // A fine small frame is pixel-bound: 1 nm, 200 px → 0.2 s each way.
        assert!((t.line_s(1.0, 200, 0.0) - 0.4).abs() < 1e-12);
        assert_eq!(t.line_s(6.0, 64, 0.05), 0.05);
    }

    #[test]
    fn out_of_range_values_name_their_key() {
        let mut t = SimTiming {
            line_speed_nm_s: 0.0,
            ..Default::default()
        };
        assert!(t.validate().unwrap_err().key.ends_with("line_speed_nm_s"));
        t.line_speed_nm_s = 30.0;
        t.feedback_settle_s = f64::NAN;
        assert!(t.validate().unwrap_err().key.ends_with("feedback_settle_s"));
        assert!(SimTiming::default().validate().is_ok());
    }
}
