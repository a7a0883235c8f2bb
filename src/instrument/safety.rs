//! The safety envelope: the one place where limits are enforced, below the agent. An action
//! outside it never reaches the instrument; it is refused (no silent clipping). Every call also
//! gets a timeout here.

use super::erased::AnyInstrument;
use super::ledger::{Activity, InstrumentTime, Ledger, Tally};
use super::{Capabilities, Channel, DragSpec, Imaging, Instrument, InstrumentError, InstrumentResult, PulseSpec, Trace};
use crate::config::envelope::SafetySettings;
use crate::image::{ScanFrame, ScanImage};
use crate::instrument::ramp::Ramp;
use std::time::{Duration, Instant};

/// An instrument behind the safety envelope.
#[derive(Debug)]
pub struct Guarded<I> {
    inner: I,
    limits: SafetySettings,
    timeout: Duration,
    /// The instrument time of every call passed on.
    ledger: Ledger,
    /// The call under way, charged when it ends (or, if it was dropped, at the next call).
    in_flight: Option<(Charge, Stamp)>,
}

/// What a call under way will be charged as.
#[derive(Debug, Clone, Copy)]
enum Charge {
    /// An activity.
    Time(Activity),
    /// Setting this frame.
    Frame(ScanFrame),
    /// A scan of the frame set last.
    Scan,
}

/// When a call started: the instrument's own clock (a simulator's) and the wall clock.
#[derive(Debug, Clone, Copy)]
struct Stamp {
    clock: Option<f64>,
    wall: Instant,
}

/// Fails with `OutOfLimits` when `ok` is false.
fn require(ok: bool, what: impl FnOnce() -> String) -> InstrumentResult<()> {
    if ok { Ok(()) } else { Err(InstrumentError::OutOfLimits(what())) }
}

impl<I: Instrument> Guarded<I> {
    /// Wraps an instrument with limits and a per-call timeout; limits beyond the hard outer
    /// bounds (a config validates against them; code that builds settings may not) are cut to them.
    pub fn new(inner: I, mut limits: SafetySettings, timeout: Duration) -> Self {
        use crate::config::envelope::{HARD_MAX_APPROACH_NM, HARD_MAX_BIAS_MV, HARD_MAX_CURRENT_PA, HARD_MAX_DRAG_SPEED_NM_S};
        limits.max_bias_mV = limits.max_bias_mV.min(HARD_MAX_BIAS_MV);
        limits.max_approach_nm = limits.max_approach_nm.min(HARD_MAX_APPROACH_NM);
        limits.i_max_pA = limits.i_max_pA.min(HARD_MAX_CURRENT_PA);
        limits.max_drag_speed_nm_s = limits.max_drag_speed_nm_s.min(HARD_MAX_DRAG_SPEED_NM_S);
        limits.max_drag_current_pA = limits.max_drag_current_pA.min(HARD_MAX_CURRENT_PA);
        let mut inner = inner;
        inner.set_ramp(Ramp::of(&limits));
        Self {
            inner,
            limits,
            timeout,
            ledger: Ledger::default(),
            in_flight: None,
        }
    }

    /// The instrument time accrued since the last take (a call dropped midway included).
    pub fn take_time(&mut self) -> Tally {
        self.end();
        self.ledger.take()
    }

    /// The instrument time of every call so far.
    pub fn instrument_time(&self) -> InstrumentTime {
        self.ledger.total()
    }

    /// A call starts: charge one that was dropped, then stamp this one.
    fn begin(&mut self, what: Charge) {
        self.end();
        let stamp = Stamp {
            clock: self.inner.clock_s(),
            wall: Instant::now(),
        };
        self.in_flight = Some((what, stamp));
    }

    /// The call under way ended: its instrument time is the instrument's own clock's advance, or
    /// the call's measured duration on an instrument without one.
    fn end(&mut self) {
        let Some((what, start)) = self.in_flight.take() else { return };
        let s = match (start.clock, self.inner.clock_s()) {
            (Some(a), Some(b)) => b - a,
            _ => start.wall.elapsed().as_secs_f64(),
        };
        match what {
            Charge::Time(a) => self.ledger.charge(a, s),
            Charge::Frame(f) => self.ledger.frame_set(f, s),
            Charge::Scan => self.ledger.scanned(s),
        }
    }

    /// The longest ramp the envelope allows (bias across its whole range, setpoint over five
    /// decades): added to the timeout of calls that ramp.
    fn ramp_time(&self) -> Duration {
        let r = Ramp::of(&self.limits);
        let bias = r.bias_steps(-self.limits.max_bias_mV, self.limits.max_bias_mV).len();
        let setpoint = r.setpoint_steps(1.0, 1e5).len();
        r.dwell * (bias + setpoint) as u32
    }

    /// The wrapped instrument (for simulator-only inspection in tests).
    pub fn inner(&self) -> &I {
        &self.inner
    }

    /// The wrapped instrument, mutably.
    pub fn inner_mut(&mut self) -> &mut I {
        &mut self.inner
    }

    /// The limits in force.
    pub fn limits(&self) -> &SafetySettings {
        &self.limits
    }

    fn in_area(&self, p: (f64, f64)) -> bool {
        let [x0, y0, x1, y1] = self.limits.area_nm;
        p.0 >= x0 && p.0 <= x1 && p.1 >= y0 && p.1 <= y1
    }

    fn check_point(&self, what: &str, p: (f64, f64)) -> InstrumentResult<()> {
        require(p.0.is_finite() && p.1.is_finite() && self.in_area(p), || {
            format!("{what} ({:.3}, {:.3}) nm is outside safety.area_nm {:?}", p.0, p.1, self.limits.area_nm)
        })
    }

    fn check_bias(&self, v: f64) -> InstrumentResult<()> {
        require(v.is_finite() && v.abs() <= self.limits.max_bias_mV, || {
            format!("bias {v} mV exceeds safety.max_bias_mV = {}", self.limits.max_bias_mV)
        })
    }

    fn check_approach(&self, z: f64) -> InstrumentResult<()> {
        require(z.is_finite() && (0.0..=self.limits.max_approach_nm).contains(&z), || {
            format!("approach {z} nm is outside 0 … safety.max_approach_nm = {}", self.limits.max_approach_nm)
        })
    }

    fn check_speed(&self, s: f64) -> InstrumentResult<()> {
        require(s.is_finite() && s > 0.0 && s <= self.limits.max_drag_speed_nm_s, || {
            format!(
                "speed {s} nm/s is outside (0, safety.max_drag_speed_nm_s = {}]",
                self.limits.max_drag_speed_nm_s
            )
        })
    }

    /// Checks a pulse against the envelope without sending it.
    pub fn check_pulse(&self, tip_nm: (f64, f64), p: &PulseSpec) -> InstrumentResult<()> {
        self.check_point("tip position", tip_nm)?;
        self.check_bias(p.bias_mv)?;
        self.check_approach(p.approach_nm)?;
        require(p.i_max_pa > 0.0 && p.i_max_pa <= self.limits.i_max_pA, || {
            format!("I_max {} pA exceeds safety.i_max_pA = {}", p.i_max_pa, self.limits.i_max_pA)
        })?;
        require(p.duration_s > 0.0 && p.duration_s <= 10.0, || {
            format!("pulse duration {} s is outside (0, 10]", p.duration_s)
        })
    }

    /// Checks a drag against the envelope without sending it, the current it would command too
    /// (`safety.max_drag_current_pA`, at most the hard 100 nA).
    pub fn check_drag(&self, d: &DragSpec) -> InstrumentResult<()> {
        self.check_point("drag start", d.start_nm)?;
        self.check_point("drag end", d.end_nm)?;
        self.check_bias(d.bias_mv)?;
        self.check_approach(d.approach_nm)?;
        self.check_speed(d.speed_nm_s)?;
        match self.inner.drag_current_pa(d) {
            Some(i) => require(i.is_finite() && i.abs() <= self.limits.max_drag_current_pA, || {
                format!(
                    "the drag at approach {} nm would command a setpoint of {i:.0} pA, beyond safety.max_drag_current_pA = {}",
                    d.approach_nm, self.limits.max_drag_current_pA
                )
            }),
            None => Ok(()),
        }
    }

    /// Checks a scan frame: all four corners inside the allowed area.
    pub fn check_frame(&self, f: &ScanFrame) -> InstrumentResult<()> {
        for (fx, fy) in [(0.0, 0.0), (f.size_nm.0, 0.0), (0.0, f.size_nm.1), f.size_nm] {
            self.check_point("scan frame corner", f.to_lab(fx, fy))?;
        }
        Ok(())
    }
}

impl<I: Instrument + 'static> Guarded<I> {
    /// The same envelope over the same instrument with its type erased: what the session and the
    /// mask sweep run on, so that they are compiled once ([`super::erased`]).
    pub fn erased(self) -> Guarded<AnyInstrument> {
        Guarded {
            inner: AnyInstrument::new(self.inner),
            limits: self.limits,
            timeout: self.timeout,
            ledger: self.ledger,
            in_flight: self.in_flight,
        }
    }
}

impl<I: Instrument> Instrument for Guarded<I> {
    fn describe(&self) -> String {
        self.inner.describe()
    }

    fn capabilities(&self) -> Capabilities {
        self.inner.capabilities()
    }

    fn controller_frame(&self) -> Option<ScanFrame> {
        self.inner.controller_frame()
    }

    fn clock_s(&self) -> Option<f64> {
        self.inner.clock_s()
    }

    async fn set_frame(&mut self, frame: ScanFrame) -> InstrumentResult<()> {
        self.check_frame(&frame)?;
        let t = self.timeout;
        self.begin(Charge::Frame(frame));
        let r = tokio::time::timeout(t, self.inner.set_frame(frame))
            .await
            .unwrap_or_else(|_| Err(timeout("set_frame", t)));
        self.end();
        r
    }

    async fn scan(&mut self, channel: Channel) -> InstrumentResult<ScanImage> {
        // A scan may take long on a real instrument: allow it 20 timeouts.
        let t = self.timeout * 20;
        self.begin(Charge::Scan);
        let r = tokio::time::timeout(t, self.inner.scan(channel))
            .await
            .unwrap_or_else(|_| Err(timeout("scan", t)));
        self.end();
        r
    }

    async fn imaging(&mut self) -> InstrumentResult<Imaging> {
        let t = self.timeout;
        tokio::time::timeout(t, self.inner.imaging())
            .await
            .unwrap_or_else(|_| Err(timeout("imaging", t)))
    }

    async fn set_imaging(&mut self, imaging: Imaging) -> InstrumentResult<()> {
        self.check_bias(imaging.bias_mv)?;
        require(imaging.setpoint_pa.abs() <= self.limits.i_max_pA, || {
            format!("setpoint {} pA exceeds safety.i_max_pA = {}", imaging.setpoint_pa, self.limits.i_max_pA)
        })?;
        let t = self.timeout + self.ramp_time();
        self.begin(Charge::Time(Activity::Other));
        let r = tokio::time::timeout(t, self.inner.set_imaging(imaging))
            .await
            .unwrap_or_else(|_| Err(timeout("set_imaging", t)));
        self.end();
        r
    }

    async fn move_tip(&mut self, to_nm: (f64, f64), speed_nm_s: f64) -> InstrumentResult<()> {
        self.check_point("tip target", to_nm)?;
        require(speed_nm_s.is_finite() && speed_nm_s > 0.0, || {
            format!("tip speed {speed_nm_s} nm/s must be > 0")
        })?;
        let t = self.timeout;
        self.begin(Charge::Time(Activity::Move));
        let r = tokio::time::timeout(t, self.inner.move_tip(to_nm, speed_nm_s))
            .await
            .unwrap_or_else(|_| Err(timeout("move_tip", t)));
        self.end();
        r
    }

    async fn tip_position(&mut self) -> InstrumentResult<(f64, f64)> {
        let t = self.timeout;
        tokio::time::timeout(t, self.inner.tip_position())
            .await
            .unwrap_or_else(|_| Err(timeout("tip_position", t)))
    }

    async fn pulse(&mut self, pulse: PulseSpec) -> InstrumentResult<Trace> {
        let t = self.timeout;
        let tip = tokio::time::timeout(t, self.inner.tip_position())
            .await
            .unwrap_or_else(|_| Err(timeout("tip_position", t)))?;
        self.check_pulse(tip, &pulse)?;
        let t = self.timeout + crate::util::secs(pulse.duration_s);
        self.begin(Charge::Time(Activity::Manipulation));
        let r = tokio::time::timeout(t, self.inner.pulse(pulse))
            .await
            .unwrap_or_else(|_| Err(timeout("pulse", t)));
        self.end();
        r
    }

    async fn drag(&mut self, drag: DragSpec) -> InstrumentResult<Trace> {
        self.check_drag(&drag)?;
        let t = self.timeout + crate::util::secs(drag.length_nm() / drag.speed_nm_s * 1.5) + self.ramp_time() * 2;
        self.begin(Charge::Time(Activity::Manipulation));
        let r = tokio::time::timeout(t, self.inner.drag(drag))
            .await
            .unwrap_or_else(|_| Err(timeout("drag", t)));
        self.end();
        r
    }

    async fn withdraw(&mut self) -> InstrumentResult<()> {
        let t = self.timeout;
        self.begin(Charge::Time(Activity::Other));
        let r = tokio::time::timeout(t, self.inner.withdraw())
            .await
            .unwrap_or_else(|_| Err(timeout("withdraw", t)));
        self.end();
        r
    }

    async fn safe_state(&mut self) -> InstrumentResult<()> {
        let t = self.timeout + self.ramp_time();
        self.begin(Charge::Time(Activity::Other));
        let r = tokio::time::timeout(t, self.inner.safe_state())
            .await
            .unwrap_or_else(|_| Err(timeout("safe_state", t)));
        self.end();
        r
    }
}

fn timeout(command: &str, t: Duration) -> InstrumentError {
    InstrumentError::Timeout {
        command: command.into(),
        ms: t.as_millis() as u64,
    }
}
