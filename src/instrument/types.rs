//! Value types of the instrument interface.

use serde::{Deserialize, Serialize};

/// An instrument call's failure, typed so the session can react.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InstrumentError {
    /// No answer in time.
    #[error("{command}: no answer within {ms} ms")]
    Timeout {
        /// The command that timed out.
        command: String,
        /// The timeout, ms.
        ms: u64,
    },
    /// The connection is gone: the instrument cannot be made safe from here.
    #[error("{command}: connection lost: {detail}")]
    ConnectionLost {
        /// The command in flight.
        command: String,
        /// What happened.
        detail: String,
    },
    /// The instrument answered with an error.
    #[error("{command}: the instrument refused: {detail}")]
    Refused {
        /// The command.
        command: String,
        /// The instrument's own description.
        detail: String,
    },
    /// Refused before reaching the instrument: outside the safety envelope.
    #[error("refused by the safety envelope: {0}")]
    OutOfLimits(String),
}

impl InstrumentError {
    /// Whether the link to the instrument is gone (nothing more can be sent).
    pub fn is_connection_lost(&self) -> bool {
        matches!(self, InstrumentError::ConnectionLost { .. })
    }
}

/// Imaging conditions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Imaging {
    /// Bias, mV.
    pub bias_mv: f64,
    /// Current setpoint, pA.
    pub setpoint_pa: f64,
}

impl Default for Imaging {
    fn default() -> Self {
        Self {
            bias_mv: 100.0,
            setpoint_pa: 50.0,
        }
    }
}

/// A scan channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Channel {
    /// Height (nm).
    Topography,
    /// Tunnelling current (pA).
    Current,
}

/// What an instrument can do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Capabilities {
    /// The vertical pulse ends early at I_max.
    pub pulse_current_limit: bool,
    /// A current channel can be scanned.
    pub current_channel: bool,
}

/// A vertical pulse.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PulseSpec {
    /// Approach below imaging height, nm (≥ 0).
    pub approach_nm: f64,
    /// Pulse bias, mV.
    pub bias_mv: f64,
    /// Longest duration, s.
    pub duration_s: f64,
    /// End early when |I| exceeds this, pA.
    pub i_max_pa: f64,
}

/// A lateral drag.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DragSpec {
    /// Approach below imaging height, nm (≥ 0).
    pub approach_nm: f64,
    /// Bias during the drag, mV.
    pub bias_mv: f64,
    /// Start point, lab nm.
    pub start_nm: (f64, f64),
    /// End point, lab nm.
    pub end_nm: (f64, f64),
    /// Tip speed, nm/s.
    pub speed_nm_s: f64,
}

impl DragSpec {
    /// Length of the drag path, nm.
    pub fn length_nm(&self) -> f64 {
        (self.end_nm.0 - self.start_nm.0).hypot(self.end_nm.1 - self.start_nm.1)
    }
}

/// A recorded signal during a manipulation.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Trace {
    /// Sample times from the start, s.
    pub t_s: Vec<f32>,
    /// Current, pA.
    pub current_pa: Vec<f32>,
    /// Tip height relative to imaging height, nm.
    pub z_nm: Vec<f32>,
    /// The pulse ended early at I_max.
    pub stopped_early: bool,
}
