//! Instrument time: the one account of how long the instrument spent on what. The safety
//! envelope ([`super::safety::Guarded`]) charges every call it passes on — the simulator's own
//! clock of simulated time where the instrument has one (the same with `--fast` and
//! `--realtime`), the measured duration of the call otherwise (a real microscope) — and the
//! session takes what accrued since its last record into each journal record.

use crate::image::ScanFrame;
use serde::{Deserialize, Serialize};

/// What a call spent instrument time on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activity {
    /// Setting a scan frame and scanning it.
    Imaging,
    /// Tip moves with feedback on.
    Move,
    /// Pulses and drags (feedback waits, approach and retract included).
    Manipulation,
    /// Everything else (imaging conditions, the safe state, withdrawing).
    Other,
}

/// One scan as charged: its frame and how long it took.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScanCharge {
    /// Side of the frame, nm (the larger side of a rectangular one).
    pub frame_nm: f64,
    /// Pixels per side (the larger count).
    pub pixels: usize,
    /// Instrument time of the scan, s (setting its frame included).
    pub s: f64,
}

/// Instrument time over a stretch: in all, on imaging, and the scans.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Tally {
    /// Instrument time, s.
    pub instrument_s: f64,
    /// Of it, imaging (frames set and scanned), s.
    pub imaging_s: f64,
    /// Every scan, in order.
    pub scans: Vec<ScanCharge>,
}

/// Totals of instrument time: what status.json, snapshots, builds and `mamstm runs` show.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct InstrumentTime {
    /// Instrument time, s.
    pub instrument_s: f64,
    /// Of it, imaging, s.
    pub imaging_s: f64,
    /// Scans taken.
    pub scans: u64,
    /// Pixels scanned (each pixel once, forward and backward as one).
    pub pixels: u64,
}

impl InstrumentTime {
    /// Adds a tally.
    pub fn add(&mut self, t: &Tally) {
        self.add_parts(t.instrument_s, t.imaging_s, &t.scans);
    }

    /// Adds a tally's parts (as a journal record carries them).
    pub fn add_parts(&mut self, instrument_s: f64, imaging_s: f64, scans: &[ScanCharge]) {
        self.instrument_s += instrument_s;
        self.imaging_s += imaging_s;
        self.scans += scans.len() as u64;
        self.pixels += scans.iter().map(|s| (s.pixels * s.pixels) as u64).sum::<u64>();
    }

    /// Adds other totals.
    pub fn plus(mut self, o: &InstrumentTime) -> Self {
        self.instrument_s += o.instrument_s;
        self.imaging_s += o.imaging_s;
        self.scans += o.scans;
        self.pixels += o.pixels;
        self
    }

    /// `12.3 min (imaging 81 %, 40 scans)`.
    pub fn describe(&self) -> String {
        let share = if self.instrument_s > 0.0 {
            100.0 * self.imaging_s / self.instrument_s
        } else {
            0.0
        };
        format!("{} (imaging {share:.0} %, {} scans)", duration(self.instrument_s), self.scans)
    }
}

/// `42 s`, `12.3 min`, `2.51 h`.
pub fn duration(s: f64) -> String {
    if s < 120.0 {
        format!("{s:.0} s")
    } else if s < 7200.0 {
        format!("{:.1} min", s / 60.0)
    } else {
        format!("{:.2} h", s / 3600.0)
    }
}

/// The account: totals since the start and the tally not yet taken.
#[derive(Debug, Clone, Default)]
pub struct Ledger {
    total: InstrumentTime,
    open: Tally,
    /// The frame set last: the one the next scan scans.
    frame: Option<ScanFrame>,
    /// Time of setting the frame, charged to the next scan's entry.
    frame_s: f64,
}

impl Ledger {
    /// Charges `s` seconds of instrument time to an activity.
    pub fn charge(&mut self, what: Activity, s: f64) {
        let s = if s.is_finite() { s.max(0.0) } else { 0.0 };
        self.open.instrument_s += s;
        self.total.instrument_s += s;
        if what == Activity::Imaging {
            self.open.imaging_s += s;
            self.total.imaging_s += s;
        }
    }

    /// A frame was set, taking `s` seconds.
    pub fn frame_set(&mut self, frame: ScanFrame, s: f64) {
        self.charge(Activity::Imaging, s);
        self.frame = Some(frame);
        self.frame_s += s;
    }

    /// A scan of the frame set last, taking `s` seconds.
    pub fn scanned(&mut self, s: f64) {
        self.charge(Activity::Imaging, s);
        let (frame_nm, pixels) = self
            .frame
            .map_or((0.0, 0), |f| (f.size_nm.0.max(f.size_nm.1), f.pixels.0.max(f.pixels.1)));
        let entry = ScanCharge {
            frame_nm,
            pixels,
            s: s + std::mem::take(&mut self.frame_s),
        };
        self.total.scans += 1;
        self.total.pixels += (pixels * pixels) as u64;
        self.open.scans.push(entry);
    }

    /// What accrued since the last take; the next one starts empty.
    pub fn take(&mut self) -> Tally {
        std::mem::take(&mut self.open)
    }

    /// Everything since the start.
    pub fn total(&self) -> InstrumentTime {
        self.total
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn takes_split_the_totals_and_count_every_scan_once() {
        let mut l = Ledger::default();
        l.charge(Activity::Move, 1.5);
        l.frame_set(ScanFrame::square((0.0, 0.0), 6.0, 64), 0.5);
        l.scanned(25.6);
        let a = l.take();
        l.charge(Activity::Manipulation, 0.4);
        l.frame_set(ScanFrame::square((0.0, 0.0), 3.0, 32), 0.5);
        l.scanned(6.4);
        l.charge(Activity::Imaging, f64::NAN);
        let b = l.take();
        assert_eq!(a.scans.len() + b.scans.len(), 2);
        assert!((a.instrument_s - 27.6).abs() < 1e-9 && (a.imaging_s - 26.1).abs() < 1e-9);
        assert_eq!(
            a.scans[0],
            ScanCharge {
                frame_nm: 6.0,
                pixels: 64,
                s: 26.1
            }
        );
        let mut sum = InstrumentTime::default();
        sum.add(&a);
        sum.add(&b);
        let t = l.total();
        assert!((sum.instrument_s - t.instrument_s).abs() < 1e-9 && (sum.imaging_s - t.imaging_s).abs() < 1e-9);
        assert_eq!((sum.scans, sum.pixels), (t.scans, t.pixels));
        assert_eq!(t.pixels, 64 * 64 + 32 * 32);
        assert!(l.take().scans.is_empty());
        assert_eq!(duration(30.0), "30 s");
        assert_eq!(duration(600.0), "10.0 min");
    }
}
