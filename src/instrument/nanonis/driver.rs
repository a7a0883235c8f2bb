//! [`NanonisInstrument`]: the [`Instrument`] trait over the Nanonis TCP interface, with a main
//! connection for the work and a control connection for stop / feedback on / withdraw.

use super::client::{Connection, f32_of};
use super::commands::{Command, Reply};
use super::guard::{Safety, with_feedback_off};
use crate::config::settings::NanonisSettings;
use crate::image::{ScanFrame, ScanImage};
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
}

impl NanonisInstrument {
    /// Opens the main and control connections and reads imaging conditions and the scan frame.
    pub async fn connect(settings: &NanonisSettings, timeout: Duration) -> InstrumentResult<Self> {
        let main = Connection::open(format!("{}:{}", settings.host, settings.port), timeout).await?;
        let control = Connection::open(format!("{}:{}", settings.host, settings.control_port), timeout).await?;
        let safety = Safety {
            control: Arc::new(Mutex::new(control)),
            dirty: Arc::new(AtomicBool::new(false)),
            withdraw_timeout_ms: timeout.as_millis().min(i32::MAX as u128) as i32,
        };
        let frame = ScanFrame::square((0.0, 0.0), 10.0, 64);
        let mut me = Self {
            main,
            safety,
            settings: settings.clone(),
            imaging: Imaging::default(),
            frame,
        };
        me.imaging = me.read_imaging().await?;
        me.frame = me.read_frame().await?;
        Ok(me)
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
    let budget = Duration::from_secs_f64(dist / speed_nm_s * 1.5) + c.timeout();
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
async fn drag_body(c: &mut Connection, d: DragSpec, s: NanonisSettings, imaging_bias_v: f32) -> InstrumentResult<Trace> {
    let poll = Duration::from_millis(s.poll_ms);
    let z0 = approach(c, d.approach_nm).await?;
    c.call(&Command::BiasSet {
        v: (d.bias_mv * V_PER_MV) as f32,
    })
    .await?;
    c.call(&Command::TipRecBufferClear).await?;
    let t0 = Instant::now();
    move_and_wait(c, d.end_nm, d.speed_nm_s, poll).await?;
    let elapsed = t0.elapsed().as_secs_f64();
    let tr = match c.call(&Command::TipRecDataGet).await? {
        Reply::TipRec { channels, rows, cols, data } => tiprec_trace(&channels, rows, cols, &data, &s, elapsed),
        r => return Err(unexpected("TipRec.DataGet", &r)),
    };
    c.call(&Command::ZCtrlZPosSet { z_m: z0 }).await?;
    c.call(&Command::BiasSet { v: imaging_bias_v }).await?;
    Ok(tr)
}

/// A trace from TipRec data: one row per channel; times spread evenly over the move.
pub fn tiprec_trace(channels: &[i32], rows: usize, cols: usize, data: &[f32], s: &NanonisSettings, duration_s: f64) -> Trace {
    let row = |ch: u32| {
        channels
            .iter()
            .position(|&c| c == ch as i32)
            .filter(|&r| r < rows)
            .map(|r| &data[r * cols..(r + 1) * cols])
    };
    let mut tr = Trace::default();
    if let Some(i) = row(s.current_channel) {
        tr.current_pa = i.iter().map(|a| (*a as f64 / A_PER_PA) as f32).collect();
    }
    if let Some(z) = row(s.topo_channel) {
        let z0 = z.first().copied().unwrap_or(0.0) as f64;
        tr.z_nm = z.iter().map(|m| ((*m as f64 - z0) * s.z_to_nm) as f32).collect();
    }
    let n = tr.current_pa.len().max(tr.z_nm.len());
    tr.t_s = (0..n)
        .map(|k| (duration_s * k as f64 / n.max(2).saturating_sub(1) as f64) as f32)
        .collect();
    tr
}

/// Reorders FrameDataGrab rows into lab orientation (row 0 at the bottom).
///
/// Assumption (not verified on a controller): rows come in acquisition order, so a scan upwards
/// already starts at the bottom and a scan downwards starts at the top.
pub fn to_lab_rows(rows: usize, cols: usize, data: Vec<f32>, scan_up: bool) -> Vec<f32> {
    if scan_up {
        return data;
    }
    data.chunks(cols.max(1)).take(rows).rev().flatten().copied().collect()
}

impl Instrument for NanonisInstrument {
    fn describe(&self) -> String {
        format!("Nanonis at {} (control {})", self.main.addr(), self.settings.control_port)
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
        let channels = vec![self.settings.topo_channel as i32, self.settings.current_channel as i32];
        self.main
            .call(&Command::ScanBufferSet {
                channels,
                pixels: f.pixels.0 as i32,
                lines: f.pixels.1 as i32,
            })
            .await?;
        self.frame = f;
        Ok(())
    }

    async fn scan(&mut self, channel: Channel) -> InstrumentResult<ScanImage> {
        self.main.call(&Command::ScanAction { action: 0, up: 1 }).await?;
        let budget = self.main.timeout() * 20;
        let ms = budget.as_millis().min(i32::MAX as u128) as i32;
        if let Reply::EndOfScan { timed_out: true, .. } = self.main.call_within(&Command::ScanWaitEndOfScan { timeout_ms: ms }, budget * 2).await? {
            let _ = self.main.call(&Command::ScanAction { action: 1, up: 1 }).await;
            return Err(InstrumentError::Timeout {
                command: "Scan.WaitEndOfScan".into(),
                ms: ms as u64,
            });
        }
        let index = match channel {
            Channel::Topography => self.settings.topo_channel,
            Channel::Current => self.settings.current_channel,
        };
        let (name, rows, cols, data, up) = match self.main.call(&Command::ScanFrameDataGrab { channel: index, forward: 1 }).await? {
            Reply::FrameData { name, rows, cols, data, up } => (name, rows, cols, data, up),
            r => return Err(unexpected("Scan.FrameDataGrab", &r)),
        };
        let (scale, unit) = match channel {
            Channel::Topography => (self.settings.z_to_nm, "nm"),
            Channel::Current => (1.0 / A_PER_PA, "pA"),
        };
        let data = to_lab_rows(rows, cols, data, up).into_iter().map(|v| (v as f64 * scale) as f32).collect();
        // Nanonis may coerce the pixel count (multiples of 16): trust the data's size.
        let frame = ScanFrame {
            pixels: (cols, rows),
            ..self.frame
        };
        Ok(ScanImage {
            frame,
            channel: name,
            unit: unit.into(),
            data,
        })
    }

    async fn imaging(&mut self) -> InstrumentResult<Imaging> {
        self.imaging = self.read_imaging().await?;
        Ok(self.imaging)
    }

    async fn set_imaging(&mut self, im: Imaging) -> InstrumentResult<()> {
        self.main
            .call(&Command::BiasSet {
                v: (im.bias_mv * V_PER_MV) as f32,
            })
            .await?;
        self.main
            .call(&Command::ZCtrlSetpntSet {
                setpoint: (im.setpoint_pa * A_PER_PA) as f32,
            })
            .await?;
        self.imaging = im;
        Ok(())
    }

    async fn move_tip(&mut self, to_nm: (f64, f64), speed_nm_s: f64) -> InstrumentResult<()> {
        let poll = self.poll();
        move_and_wait(&mut self.main, to_nm, speed_nm_s, poll).await
    }

    async fn tip_position(&mut self) -> InstrumentResult<(f64, f64)> {
        match self.main.call(&Command::FolMeXYPosGet { wait: 0 }).await? {
            Reply::Xy(x, y) => Ok((x / M_PER_NM, y / M_PER_NM)),
            r => Err(unexpected("FolMe.XYPosGet", &r)),
        }
    }

    async fn pulse(&mut self, p: PulseSpec) -> InstrumentResult<Trace> {
        self.repair().await?;
        let (bias_v, poll) = ((self.imaging.bias_mv * V_PER_MV) as f32, self.poll());
        with_feedback_off(&mut self.main, &self.safety, bias_v, move |c| Box::pin(watched_pulse(c, p, bias_v, poll))).await
    }

    async fn drag(&mut self, d: DragSpec) -> InstrumentResult<Trace> {
        self.repair().await?;
        let poll = self.poll();
        move_and_wait(&mut self.main, d.start_nm, self.settings.move_speed_nm_s, poll).await?;
        let (bias_v, s) = ((self.imaging.bias_mv * V_PER_MV) as f32, self.settings.clone());
        with_feedback_off(&mut self.main, &self.safety, bias_v, move |c| Box::pin(drag_body(c, d, s, bias_v))).await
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
        self.safety.control.lock().await.call(&Command::ZCtrlSetpntSet { setpoint: sp }).await?;
        Ok(())
    }
}
