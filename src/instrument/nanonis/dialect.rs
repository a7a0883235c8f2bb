//! How the simulated controller behaves where real Nanonis controllers differ or the public
//! record does not settle it (docs/nanonis.md): the signal index generation, the TipRec array's
//! orientation, the FrameDataGrab row order and continuous scan. `mamstm sim-server` flags set it,
//! so the driver is tested against every variant.

use serde::Serialize;

/// The signal index generation a controller speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum SignalGen {
    /// Up to R10862: slot indexes 0–23, Signals.InSlotsGet, no Util.VersionGet.
    Slots,
    /// R11798 and later: real-time indexes 0–127, Signals.InSlotsGet refused, Util.VersionGet.
    Rt,
}

/// How TipRec.DataGet lays out its array.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum TipRecLayout {
    /// One row per channel.
    RowsChannels,
    /// One row per sample.
    RowsSamples,
}

/// Which row Scan.FrameDataGrab sends first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum GrabOrder {
    /// First scanned first (bottom after a scan up).
    Acquisition,
    /// Top row first whatever the direction.
    TopFirst,
}

/// The simulated controller's behaviour.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Dialect {
    /// Index generation.
    pub signals: SignalGen,
    /// TipRec orientation.
    pub tiprec: TipRecLayout,
    /// FrameDataGrab row order.
    pub grab: GrabOrder,
    /// Continuous scan on at start: after a frame the next starts at once.
    pub continuous: bool,
    /// Acquisition period of the TCP receiver, s (Util.AcqPeriodGet; 20 ms as on a commissioned
    /// controller in the public record).
    pub acq_period_s: f32,
    /// Index of Z in the generation's space (default: 14 for slots, 30 for rt).
    pub z: u32,
    /// Index of the current (default: 0 for slots; 3 for rt, an installation whose preamplifier
    /// is on input 4, so that no client can rely on 0).
    pub current: u32,
}

impl Default for Dialect {
    fn default() -> Self {
        Self::of(SignalGen::Slots)
    }
}

/// RT-engine release the rt dialect reports (a 2025 controller).
pub const RT_RELEASE: u32 = 14718;

impl Dialect {
    /// The defaults of a generation.
    pub fn of(signals: SignalGen) -> Self {
        let (z, current) = match signals {
            SignalGen::Slots => (14, 0),
            SignalGen::Rt => (30, 3),
        };
        Self {
            signals,
            tiprec: TipRecLayout::RowsChannels,
            grab: GrabOrder::Acquisition,
            continuous: false,
            acq_period_s: 0.02,
            z,
            current,
        }
    }

    /// The 128 real-time signal names (Signals.NamesGet): inputs 0–23, outputs from 24, X, Y, Z.
    pub fn rt_names(&self) -> Vec<String> {
        let (z, current) = match self.signals {
            SignalGen::Rt => (self.z as usize, self.current as usize),
            SignalGen::Slots => (30, 0),
        };
        (0..128)
            .map(|k| match k {
                _ if k == z => "Z (m)".to_string(),
                _ if k == current => "Current (A)".to_string(),
                0..=23 => format!("Input {} (V)", k + 1),
                24 => "Bias (V)".into(),
                25..=27 => format!("Output {} (V)", k - 23),
                28 => "X (m)".into(),
                29 => "Y (m)".into(),
                _ => format!("Internal {} (V)", k - 29),
            })
            .collect()
    }

    /// The 24 slots (Signals.InSlotsGet; slots dialect only): names and their real-time indexes.
    pub fn slots(&self) -> (Vec<String>, Vec<i32>) {
        let rt = self.rt_names();
        let rt_of = |name: &str| rt.iter().position(|n| n == name).unwrap_or(0) as i32;
        (0..24u32)
            .map(|k| match k {
                _ if k == self.z => ("Z (m)".to_string(), rt_of("Z (m)")),
                _ if k == self.current => ("Current (A)".to_string(), rt_of("Current (A)")),
                _ => (format!("Input {} (V)", k + 1), k as i32),
            })
            .unzip()
    }
}
