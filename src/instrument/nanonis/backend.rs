//! The simulated controller behind the sim-server: the low-level Nanonis state (bias, Z,
//! feedback, Follow-Me motion, pulse in progress, scan buffer, tip recorder) on top of the
//! simulated instrument, whose response models move the moieties and whose renderer makes scans.
//!
//! Time is real (Instant): a move or pulse takes its duration, so aborts and I_max watches can
//! be tested for latency. The moiety response to a drag is applied when its motion ends or stops.

use super::commands::{Command, PropsLayout};
use super::dialect::{Dialect, GrabOrder, SignalGen, TipRecLayout};
use super::replies::Reply;
use crate::image::ScanImage;
use crate::instrument::sim::{SimCall, SimHandle, SimInstrument};
use crate::instrument::{Channel, DragSpec, Instrument, PulseSpec, Trace};
use std::time::{Duration, Instant};

/// Piezo Z at imaging height, m (non-zero so that a client must work relative to it).
pub const Z_IMAGING_M: f32 = 5e-9;
/// Longest Follow-Me move the simulated controller starts, s (an hour: far beyond any real one).
const MAX_MOVE_S: f64 = 3600.0;

/// Follow-Me speed when the scan speed is selected, m/s.
const SCAN_SPEED_M_S: f32 = 20e-9;

#[derive(Debug, Clone, Copy)]
struct Motion {
    from: (f64, f64),
    to: (f64, f64),
    start: Instant,
    speed_nm_s: f64,
    /// Approach (nm) and bias (mV) when feedback was off: a lateral manipulation.
    drag: Option<(f64, f64)>,
}

#[derive(Debug, Clone)]
struct PulseRun {
    start: Instant,
    width_s: f64,
    bias_v: f32,
    trace: Trace,
}

/// The simulated controller.
#[derive(Debug)]
pub struct Backend {
    sim: SimInstrument,
    world: SimHandle,
    dialect: Dialect,
    /// Continuous scan is on: a frame that ends starts the next at once.
    continuous: bool,
    /// The next frame has started over the grabbed one (continuous scan): a grab reads it
    /// half-filled.
    restarted: bool,
    bias_v: f32,
    z_m: f32,
    withdrawn: bool,
    speed_m_s: f32,
    motion: Option<Motion>,
    pulse: Option<PulseRun>,
    buffer: (Vec<i32>, i32, i32),
    scans: Option<(ScanImage, ScanImage, bool)>,
    tiprec: Trace,
    /// Test knob: from this many seconds into a pulse the current is multiplied by the factor.
    pub spike: Option<(f64, f32)>,
}

type Answer = Result<(Reply, Option<Duration>), String>;

impl Backend {
    /// A controller over a simulated instrument (its time scale is set to 0: the backend keeps time).
    pub fn new(mut sim: SimInstrument, dialect: Dialect) -> Self {
        sim.set_time_scale(0.0);
        let world = sim.handle();
        let (bias_v, px) = {
            let w = world.world();
            ((w.imaging.bias_mv * 1e-3) as f32, w.frame.pixels)
        };
        let buffer = (vec![dialect.z as i32, dialect.current as i32], px.0 as i32, px.1 as i32);
        Self {
            sim,
            world,
            continuous: dialect.continuous,
            restarted: false,
            dialect,
            bias_v,
            z_m: Z_IMAGING_M,
            withdrawn: false,
            speed_m_s: SCAN_SPEED_M_S,
            motion: None,
            pulse: None,
            buffer,
            scans: None,
            tiprec: Trace::default(),
            spike: None,
        }
    }

    /// The simulated world.
    pub fn world(&self) -> SimHandle {
        self.world.clone()
    }

    fn approach_nm(&self) -> f64 {
        if self.world.world().feedback {
            0.0
        } else {
            ((Z_IMAGING_M - self.z_m) as f64 * 1e9).max(0.0)
        }
    }

    /// Answers one command: the reply and how long to wait before sending it (wait flags).
    pub async fn handle(&mut self, cmd: &Command) -> Answer {
        self.advance().await;
        use Command::*;
        let none = |r: Reply| Ok((r, None));
        match cmd {
            BiasSet { v } => {
                self.pulse = None; // setting the bias ends a running pulse
                self.bias_v = *v;
                let mut w = self.world.world();
                if w.feedback {
                    w.imaging.bias_mv = *v as f64 * 1e3;
                }
                none(Reply::Empty)
            }
            BiasGet => none(Reply::F32(self.pulse.as_ref().map_or(self.bias_v, |p| p.bias_v))),
            BiasPulse {
                wait,
                width_s,
                bias_v,
                abs_rel,
                ..
            } => self.pulse(*wait, *width_s, *bias_v, *abs_rel).await,
            ZCtrlOnOffSet { on } => self.feedback(*on == 1).await,
            ZCtrlOnOffGet => none(Reply::U32(self.world.world().feedback as u32)),
            ZCtrlZPosSet { z_m } => {
                if self.world.world().feedback {
                    return Err("the Z-Controller is on: switch it off before setting Z".into());
                }
                self.z_m = *z_m;
                let a = self.approach_nm();
                self.world.world().approach_nm = a;
                none(Reply::Empty)
            }
            ZCtrlZPosGet => none(Reply::F32(self.z_m)),
            ZCtrlSetpntSet { setpoint } => {
                self.world.world().imaging.setpoint_pa = *setpoint as f64 * 1e12;
                none(Reply::Empty)
            }
            ZCtrlSetpntGet => none(Reply::F32((self.world.world().imaging.setpoint_pa * 1e-12) as f32)),
            ZCtrlWithdraw { .. } => {
                self.stop().await;
                self.withdrawn = true;
                self.z_m = Z_IMAGING_M + 100e-9;
                let mut w = self.world.world();
                w.feedback = false;
                w.approach_nm = 0.0;
                w.log.push(SimCall::Withdraw);
                none(Reply::Empty)
            }
            ZCtrlStatusGet => none(Reply::U16(if self.world.world().feedback { 2 } else { 1 })),
            FolMeXYPosSet { x_m, y_m, wait } => self.start_move((x_m * 1e9, y_m * 1e9), *wait == 1).await,
            FolMeXYPosGet { .. } => {
                let t = self.world.world().tip;
                none(Reply::Xy(t.0 * 1e-9, t.1 * 1e-9))
            }
            FolMeSpeedSet { speed_m_s, custom } => {
                if !(speed_m_s.is_finite() && *speed_m_s > 0.0) {
                    return Err(format!("invalid speed {speed_m_s} m/s"));
                }
                self.speed_m_s = if *custom == 1 { *speed_m_s } else { SCAN_SPEED_M_S };
                none(Reply::Empty)
            }
            FolMeStop => {
                self.stop().await;
                none(Reply::Empty)
            }
            ScanAction { action, up } => {
                if *action == 0 {
                    self.scan(*up == 1).await;
                }
                none(Reply::Empty)
            }
            ScanFrameSet {
                cx_m,
                cy_m,
                w_m,
                h_m,
                angle_deg,
            } => {
                if !(*w_m > 0.0 && *h_m > 0.0) {
                    return Err(format!("invalid frame size {w_m} × {h_m} m"));
                }
                let mut w = self.world.world();
                w.frame.centre_nm = (*cx_m as f64 * 1e9, *cy_m as f64 * 1e9);
                w.frame.size_nm = (*w_m as f64 * 1e9, *h_m as f64 * 1e9);
                w.frame.angle_deg = *angle_deg as f64;
                none(Reply::Empty)
            }
            ScanFrameGet => {
                let f = self.world.world().frame;
                let m = |nm: f64| (nm * 1e-9) as f32;
                none(Reply::Frame([
                    m(f.centre_nm.0),
                    m(f.centre_nm.1),
                    m(f.size_nm.0),
                    m(f.size_nm.1),
                    f.angle_deg as f32,
                ]))
            }
            ScanBufferSet { channels, pixels, lines } => {
                if !(8..=2048).contains(pixels) || !(8..=2048).contains(lines) {
                    return Err(format!("invalid buffer {pixels} × {lines} (8 … 2048)"));
                }
                self.world.world().frame.pixels = (*pixels as usize, *lines as usize);
                self.buffer = (channels.clone(), *pixels, *lines);
                none(Reply::Empty)
            }
            ScanBufferGet => none(Reply::Buffer {
                channels: self.buffer.0.clone(),
                pixels: self.buffer.1,
                lines: self.buffer.2,
            }),
            ScanWaitEndOfScan { .. } => {
                // With continuous scan on, the next frame starts the moment this one ends.
                self.restarted = self.continuous && self.scans.is_some();
                none(Reply::EndOfScan {
                    timed_out: self.scans.is_none(),
                    path: String::new(),
                })
            }
            ScanFrameDataGrab { channel, .. } => self.grab(*channel).map(|r| (r, None)),
            CurrentGet => none(Reply::F32(self.current_a())),
            SignalsValGet { index, .. } if self.rt_index_of("Current (A)") == Some(*index) => none(Reply::F32(self.current_a())),
            SignalsValGet { index, .. } if self.rt_index_of("Z (m)") == Some(*index) => none(Reply::F32(self.z_m)),
            SignalsValGet { index, .. } => Err(format!("signal index {index} is not simulated")),
            TipRecBufferSizeSet { .. } => none(Reply::Empty),
            TipRecBufferClear => {
                self.tiprec = Trace::default();
                none(Reply::Empty)
            }
            TipRecDataGet => none(self.tiprec_reply()),
            SignalsNamesGet => none(Reply::Names(self.dialect.rt_names())),
            SignalsInSlotsGet => match self.dialect.signals {
                SignalGen::Slots => {
                    let (names, indexes) = self.dialect.slots();
                    none(Reply::Slots { names, indexes })
                }
                SignalGen::Rt => Err("Signals.InSlotsGet: unknown command (removed after R10862)".into()),
            },
            UtilVersionGet => match self.dialect.signals {
                SignalGen::Slots => Err("Util.VersionGet: unknown command".into()),
                SignalGen::Rt => none(Reply::Version {
                    product: "Nanonis SPM Control Software".into(),
                    version: "Generic 5e".into(),
                    host_release: super::dialect::RT_RELEASE,
                    rt_release: super::dialect::RT_RELEASE,
                }),
            },
            UtilAcqPeriodGet => none(Reply::F32(self.dialect.acq_period_s)),
            ScanPropsGet => none(Reply::Props {
                continuous: self.continuous as u32,
                bouncy: 0,
                autosave: 2,
            }),
            ScanPropsSet { continuous, layout, .. } => {
                // Each generation takes its own revision's body (the layout grew twice).
                let want = match self.dialect.signals {
                    SignalGen::Slots => PropsLayout::R10862,
                    SignalGen::Rt => PropsLayout::R14718,
                };
                if *layout != want {
                    return Err(format!("Scan.PropsSet: the body is the {layout:?} layout, this version takes {want:?}"));
                }
                match continuous {
                    1 => self.continuous = true,
                    2 => self.continuous = false,
                    _ => {}
                }
                none(Reply::Empty)
            }
        }
    }

    /// The real-time index of a signal name.
    fn rt_index_of(&self, name: &str) -> Option<i32> {
        self.dialect.rt_names().iter().position(|n| n == name).map(|i| i as i32)
    }

    /// Brings motion and pulse up to now.
    async fn advance(&mut self) {
        if self.pulse.as_ref().is_some_and(|p| p.start.elapsed().as_secs_f64() >= p.width_s) {
            self.pulse = None;
        }
        let Some(m) = self.motion else { return };
        let dist = (m.to.0 - m.from.0).hypot(m.to.1 - m.from.1);
        let mut f = if dist > 0.0 {
            (m.start.elapsed().as_secs_f64() * m.speed_nm_s / dist).min(1.0)
        } else {
            1.0
        };
        // Within 0.02 nm the move counts as done (a controller settles; the driver calls a move
        // arrived at 0.01 nm), so a drag is complete — trace recorded — when the driver sees it arrive.
        if dist * (1.0 - f) <= 0.02 {
            f = 1.0;
        }
        let at = (m.from.0 + f * (m.to.0 - m.from.0), m.from.1 + f * (m.to.1 - m.from.1));
        self.world.world().tip = at;
        if f >= 1.0 {
            self.end_motion(at).await;
        }
    }

    /// Ends the motion at `at`, applying the drag response if it was one.
    async fn end_motion(&mut self, at: (f64, f64)) {
        let Some(m) = self.motion.take() else { return };
        if let Some((approach_nm, bias_mv)) = m.drag
            && (at.0 - m.from.0).hypot(at.1 - m.from.1) > 1e-6
        {
            let d = DragSpec {
                approach_nm,
                bias_mv,
                start_nm: m.from,
                end_nm: at,
                speed_nm_s: m.speed_nm_s,
            };
            let tr = self.sim.drag(d).await.unwrap_or_default();
            self.tiprec = tr;
            // The sim's drag restores feedback itself; the controller state says otherwise.
            let mut w = self.world.world();
            w.feedback = false;
            w.approach_nm = approach_nm;
        }
        self.world.world().tip = at;
    }

    async fn stop(&mut self) {
        let at = self.world.world().tip;
        self.end_motion(at).await;
    }

    async fn start_move(&mut self, to: (f64, f64), wait: bool) -> Answer {
        self.stop().await;
        let (from, feedback) = {
            let w = self.world.world();
            (w.tip, w.feedback)
        };
        let speed_nm_s = self.speed_m_s as f64 * 1e9;
        // A target at 1e300 m or a speed of 1e-38 m/s: refused rather than a wait no Duration holds.
        let secs = (to.0 - from.0).hypot(to.1 - from.1) / speed_nm_s;
        if secs.is_nan() || secs > MAX_MOVE_S {
            return Err(format!(
                "the move to ({:e}, {:e}) m at {speed_nm_s:e} nm/s would take {secs:e} s (at most {MAX_MOVE_S} s)",
                to.0 * 1e-9,
                to.1 * 1e-9
            ));
        }
        let drag = (!feedback && !self.withdrawn).then(|| (self.approach_nm(), self.bias_v as f64 * 1e3));
        self.motion = Some(Motion {
            from,
            to,
            start: Instant::now(),
            speed_nm_s,
            drag,
        });
        Ok((Reply::Empty, wait.then(|| crate::util::secs(secs))))
    }

    async fn feedback(&mut self, on: bool) -> Answer {
        if on {
            // A drag ends when the controller takes over; plain motion would go on.
            let m = self.motion;
            self.stop().await;
            if let Some(m) = m.filter(|m| m.drag.is_some()) {
                let from = self.world.world().tip;
                self.motion = Some(Motion {
                    from,
                    drag: None,
                    start: Instant::now(),
                    ..m
                });
            }
            self.z_m = Z_IMAGING_M;
            self.withdrawn = false;
        }
        let mut w = self.world.world();
        w.feedback = on;
        if on {
            w.approach_nm = 0.0;
        }
        w.log.push(if on { SimCall::FeedbackOn } else { SimCall::FeedbackOff });
        Ok((Reply::Empty, None))
    }

    async fn pulse(&mut self, wait: u32, width_s: f32, bias_v: f32, abs_rel: u16) -> Answer {
        if !(width_s.is_finite() && width_s > 0.0 && width_s <= 60.0) {
            return Err(format!("invalid pulse width {width_s} s"));
        }
        let v = if abs_rel == 1 { self.bias_v + bias_v } else { bias_v };
        // Two statements: a world guard held across approach_nm() would deadlock.
        let feedback = self.world.world().feedback;
        let approach = self.approach_nm();
        let spec = PulseSpec {
            approach_nm: approach,
            bias_mv: v as f64 * 1e3,
            duration_s: width_s as f64,
            i_max_pa: f64::INFINITY,
        };
        let trace = self.sim.pulse(spec).await.unwrap_or_default();
        {
            let mut w = self.world.world();
            w.feedback = feedback;
            w.approach_nm = approach;
        }
        self.pulse = Some(PulseRun {
            start: Instant::now(),
            width_s: width_s as f64,
            bias_v: v,
            trace,
        });
        Ok((Reply::Empty, (wait == 1).then(|| crate::util::secs(width_s as f64))))
    }

    fn current_a(&self) -> f32 {
        let w = self.world.world();
        if let Some(p) = &self.pulse {
            let t = p.start.elapsed().as_secs_f64();
            let k = p
                .trace
                .t_s
                .iter()
                .position(|&ts| ts as f64 >= t)
                .unwrap_or(p.trace.t_s.len().saturating_sub(1));
            let base = p.trace.current_pa.get(k).copied().unwrap_or(w.imaging.setpoint_pa as f32);
            let spike = self.spike.filter(|s| t >= s.0).map_or(1.0, |s| s.1);
            return base * spike * 1e-12;
        }
        if self.withdrawn {
            return 0.0;
        }
        let ratio = (self.bias_v as f64 * 1e3).abs() / w.imaging.bias_mv.abs().max(1.0);
        (w.imaging.setpoint_pa * (2.0 * self.approach_nm_locked(&w)).exp() * ratio.sqrt() * 1e-12) as f32
    }

    fn approach_nm_locked(&self, w: &crate::instrument::sim::World) -> f64 {
        if w.feedback {
            0.0
        } else {
            ((Z_IMAGING_M - self.z_m) as f64 * 1e9).max(0.0)
        }
    }

    async fn scan(&mut self, up: bool) {
        self.restarted = false;
        let topo = self.sim.scan(Channel::Topography).await;
        let cur = self.sim.scan(Channel::Current).await;
        if let (Ok(t), Ok(c)) = (topo, cur) {
            self.scans = Some((t, c, up));
        }
    }

    fn grab(&self, channel: u32) -> Result<Reply, String> {
        if !self.buffer.0.contains(&(channel as i32)) {
            return Err(format!("channel index {channel} is not in the scan buffer {:?}", self.buffer.0));
        }
        let (topo, cur, up) = self.scans.as_ref().ok_or("no scan data: start a scan first")?;
        let (img, scale, name) = if channel == self.dialect.z {
            (topo, 1e-9, "Z")
        } else if channel == self.dialect.current {
            (cur, 1e-12, "Current")
        } else {
            return Err(format!("channel index {channel} is not simulated"));
        };
        let (cols, rows) = img.frame.pixels;
        let lab: Vec<f32> = img.data.iter().map(|v| (*v as f64 * scale) as f32).collect();
        // Acquisition order: bottom first when scanning up, top first when down.
        let bottom_first = *up && self.dialect.grab == GrabOrder::Acquisition;
        let mut data: Vec<f32> = if bottom_first {
            lab
        } else {
            lab.chunks(cols).rev().flatten().copied().collect()
        };
        if self.restarted {
            // The next frame's first lines, the rest not yet scanned (NaN, as Nanonis fills it).
            let first = if bottom_first { 0..2 } else { rows.saturating_sub(2)..rows };
            for (r, row) in data.chunks_mut(cols.max(1)).enumerate() {
                if !first.contains(&r) {
                    row.fill(f32::NAN);
                }
            }
        }
        Ok(Reply::FrameData {
            name: name.into(),
            rows,
            cols,
            data,
            up: *up,
        })
    }

    fn tiprec_reply(&self) -> Reply {
        let n = self.tiprec.current_pa.len();
        let mut data: Vec<f32> = self.tiprec.current_pa.iter().map(|i| i * 1e-12).collect();
        data.extend(self.tiprec.z_nm.iter().take(n).map(|z| Z_IMAGING_M + z * 1e-9));
        data.resize(2 * n, Z_IMAGING_M);
        let channels = vec![self.dialect.current as i32, self.dialect.z as i32];
        match self.dialect.tiprec {
            TipRecLayout::RowsChannels => Reply::TipRec {
                channels,
                rows: 2,
                cols: n,
                data,
            },
            TipRecLayout::RowsSamples => Reply::TipRec {
                channels,
                rows: n,
                cols: 2,
                data: (0..n).flat_map(|t| [data[t], data[n + t]]).collect(),
            },
        }
    }
}

impl Backend {
    /// Whether a lateral manipulation (motion with feedback off) is in progress.
    pub fn is_dragging(&self) -> bool {
        self.motion.is_some_and(|m| m.drag.is_some())
    }
}
