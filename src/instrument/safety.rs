//! The safety envelope: the one place where limits are enforced, below the agent. An action
//! outside it never reaches the instrument; it is refused (no silent clipping). Every call also
//! gets a timeout here.

use super::erased::AnyInstrument;
use super::{Capabilities, Channel, DragSpec, Imaging, Instrument, InstrumentError, InstrumentResult, PulseSpec, Trace};
use crate::config::envelope::SafetySettings;
use crate::image::{ScanFrame, ScanImage};
use crate::instrument::ramp::Ramp;
use std::time::Duration;

/// An instrument behind the safety envelope.
#[derive(Debug)]
pub struct Guarded<I> {
    inner: I,
    limits: SafetySettings,
    timeout: Duration,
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
        Self { inner, limits, timeout }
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

    async fn set_frame(&mut self, frame: ScanFrame) -> InstrumentResult<()> {
        self.check_frame(&frame)?;
        let t = self.timeout;
        tokio::time::timeout(t, self.inner.set_frame(frame))
            .await
            .unwrap_or_else(|_| Err(timeout("set_frame", t)))
    }

    async fn scan(&mut self, channel: Channel) -> InstrumentResult<ScanImage> {
        // A scan may take long on a real instrument: allow it 20 timeouts.
        let t = self.timeout * 20;
        tokio::time::timeout(t, self.inner.scan(channel))
            .await
            .unwrap_or_else(|_| Err(timeout("scan", t)))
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
        tokio::time::timeout(t, self.inner.set_imaging(imaging))
            .await
            .unwrap_or_else(|_| Err(timeout("set_imaging", t)))
    }

    async fn move_tip(&mut self, to_nm: (f64, f64), speed_nm_s: f64) -> InstrumentResult<()> {
        self.check_point("tip target", to_nm)?;
        require(speed_nm_s.is_finite() && speed_nm_s > 0.0, || {
            format!("tip speed {speed_nm_s} nm/s must be > 0")
        })?;
        let t = self.timeout;
        tokio::time::timeout(t, self.inner.move_tip(to_nm, speed_nm_s))
            .await
            .unwrap_or_else(|_| Err(timeout("move_tip", t)))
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
        tokio::time::timeout(t, self.inner.pulse(pulse))
            .await
            .unwrap_or_else(|_| Err(timeout("pulse", t)))
    }

    async fn drag(&mut self, drag: DragSpec) -> InstrumentResult<Trace> {
        self.check_drag(&drag)?;
        let t = self.timeout + crate::util::secs(drag.length_nm() / drag.speed_nm_s * 1.5) + self.ramp_time() * 2;
        tokio::time::timeout(t, self.inner.drag(drag))
            .await
            .unwrap_or_else(|_| Err(timeout("drag", t)))
    }

    async fn withdraw(&mut self) -> InstrumentResult<()> {
        let t = self.timeout;
        tokio::time::timeout(t, self.inner.withdraw())
            .await
            .unwrap_or_else(|_| Err(timeout("withdraw", t)))
    }

    async fn safe_state(&mut self) -> InstrumentResult<()> {
        let t = self.timeout + self.ramp_time();
        tokio::time::timeout(t, self.inner.safe_state())
            .await
            .unwrap_or_else(|_| Err(timeout("safe_state", t)))
    }
}

fn timeout(command: &str, t: Duration) -> InstrumentError {
    InstrumentError::Timeout {
        command: command.into(),
        ms: t.as_millis() as u64,
    }
}
