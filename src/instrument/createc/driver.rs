//! [`CreatecInstrument`]: the [`Instrument`] trait on top of a [`Transport`] to STMAFM.
//!
//! STMAFM runs its own manipulation routines: a vertical pulse is a tip-form pulse at an image
//! pixel, a drag is `latmanip` between two image pixels, and both move the tip there themselves
//! and restore the feedback when done. The driver converts lab nm to pixels of the frame it set
//! last, maps a drag's approach z to the lateral-manipulation setpoint, and after every
//! manipulation (success or error) and in `safe_state` restores feedback, imaging bias and setpoint.
//! `withdraw` is ScanFlow's emergency stop (Z limit on); the driver never releases it.

use super::names::{self, Access, Name};
pub use super::scan::image_from;
use super::scan::{Poll, ScanWait};
use super::transport::{Transport, Value};
use super::units;
use crate::config::createc::{CreatecApi, CreatecSettings};
use crate::image::{ScanFrame, ScanImage};
use crate::instrument::ramp::Ramp;
use crate::instrument::{Capabilities, Channel, DragSpec, Imaging, Instrument, InstrumentError, InstrumentResult, PulseSpec, Trace};
use std::time::{Duration, Instant};

mod drag;
mod manip_frame;
mod ramped;

/// Calibration read from STMAFM at connect.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// Piezo constants x, y, z, Å/V.
    pub piezo: (f64, f64, f64),
    /// High-voltage gains x, y.
    pub gain: (f64, f64),
    /// Preamp gain exponent of imaging (legacy setpoints depend on it).
    pub preamp: i32,
    /// Preamp gain exponent of lateral manipulation (legacy).
    pub lat_preamp: i32,
}

/// A CreaTec controller driven through STMAFM's remote interface.
#[derive(Debug)]
pub struct CreatecInstrument<T> {
    t: T,
    s: CreatecSettings,
    cal: Calibration,
    imaging: Imaging,
    frame: ScanFrame,
    tip: Option<(f64, f64)>,
    withdrawn: bool,
    /// How bias and setpoint changes are stepped (set by the safety envelope).
    ramp: Ramp,
}

fn refused(command: &str, detail: impl Into<String>) -> InstrumentError {
    InstrumentError::Refused {
        command: command.into(),
        detail: detail.into(),
    }
}

impl<T: Transport> CreatecInstrument<T> {
    /// Probes STMAFM, reads the calibration, the imaging conditions and the scan frame.
    pub async fn connect(t: T, s: &CreatecSettings) -> InstrumentResult<Self> {
        let mut me = Self {
            t,
            s: s.clone(),
            cal: Calibration {
                piezo: (1.0, 1.0, 1.0),
                gain: (1.0, 1.0),
                preamp: units::REFERENCE_GAIN_EXP,
                lat_preamp: units::REFERENCE_GAIN_EXP,
            },
            imaging: Imaging::default(),
            frame: ScanFrame::square((0.0, 0.0), 10.0, 64),
            tip: None,
            withdrawn: false,
            ramp: Ramp::of(&crate::config::envelope::SafetySettings::default()),
        };
        me.get(&names::SCAN_STATUS).await?;
        me.check_zlimit_off().await?;
        me.cal = me.read_calibration().await?;
        me.imaging = me.read_imaging().await?;
        me.frame = me.read_frame().await?;
        Ok(me)
    }

    /// The calibration in use.
    pub fn calibration(&self) -> Calibration {
        self.cal
    }

    /// The frame read at connect (or set last).
    pub fn frame(&self) -> ScanFrame {
        self.frame
    }

    /// Whether `withdraw` has put the Z limit on (then only reads and `safe_state` are served).
    pub fn is_withdrawn(&self) -> bool {
        self.withdrawn
    }

    /// At connect: a Z limit left on (a previous withdraw) is the operator's to release.
    async fn check_zlimit_off(&mut self) -> InstrumentResult<()> {
        if self.api() != CreatecApi::Getp {
            return Ok(());
        }
        match self.get(&names::ZLIMIT_ON).await {
            Ok(v) if v.as_text().as_deref() == Some("ON") => Err(refused(
                "SLIDER.ZLIMIT.ON",
                "the Z limit is on (the tip is held retracted, e.g. by an earlier withdraw): release it in STMAFM first; mamstm never releases it",
            )),
            Ok(_) => Ok(()),
            Err(e) => {
                tracing::warn!("createc: SLIDER.ZLIMIT.ON could not be read at connect: {e}");
                Ok(())
            }
        }
    }

    /// Refuses a manipulation whose safety-relevant parameters this API cannot write (STMAFM
    /// would use its own values), naming them, unless `accept_stmafm_settings` says so.
    fn writable(&self, what: &str, params: &[&Name]) -> InstrumentResult<()> {
        let missing: Vec<&str> = params.iter().filter(|n| n.access(self.api()) == Access::Absent).map(|n| n.what).collect();
        if missing.is_empty() || self.s.accept_stmafm_settings {
            return Ok(());
        }
        Err(refused(
            what,
            format!(
                "instrument.createc.api = {:?} has no STMAFM name for: {}; STMAFM would use its own values. \
                 Use api = \"getp\", or set instrument.createc.accept_stmafm_settings = true after checking them in STMAFM",
                self.api(),
                missing.join(", ")
            ),
        ))
    }

    /// Refuses anything that moves the tip, scans or changes the bias once withdrawn.
    fn not_withdrawn(&self, what: &str) -> InstrumentResult<()> {
        if self.withdrawn {
            return Err(refused(
                what,
                "the tip is withdrawn (SLIDER.ZLIMIT.ON = ON, sent by withdraw): mamstm never releases it; release the Z limit in STMAFM and start a new run",
            ));
        }
        Ok(())
    }

    /// The transport back, e.g. the fake after a test (nothing is sent).
    pub fn into_transport(self) -> T {
        self.t
    }

    /// The transport (e.g. the fake, for inspection in tests).
    pub fn transport(&self) -> &T {
        &self.t
    }

    fn api(&self) -> CreatecApi {
        self.s.api
    }

    fn absent(&self, n: &Name) -> InstrumentError {
        refused(
            n.what,
            format!("no STMAFM name is known for this with instrument.createc.api = {:?}", self.api()),
        )
    }

    /// Reads a parameter (or a property without arguments).
    async fn get(&mut self, n: &Name) -> InstrumentResult<Value> {
        let legacy = self.api() == CreatecApi::Legacy;
        match n.access(self.api()) {
            Access::Param(k) if legacy => self.t.invoke("getparam", vec![Value::Str(k.into())]).await,
            Access::Param(k) => self.t.invoke("getp", vec![Value::Str(k.into()), Value::Str(String::new())]).await,
            Access::Method(m) => self.t.invoke(m, vec![]).await,
            Access::Action(_) | Access::Absent => Err(self.absent(n)),
        }
    }

    async fn get_f64(&mut self, n: &Name) -> InstrumentResult<f64> {
        let v = self.get(n).await?;
        v.as_f64()
            .filter(|x| x.is_finite())
            .ok_or_else(|| refused(n.what, format!("expected a number, got {v}")))
    }

    /// Writes a parameter; a parameter this generation lacks is skipped (said in docs/createc.md;
    /// manipulations check first that their safety-relevant ones exist, [`Self::writable`]).
    async fn set(&mut self, n: &Name, v: Value) -> InstrumentResult<()> {
        let legacy = self.api() == CreatecApi::Legacy;
        let cmd = if legacy { "setparam" } else { "setp" };
        match n.access(self.api()) {
            Access::Param(k) => self.t.invoke(cmd, vec![Value::Str(k.into()), v]).await.map(|_| ()),
            Access::Absent => Ok(()),
            Access::Action(_) | Access::Method(_) => Err(self.absent(n)),
        }
    }

    /// Runs an action (`setp(key, argument)`) or a method with arguments; never retried.
    async fn act(&mut self, n: &Name, args: Vec<Value>) -> InstrumentResult<Value> {
        match n.access(self.api()) {
            Access::Action(k) => {
                let arg = match args.len() {
                    0 => Value::Str(String::new()),
                    1 => args.into_iter().next().unwrap_or(Value::Empty),
                    _ => Value::List(args),
                };
                let cmd = if n == &names::SCAN_DATA { "getp" } else { "setp" };
                self.t.invoke(cmd, vec![Value::Str(k.into()), arg]).await
            }
            Access::Method(m) => self.t.invoke(m, args).await,
            Access::Param(_) | Access::Absent => Err(self.absent(n)),
        }
    }

    async fn read_calibration(&mut self) -> InstrumentResult<Calibration> {
        let px = self.get_f64(&names::PIEZO_X).await?;
        let py = self.get_f64(&names::PIEZO_Y).await?;
        let pz = self.get_f64(&names::PIEZO_Z).await?;
        let gx = self.get_f64(&names::GAIN_X).await?;
        let gy = self.get_f64(&names::GAIN_Y).await?;
        let preamp = self.get_f64(&names::PREAMP).await?.round() as i32;
        let lat_preamp = match self.api() {
            CreatecApi::Legacy => self.get_f64(&names::LAT_GAIN).await?.round() as i32,
            CreatecApi::Getp => preamp,
        };
        for (what, v) in [
            ("Xpiezoconst", px),
            ("Ypiezoconst", py),
            ("Zpiezoconst", pz),
            ("GainX", gx),
            ("GainY", gy),
        ] {
            if v <= 0.0 {
                return Err(refused(what, format!("{v}: must be > 0")));
            }
        }
        Ok(Calibration {
            piezo: (px, py, pz),
            gain: (gx, gy),
            preamp,
            lat_preamp,
        })
    }

    async fn read_imaging(&mut self) -> InstrumentResult<Imaging> {
        let bias = self.get_f64(&names::BIAS).await?;
        let sp = self.get_f64(&names::SETPOINT).await?;
        Ok(match self.api() {
            CreatecApi::Getp => Imaging {
                bias_mv: bias * 1e3,
                setpoint_pa: sp * 1e12,
            },
            CreatecApi::Legacy => Imaging {
                bias_mv: bias,
                setpoint_pa: units::pa_from_logiset(sp, self.cal.preamp),
            },
        })
    }

    async fn read_offset(&mut self) -> InstrumentResult<(f64, f64)> {
        let x = self.get_f64(&names::OFFSET_X).await?;
        let y = self.get_f64(&names::OFFSET_Y).await?;
        let (x, y) = match self.api() {
            CreatecApi::Getp => (x, y),
            CreatecApi::Legacy => {
                let (c, b) = (self.cal, self.s.dac_bits);
                (
                    units::offset_nm_from_dac(x, c.gain.0, c.piezo.0, b),
                    units::offset_nm_from_dac(y, c.gain.1, c.piezo.1, b),
                )
            }
        };
        Ok((x, units::stmafm_y(y)))
    }

    async fn read_frame(&mut self) -> InstrumentResult<ScanFrame> {
        let nx = self.get_f64(&names::NUM_X).await?.max(1.0) as usize;
        let ny = self.get_f64(&names::NUM_Y).await?.max(1.0) as usize;
        let (w, h) = (self.get_f64(&names::SIZE_X).await?, self.get_f64(&names::SIZE_Y).await?);
        let angle = self.get_f64(&names::ROTATION).await?;
        let (c, b) = (self.cal, self.s.dac_bits);
        let size = match self.api() {
            CreatecApi::Getp => (w, h),
            CreatecApi::Legacy => (
                units::pixel_nm(w, c.gain.0, c.piezo.0, b) * nx as f64,
                units::pixel_nm(h, c.gain.1, c.piezo.1, b) * ny as f64,
            ),
        };
        let offset = self.read_offset().await?;
        Ok(units::frame_at_offset(offset, size, (nx, ny), angle))
    }

    /// Sends a frame; returns the frame STMAFM will really scan (legacy sizes are whole DAC steps).
    async fn send_frame(&mut self, f: ScanFrame) -> InstrumentResult<ScanFrame> {
        let (c, b) = (self.cal, self.s.dac_bits);
        self.set(&names::NUM_X, Value::Int(f.pixels.0 as i32)).await?;
        self.set(&names::NUM_Y, Value::Int(f.pixels.1 as i32)).await?;
        let size = match self.api() {
            CreatecApi::Getp => {
                self.set(&names::SIZE_X, Value::Float(f.size_nm.0)).await?;
                self.set(&names::SIZE_Y, Value::Float(f.size_nm.1)).await?;
                f.size_nm
            }
            CreatecApi::Legacy => {
                let (px, py) = f.pixel_nm();
                let (dx, dy) = (units::delta_dac(px, c.gain.0, c.piezo.0, b), units::delta_dac(py, c.gain.1, c.piezo.1, b));
                self.set(&names::SIZE_X, Value::Int(dx as i32)).await?;
                self.set(&names::SIZE_Y, Value::Int(dy as i32)).await?;
                (
                    units::pixel_nm(dx as f64, c.gain.0, c.piezo.0, b) * f.pixels.0 as f64,
                    units::pixel_nm(dy as f64, c.gain.1, c.piezo.1, b) * f.pixels.1 as f64,
                )
            }
        };
        self.set(&names::ROTATION, Value::Float(f.angle_deg)).await?;
        let o = units::offset_point(&f);
        let v = vec![
            Value::Float(units::offset_volts(o.0, c.piezo.0)),
            Value::Float(units::offset_volts(units::stmafm_y(o.1), c.piezo.1)),
        ];
        self.act(&names::OFFSET_SET, v).await?;
        Ok(units::frame_at_offset(o, size, f.pixels, f.angle_deg))
    }

    /// Feedback on, imaging bias and setpoint: after every manipulation and in the safe state.
    async fn restore(&mut self) -> InstrumentResult<()> {
        self.set(&names::FEEDBACK, Value::Str("ON".into())).await?;
        self.write_imaging(self.imaging).await
    }

    /// Restores after a manipulation body; the body's error wins over a restore error.
    async fn finish<R>(&mut self, r: InstrumentResult<R>) -> InstrumentResult<R> {
        let restored = self.restore().await;
        if let (Err(e), Err(re)) = (&r, &restored) {
            tracing::error!("createc: restore after a failed manipulation ({e}) failed too: {re}");
        }
        let v = r?;
        restored.map(|_| v)
    }

    /// The pixel of a lab point in the current frame, or an error naming the point.
    fn pixel(&self, what: &str, p: (f64, f64)) -> InstrumentResult<(i64, i64)> {
        let px = units::to_pixel(&self.frame, p);
        if units::in_frame(&self.frame, px) {
            Ok(px)
        } else {
            Err(InstrumentError::OutOfLimits(format!(
                "{what} ({:.3}, {:.3}) nm lies outside the scan frame (centre {:?}, size {:?} nm): STMAFM manipulates at image pixels",
                p.0, p.1, self.frame.centre_nm, self.frame.size_nm
            )))
        }
    }

    async fn pulse_body(&mut self, p: PulseSpec, px: (i64, i64)) -> InstrumentResult<Trace> {
        match self.api() {
            CreatecApi::Getp => {
                self.set(&names::TIP_VOLT, Value::Float(p.bias_mv * 1e-3)).await?;
                self.set(&names::TIP_Z, Value::Float(p.approach_nm)).await?;
                self.set(&names::TIP_LENGTH, Value::Float(p.duration_s)).await?;
                self.set(&names::TIP_Z_OFFSET, Value::Float(0.0)).await?;
                self.set(&names::TIP_SPEED, Value::Float(self.s.move_speed_nm_s)).await?;
                self.act(&names::TIP_START, vec![Value::pair_i32(px.0, px.1)]).await?;
            }
            CreatecApi::Legacy => {
                self.set(&names::TIP_VOLT, Value::Float(p.bias_mv)).await?;
                let z = units::z_mv_from_nm(p.approach_nm, self.cal.piezo.2);
                self.set(&names::TIP_Z, Value::Float(z)).await?;
                self.set(&names::TIP_Z_OFFSET, Value::Float(0.0)).await?;
                self.act(&names::TIP_START, vec![Value::Int(px.0 as i32), Value::Int(px.1 as i32)])
                    .await?;
            }
        }
        // Tip-form returns no trace; I_max is not honoured in hardware (docs/createc.md).
        Ok(Trace::default())
    }

    /// Starts a scan and polls its status until it has run and is over (the rule of [`ScanWait`]).
    async fn run_scan(&mut self) -> InstrumentResult<()> {
        self.act(&names::SCAN_START, vec![]).await?;
        let poll = Duration::from_millis(self.s.poll_ms);
        let (t0, mut wait) = (Instant::now(), ScanWait::default());
        loop {
            let status = self.get(&names::SCAN_STATUS).await?;
            match wait.poll(status.as_f64(), t0.elapsed(), poll) {
                Poll::Done => return Ok(()),
                Poll::NeverStarted => {
                    return Err(refused(
                        "STMAFM.SCANSTATUS",
                        format!(
                            "the scan never started: no status 2 (scanning) within {:.1} s of START, last {status}",
                            t0.elapsed().as_secs_f64()
                        ),
                    ));
                }
                Poll::Wait => tokio::time::sleep(poll).await,
            }
        }
    }
}

impl<T: Transport> Instrument for CreatecInstrument<T> {
    fn describe(&self) -> String {
        format!("CreaTec STMAFM ({:?} API) via {}", self.api(), self.t.describe())
    }

    fn set_ramp(&mut self, ramp: Ramp) {
        self.ramp = ramp;
    }

    fn controller_frame(&self) -> Option<ScanFrame> {
        Some(self.frame)
    }

    fn drag_current_pa(&self, d: &DragSpec) -> Option<f64> {
        Some(units::latman_setpoint_pa(self.imaging.setpoint_pa, d.approach_nm, self.s.kappa_per_nm))
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities {
            pulse_current_limit: false,
            current_channel: true,
        }
    }

    async fn set_frame(&mut self, f: ScanFrame) -> InstrumentResult<()> {
        self.not_withdrawn("set_frame")?;
        self.frame = self.send_frame(f).await?;
        Ok(())
    }

    async fn scan(&mut self, channel: Channel) -> InstrumentResult<ScanImage> {
        self.not_withdrawn("scan")?;
        self.run_scan().await?;
        let code = match channel {
            Channel::Topography => vec![Value::Int(1), Value::Int(4)],
            Channel::Current => vec![Value::Int(2), Value::Int(3)],
        };
        let v = self.act(&names::SCAN_DATA, code).await?;
        image_from(v, self.frame, channel)
    }

    async fn imaging(&mut self) -> InstrumentResult<Imaging> {
        self.imaging = self.read_imaging().await?;
        Ok(self.imaging)
    }

    async fn set_imaging(&mut self, im: Imaging) -> InstrumentResult<()> {
        self.not_withdrawn("set_imaging")?;
        self.write_imaging(im).await?;
        self.imaging = im;
        Ok(())
    }

    async fn move_tip(&mut self, to_nm: (f64, f64), _speed_nm_s: f64) -> InstrumentResult<()> {
        // STMAFM's tip-form and latmanip move the tip to their pixel themselves: remember the
        // target (the pulse gets a frame that holds it: manip_frame.rs; the envelope checked the
        // area).
        self.not_withdrawn("move_tip")?;
        self.tip = Some(to_nm);
        Ok(())
    }

    async fn tip_position(&mut self) -> InstrumentResult<(f64, f64)> {
        match self.tip {
            Some(p) => Ok(p),
            None => self.read_offset().await,
        }
    }

    async fn pulse(&mut self, p: PulseSpec) -> InstrumentResult<Trace> {
        self.not_withdrawn("pulse")?;
        self.writable("pulse", &[&names::TIP_LENGTH])?;
        let tip = self.tip.ok_or_else(|| refused("pulse", "no tip position: move the tip first"))?;
        let r = self
            .in_manipulation_frame(&[tip], async |me: &mut Self| {
                let px = me.pixel("tip position", tip)?;
                me.pulse_body(p, px).await
            })
            .await;
        self.finish(r).await
    }

    async fn drag(&mut self, d: DragSpec) -> InstrumentResult<Trace> {
        self.not_withdrawn("drag")?;
        self.writable("drag", &[&names::LAT_SPEED, &names::LAT_FEEDBACK])?;
        let sp = self.latman_setpoint(&d)?;
        let r = self
            .in_manipulation_frame(&[d.start_nm, d.end_nm], async |me: &mut Self| me.drag_body(d, sp).await)
            .await;
        self.tip = Some(d.end_nm);
        self.finish(r).await
    }

    /// ScanFlow's emergency stop: STOP, `SLIDER.ZLIMIT.RETRACT.NM`, `SLIDER.ZLIMIT.ON` = ON, read back.
    async fn withdraw(&mut self) -> InstrumentResult<()> {
        if self.api() == CreatecApi::Legacy {
            return Err(refused(
                "withdraw",
                "no Z-limit name is known for instrument.createc.api = \"legacy\": use STMAFM's own Z controls (docs/createc.md)",
            ));
        }
        // From here on nothing moves the tip, whatever fails below.
        self.withdrawn = true;
        if let Err(e) = self.act(&names::SCAN_STOP, vec![]).await {
            tracing::warn!("createc: withdraw: stopping the scan failed ({e}); retracting anyway");
        }
        self.set(&names::ZLIMIT_RETRACT, Value::Float(self.s.withdraw_retract_nm)).await?;
        self.set(&names::ZLIMIT_ON, Value::Str("ON".into())).await?;
        let back = self.get(&names::ZLIMIT_ON).await?;
        if back.as_text().as_deref() != Some("ON") {
            return Err(refused(
                "withdraw",
                format!("SLIDER.ZLIMIT.ON reads {back} after it was set to \"ON\": the tip may not be retracted"),
            ));
        }
        Ok(())
    }

    async fn safe_state(&mut self) -> InstrumentResult<()> {
        // Restore even when stopping a scan fails; report the first error.
        let withdrawn = self.withdrawn;
        let stopped = match self.api() {
            CreatecApi::Getp => match self.get_f64(&names::SCAN_STATUS).await {
                Ok(status) if status != 2.0 => Ok(()),
                Ok(_) => self.act(&names::SCAN_STOP, vec![]).await.map(|_| ()),
                Err(e) => Err(e),
            },
            CreatecApi::Legacy => Ok(()),
        };
        if withdrawn {
            // The Z limit holds the tip: no bias, setpoint or feedback change until the operator releases it.
            return stopped;
        }
        let restored = self.restore().await;
        stopped.and(restored)
    }
}
