//! [`NanonisInstrument`]: the [`Instrument`] trait over the Nanonis TCP interface, with a main
//! connection for the work and a control connection for stop / feedback on / withdraw.

use super::client::{Connection, f32_of};
use super::commands::Command;
use super::guard::{Safety, ramp_bias, ramp_setpoint, with_feedback_off};
use super::replies::Reply;
use super::scanning;
use super::signals::Signals;
use crate::config::settings::NanonisSettings;
use crate::image::{ScanFrame, ScanImage};
use crate::instrument::ramp::Ramp;
use crate::instrument::{Capabilities, Channel, DragSpec, Imaging, Instrument, InstrumentError, InstrumentResult, PulseSpec, Trace};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};
use tokio::sync::Mutex;

const M_PER_NM: f64 = 1e-9;
const A_PER_PA: f64 = 1e-12;
const V_PER_MV: f64 = 1e-3;
/// Arrival tolerance of a FolMe move, nm.
const ARRIVED_NM: f64 = 0.01;

/// A Nanonis V5 controller driven over TCP.
#[derive(Debug)]
pub struct NanonisInstrument {
    main: Connection,
    safety: Safety,
    settings: NanonisSettings,
    imaging: Imaging,
    frame: ScanFrame,
    /// Z and current in the controller's index space (resolved by name at connect).
    signals: Signals,
    /// The TCP receiver's acquisition period, s (None: the controller did not say).
    acq_period_s: Option<f64>,
    /// What was found, or done, about continuous scan.
    continuous: scanning::Continuous,
}

impl NanonisInstrument {
    /// Opens the connections, reads what a session needs ([`Self::open`]) and prepares scanning
    /// (continuous scan off): ready for a session.
    pub async fn connect(settings: &NanonisSettings, timeout: Duration) -> InstrumentResult<Self> {
        let mut me = Self::open(settings, timeout).await?;
        me.continuous = scanning::continuous_off(&mut me.main, &me.settings, me.signals.version.as_ref(), me.continuous).await?;
        Ok(me)
    }

    /// Opens the main and control connections and reads, without changing anything, the version,
    /// the signal index space with Z and the current, the acquisition period, the imaging
    /// conditions, the scan frame and the continuous-scan setting (what `mamstm preflight` shows).
    pub async fn open(settings: &NanonisSettings, timeout: Duration) -> InstrumentResult<Self> {
        let mut main = Connection::open(format!("{}:{}", settings.host, settings.port), timeout).await?;
        let mut control = Connection::open(format!("{}:{}", settings.host, settings.control_port), timeout).await?;
        let lenient = settings.status0_description == crate::config::settings::Status0Description::Ignore;
        main.set_lenient_description(lenient);
        control.set_lenient_description(lenient);
        let signals = super::signals::resolve(&mut main, settings).await?;
        let acq_period_s = match main.call(&Command::UtilAcqPeriodGet).await {
            Ok(Reply::F32(t)) if t.is_finite() && t > 0.0 && t < 10.0 => Some(t as f64),
            Ok(_) | Err(InstrumentError::Refused { .. }) => None,
            Err(e) => return Err(e),
        };
        let continuous = scanning::continuous_now(&mut main).await?;
        let safety = Safety {
            control: Arc::new(Mutex::new(control)),
            dirty: Arc::new(AtomicBool::new(false)),
            withdraw_timeout_ms: timeout.as_millis().min(i32::MAX as u128) as i32,
            ramp: Ramp::of(&crate::config::envelope::SafetySettings::default()),
        };
        let frame = ScanFrame::square((0.0, 0.0), 10.0, 64);
        let mut me = Self {
            main,
            safety,
            settings: settings.clone(),
            imaging: Imaging::default(),
            frame,
            signals,
            acq_period_s,
            continuous,
        };
        me.imaging = me.read_imaging().await?;
        me.frame = me.read_frame().await?;
        Ok(me)
    }

    /// Z and the current as resolved at connect.
    pub fn signals(&self) -> &Signals {
        &self.signals
    }

    /// The acquisition period the controller reported, s.
    pub fn acq_period_s(&self) -> Option<f64> {
        self.acq_period_s
    }

    /// What was found ([`Self::open`]) or done ([`Self::connect`]) about continuous scan.
    pub fn continuous(&self) -> scanning::Continuous {
        self.continuous
    }

    /// The frame read at connect (or set last).
    pub fn frame(&self) -> ScanFrame {
        self.frame
    }

    /// The main connection, for read-only queries (preflight).
    pub fn connection(&mut self) -> &mut Connection {
        &mut self.main
    }

    /// Whether a feedback restore is outstanding (a manipulation was cancelled and not yet repaired).
    pub fn restore_pending(&self) -> bool {
        self.safety.is_dirty()
    }

    async fn read_imaging(&mut self) -> InstrumentResult<Imaging> {
        let bias = f32_of("Bias.Get", self.main.call(&Command::BiasGet).await?)?;
        let sp = f32_of("ZCtrl.SetpntGet", self.main.call(&Command::ZCtrlSetpntGet).await?)?;
        Ok(Imaging {
            bias_mv: bias as f64 / V_PER_MV,
            setpoint_pa: sp as f64 / A_PER_PA,
        })
    }

    async fn read_frame(&mut self) -> InstrumentResult<ScanFrame> {
        let f = match self.main.call(&Command::ScanFrameGet).await? {
            Reply::Frame(f) => f,
            r => return Err(unexpected("Scan.FrameGet", &r)),
        };
        let (px, lines) = match self.main.call(&Command::ScanBufferGet).await? {
            Reply::Buffer { pixels, lines, .. } => (pixels.max(1) as usize, lines.max(1) as usize),
            r => return Err(unexpected("Scan.BufferGet", &r)),
        };
        let nm = |m: f32| m as f64 / M_PER_NM;
        Ok(ScanFrame {
            centre_nm: (nm(f[0]), nm(f[1])),
            size_nm: (nm(f[2]), nm(f[3])),
            pixels: (px, lines),
            angle_deg: f[4] as f64,
        })
    }

    /// Repairs a restore left by a cancelled manipulation before starting a new one.
    async fn repair(&mut self) -> InstrumentResult<()> {
        if self.safety.is_dirty() {
            self.safety.restore((self.imaging.bias_mv * V_PER_MV) as f32).await?;
        }
        Ok(())
    }

    fn poll(&self) -> Duration {
        Duration::from_millis(self.settings.poll_ms)
    }

    /// The I_max watch's interval: Current.Get returns the value published once per acquisition
    /// period, so reading faster than that reads the same value again.
    fn watch_interval(&self) -> Duration {
        let tap = crate::util::secs(self.acq_period_s.unwrap_or(0.0));
        self.poll().max(tap)
    }
}

fn unexpected(cmd: &str, r: &Reply) -> InstrumentError {
    InstrumentError::ConnectionLost {
        command: cmd.into(),
        detail: format!("unexpected reply {r:?}"),
    }
}

/// Moves without waiting and polls the position, so a cancellation never waits for the move.
async fn move_and_wait(c: &mut Connection, to_nm: (f64, f64), speed_nm_s: f64, poll: Duration) -> InstrumentResult<()> {
    let start = match c.call(&Command::FolMeXYPosGet { wait: 0 }).await? {
        Reply::Xy(x, y) => (x / M_PER_NM, y / M_PER_NM),
        r => return Err(unexpected("FolMe.XYPosGet", &r)),
    };
    c.call(&Command::FolMeSpeedSet {
        speed_m_s: (speed_nm_s * M_PER_NM) as f32,
        custom: 1,
    })
    .await?;
    c.call(&Command::FolMeXYPosSet {
        x_m: to_nm.0 * M_PER_NM,
        y_m: to_nm.1 * M_PER_NM,
        wait: 0,
    })
    .await?;
    let dist = (to_nm.0 - start.0).hypot(to_nm.1 - start.1);
    let budget = crate::util::secs(dist / speed_nm_s * 1.5) + c.timeout();
    let t0 = Instant::now();
    loop {
        if let Reply::Xy(x, y) = c.call(&Command::FolMeXYPosGet { wait: 0 }).await?
            && (x / M_PER_NM - to_nm.0).hypot(y / M_PER_NM - to_nm.1) <= ARRIVED_NM
        {
            return Ok(());
        }
        if t0.elapsed() > budget {
            return Err(InstrumentError::Timeout {
                command: "FolMe.XYPosSet".into(),
                ms: budget.as_millis() as u64,
            });
        }
        tokio::time::sleep(poll).await;
    }
}

/// Approaches by `approach_nm` below the current (imaging) height; returns that height, m.
async fn approach(c: &mut Connection, approach_nm: f64) -> InstrumentResult<f32> {
    let z0 = f32_of("ZCtrl.ZPosGet", c.call(&Command::ZCtrlZPosGet).await?)?;
    c.call(&Command::ZCtrlZPosSet {
        z_m: z0 - (approach_nm * M_PER_NM) as f32,
    })
    .await?;
    Ok(z0)
}

/// Runs a bias pulse without waiting and ends it early (bias restored) once |I| > I_max.
async fn watched_pulse(c: &mut Connection, p: PulseSpec, imaging_bias_v: f32, poll: Duration) -> InstrumentResult<Trace> {
    let z0 = approach(c, p.approach_nm).await?;
    c.call(&Command::BiasPulse {
        wait: 0,
        width_s: p.duration_s as f32,
        bias_v: (p.bias_mv * V_PER_MV) as f32,
        z_hold: 0,
        abs_rel: 2,
    })
    .await?;
    let t0 = Instant::now();
    let mut tr = Trace::default();
    while t0.elapsed().as_secs_f64() < p.duration_s {
        let i_pa = f32_of("Current.Get", c.call(&Command::CurrentGet).await?)? as f64 / A_PER_PA;
        tr.t_s.push(t0.elapsed().as_secs_f32());
        tr.current_pa.push(i_pa as f32);
        tr.z_nm.push(-p.approach_nm as f32);
        if i_pa.abs() > p.i_max_pa {
            // Bias.Pulse has no threshold: setting the bias back ends the pulse.
            c.call(&Command::BiasSet { v: imaging_bias_v }).await?;
            tr.stopped_early = true;
            break;
        }
        tokio::time::sleep(poll).await;
    }
    c.call(&Command::ZCtrlZPosSet { z_m: z0 }).await?;
    Ok(tr)
}

/// The drag with feedback off: approach, bias, slow FolMe move, the TipRec trace, retract.
async fn drag_body(c: &mut Connection, d: DragSpec, s: NanonisSettings, sig: Signals, ramp: Ramp, imaging_bias_v: f32) -> InstrumentResult<Trace> {
    let poll = Duration::from_millis(s.poll_ms);
    let z0 = approach(c, d.approach_nm).await?;
    ramp_bias(c, ramp, (d.bias_mv * V_PER_MV) as f32).await?;
    c.call(&Command::TipRecBufferClear).await?;
    let t0 = Instant::now();
    move_and_wait(c, d.end_nm, d.speed_nm_s, poll).await?;
    let elapsed = t0.elapsed().as_secs_f64();
    let tr = match c.call(&Command::TipRecDataGet).await? {
        Reply::TipRec { channels, rows, cols, data } => tiprec_trace(&channels, rows, cols, &data, &s, &sig, elapsed)?,
        r => return Err(unexpected("TipRec.DataGet", &r)),
    };
    c.call(&Command::ZCtrlZPosSet { z_m: z0 }).await?;
    ramp_bias(c, ramp, imaging_bias_v).await?;
    Ok(tr)
}

/// A trace from TipRec data; times spread evenly over the move (TipRec has no time column).
///
/// Orientation (`tiprec_rows`, docs/nanonis.md): public clients read the array both as rows =
/// channels and as rows = samples; `auto` takes the axis whose length is the channel count
/// (rows = channels when both are).
pub fn tiprec_trace(
    channels: &[i32],
    rows: usize,
    cols: usize,
    data: &[f32],
    s: &NanonisSettings,
    sig: &Signals,
    duration_s: f64,
) -> InstrumentResult<Trace> {
    use crate::config::settings::TipRecRows;
    let n = channels.len();
    let by_rows = match s.tiprec_rows {
        TipRecRows::Channels => true,
        TipRecRows::Samples => false,
        TipRecRows::Auto if rows == n => true,
        TipRecRows::Auto if cols == n => false,
        TipRecRows::Auto => {
            return Err(InstrumentError::ConnectionLost {
                command: "TipRec.DataGet".into(),
                detail: format!("{rows} × {cols} array for {n} channels: neither axis is the channel count"),
            });
        }
    };
    let (lanes, samples) = if by_rows { (rows, cols) } else { (cols, rows) };
    let series = |ch: u32| -> Option<Vec<f32>> {
        let k = channels.iter().position(|&c| c == ch as i32).filter(|&k| k < lanes)?;
        Some(
            (0..samples)
                .map(|t| if by_rows { data[k * cols + t] } else { data[t * cols + k] })
                .collect(),
        )
    };
    let mut tr = Trace::default();
    if let Some(i) = series(sig.current) {
        tr.current_pa = i.iter().map(|a| (*a as f64 / A_PER_PA) as f32).collect();
    }
    if let Some(z) = series(sig.z) {
        let z0 = z.first().copied().unwrap_or(0.0) as f64;
        tr.z_nm = z.iter().map(|m| ((*m as f64 - z0) * s.z_to_nm) as f32).collect();
    }
    let n = tr.current_pa.len().max(tr.z_nm.len());
    tr.t_s = (0..n)
        .map(|k| (duration_s * k as f64 / n.max(2).saturating_sub(1) as f64) as f32)
        .collect();
    Ok(tr)
}

impl Instrument for NanonisInstrument {
    fn describe(&self) -> String {
        format!("Nanonis at {} (control {})", self.main.addr(), self.settings.control_port)
    }

    fn controller_frame(&self) -> Option<ScanFrame> {
        Some(self.frame)
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities {
            pulse_current_limit: true,
            current_channel: true,
        }
    }

    async fn set_frame(&mut self, f: ScanFrame) -> InstrumentResult<()> {
        let m = |nm: f64| (nm * M_PER_NM) as f32;
        let cmd = Command::ScanFrameSet {
            cx_m: m(f.centre_nm.0),
            cy_m: m(f.centre_nm.1),
            w_m: m(f.size_nm.0),
            h_m: m(f.size_nm.1),
            angle_deg: f.angle_deg as f32,
        };
        self.main.call(&cmd).await?;
        let channels = vec![self.signals.z as i32, self.signals.current as i32];
        scanning::set_buffer(&mut self.main, channels, f.pixels).await?;
        self.frame = f;
        Ok(())
    }

    async fn scan(&mut self, channel: Channel) -> InstrumentResult<ScanImage> {
        let index = match channel {
            Channel::Topography => self.signals.z,
            Channel::Current => self.signals.current,
        };
        let g = scanning::scan_and_grab(&mut self.main, &self.settings, index).await?;
        let (scale, unit) = match channel {
            Channel::Topography => (self.settings.z_to_nm, "nm"),
            Channel::Current => (1.0 / A_PER_PA, "pA"),
        };
        let data = g.data.into_iter().map(|v| (v as f64 * scale) as f32).collect();
        // Nanonis may coerce the pixel count (multiples of 16): trust the data's size.
        let frame = ScanFrame {
            pixels: (g.cols, g.rows),
            ..self.frame
        };
        Ok(ScanImage {
            frame,
            channel: g.name,
            unit: unit.into(),
            data,
        })
    }

    async fn imaging(&mut self) -> InstrumentResult<Imaging> {
        self.imaging = self.read_imaging().await?;
        Ok(self.imaging)
    }

    async fn set_imaging(&mut self, im: Imaging) -> InstrumentResult<()> {
        let ramp = self.safety.ramp;
        ramp_bias(&mut self.main, ramp, (im.bias_mv * V_PER_MV) as f32).await?;
        ramp_setpoint(&mut self.main, ramp, (im.setpoint_pa * A_PER_PA) as f32).await?;
        self.imaging = im;
        Ok(())
    }

    fn set_ramp(&mut self, ramp: Ramp) {
        self.safety.ramp = ramp;
    }

    async fn move_tip(&mut self, to_nm: (f64, f64), speed_nm_s: f64) -> InstrumentResult<()> {
        let poll = self.poll();
        move_and_wait(&mut self.main, to_nm, speed_nm_s, poll).await
    }

    async fn tip_position(&mut self) -> InstrumentResult<(f64, f64)> {
        // The newest published position (wait = 1: up to two acquisition periods).
        let t = self.main.timeout() + crate::util::secs(2.0 * self.acq_period_s.unwrap_or(0.0));
        match self.main.call_within(&Command::FolMeXYPosGet { wait: 1 }, t).await? {
            Reply::Xy(x, y) => Ok((x / M_PER_NM, y / M_PER_NM)),
            r => Err(unexpected("FolMe.XYPosGet", &r)),
        }
    }

    async fn pulse(&mut self, p: PulseSpec) -> InstrumentResult<Trace> {
        self.repair().await?;
        let (bias_v, poll) = ((self.imaging.bias_mv * V_PER_MV) as f32, self.watch_interval());
        with_feedback_off(&mut self.main, &self.safety, bias_v, move |c| Box::pin(watched_pulse(c, p, bias_v, poll))).await
    }

    async fn drag(&mut self, d: DragSpec) -> InstrumentResult<Trace> {
        self.repair().await?;
        let poll = self.poll();
        move_and_wait(&mut self.main, d.start_nm, self.settings.move_speed_nm_s, poll).await?;
        let (bias_v, s) = ((self.imaging.bias_mv * V_PER_MV) as f32, self.settings.clone());
        let (sig, ramp) = (self.signals.clone(), self.safety.ramp);
        with_feedback_off(&mut self.main, &self.safety, bias_v, move |c| {
            Box::pin(drag_body(c, d, s, sig, ramp, bias_v))
        })
        .await
    }

    async fn withdraw(&mut self) -> InstrumentResult<()> {
        let ms = self.safety.withdraw_timeout_ms;
        let mut c = self.safety.control.lock().await;
        let t = c.timeout() + Duration::from_millis(ms.max(0) as u64);
        c.call_within(&Command::ZCtrlWithdraw { wait: 1, timeout_ms: ms }, t).await.map(|_| ())
    }

    async fn safe_state(&mut self) -> InstrumentResult<()> {
        // Waits for any restore spawned by a dropped manipulation (same lock), then restores again:
        // idempotent, and it also covers the setpoint.
        self.safety.restore((self.imaging.bias_mv * V_PER_MV) as f32).await?;
        let sp = (self.imaging.setpoint_pa * A_PER_PA) as f32;
        let ramp = self.safety.ramp;
        ramp_setpoint(&mut *self.safety.control.lock().await, ramp, sp).await
    }
}
