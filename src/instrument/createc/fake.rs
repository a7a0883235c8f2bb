//! A stateful fake STMAFM on top of the simulator, so that whole sessions run through the
//! CreaTec driver on any OS. It answers both API generations with its own arithmetic (not the
//! driver's `units`), as STMAFM is described by the public clients: its own X, Y axes with Y
//! growing down through the image (the lab's y is −Y), frame offset = x centre and top edge of
//! the first scan line, which is the top one, the frame turned about it, image pixels counted
//! from the left and from the first line, piezo volts for `setxyoffvolt`, `OffsetX`/`OffsetY`
//! DAC values negated, legacy setpoints in pA at preamp gain 10^9, `getparam` answering strings,
//! `SLIDER.ZLIMIT.ON` holding the tip back. [`FakeOptions`] pick the shape of `DATA.SCAN`, the
//! status sequence of a scan and a `.dat` file per scan. Unknown names are refused like a COM
//! `DISP_E_UNKNOWNNAME`.

use super::fake_dat::{self, DAC_STEP_V, GAIN, PIEZO_XY, PIEZO_Z};
use super::transport::{Transport, Value};
use crate::image::{ScanFrame, ScanImage};
use crate::instrument::sim::{SimHandle, SimInstrument};
use crate::instrument::{Channel, DragSpec, Imaging, Instrument, InstrumentError, InstrumentResult, PulseSpec, Trace};
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

/// The `STMAFM.SCANSTATUS` values a scan reports, one per poll.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StatusScript {
    /// 0 at idle; 2, 2 after START, then 0.
    #[default]
    Plain,
    /// 1 at idle (as on a real rig at connect); 1, 1, 2, 2 after START, then 1 again.
    Transitional,
    /// START is accepted but never scans: the status stays 0.
    NeverStarts,
}

/// How the fake answers where real STMAFMs may differ.
#[derive(Debug, Clone, Default)]
pub struct FakeOptions {
    /// `DATA.SCAN` / `scandata` as a flat array of Num.X · Num.Y values (ScanFlow), not 2-D.
    pub flat_scan_data: bool,
    /// The status sequence of a scan.
    pub status: StatusScript,
    /// Write a `.dat` file of every scan into this directory (`fake0001.dat`, …).
    pub dat_dir: Option<PathBuf>,
}

/// What a test can inspect while the fake is inside a session.
#[derive(Debug, Clone)]
pub struct FakeHandle {
    /// The simulated world.
    pub world: SimHandle,
    calls: Arc<Mutex<Vec<String>>>,
    dats: Arc<Mutex<Vec<PathBuf>>>,
    zlimit: Arc<Mutex<bool>>,
}

impl FakeHandle {
    /// The `.dat` files written so far (with [`FakeOptions::dat_dir`]).
    pub fn dat_files(&self) -> Vec<PathBuf> {
        self.dats.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }

    /// Whether the Z limit holds the tip retracted (`SLIDER.ZLIMIT.ON` = ON).
    pub fn zlimit_on(&self) -> bool {
        *self.zlimit.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Names of every call so far (`setp TIP-FORM.CMD.START`, `latmanip`, …).
    pub fn calls(&self) -> Vec<String> {
        self.calls.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }
}

#[derive(Debug, Clone, Copy)]
struct Latman {
    bias_v: f64,
    setpoint_a: f64,
    speed_nm_s: f64,
}

#[derive(Debug, Clone, Copy)]
struct TipForm {
    volt_v: f64,
    z_nm: f64,
    length_s: f64,
    z_offset_nm: f64,
}

/// The fake STMAFM remote object.
#[derive(Debug)]
pub struct FakeStmafm {
    sim: SimInstrument,
    handle: FakeHandle,
    kappa_per_nm: f64,
    preamp: i32,
    /// STMAFM's X, Y of the offset point, nm (Y grows downwards).
    offset_nm: (f64, f64),
    pixel_nm: (f64, f64),
    num: (usize, usize),
    rotation_deg: f64,
    opts: FakeOptions,
    statuses: VecDeque<i32>,
    zlimit_retract_nm: f64,
    images: Option<(ScanImage, ScanImage)>,
    latman: Latman,
    tipform: TipForm,
    trace: Trace,
}

fn bad(detail: impl Into<String>) -> InstrumentError {
    InstrumentError::Refused {
        command: "fake STMAFM".into(),
        detail: detail.into(),
    }
}

fn num(v: &Value) -> InstrumentResult<f64> {
    v.as_f64().filter(|x| x.is_finite()).ok_or_else(|| bad(format!("not a number: {v}")))
}

fn arg(args: &[Value], i: usize) -> InstrumentResult<f64> {
    args.get(i).ok_or_else(|| bad(format!("argument {i} missing"))).and_then(num)
}

/// The elements of an (x, y) tuple argument.
fn pair(v: &Value) -> InstrumentResult<(f64, f64)> {
    match v {
        Value::List(xs) if xs.len() == 2 => Ok((num(&xs[0])?, num(&xs[1])?)),
        other => Err(bad(format!("expected an (x, y) tuple, got {other}"))),
    }
}

impl FakeStmafm {
    /// A fake STMAFM over a simulated instrument; `kappa_per_nm` turns drag setpoints into approaches.
    pub fn new(sim: SimInstrument, kappa_per_nm: f64) -> Self {
        Self::with_options(sim, kappa_per_nm, FakeOptions::default())
    }

    /// A fake STMAFM answering as `opts` says.
    pub fn with_options(mut sim: SimInstrument, kappa_per_nm: f64, opts: FakeOptions) -> Self {
        sim.set_time_scale(0.0);
        let world = sim.handle();
        let f = world.world().frame;
        let handle = FakeHandle {
            world,
            calls: Arc::default(),
            dats: Arc::default(),
            zlimit: Arc::default(),
        };
        let mut me = Self {
            sim,
            handle,
            kappa_per_nm,
            preamp: 9,
            offset_nm: (0.0, 0.0),
            pixel_nm: f.pixel_nm(),
            num: f.pixels,
            rotation_deg: 0.0,
            opts,
            statuses: VecDeque::new(),
            zlimit_retract_nm: 0.0,
            images: None,
            latman: Latman {
                bias_v: 0.01,
                setpoint_a: 1e-9,
                speed_nm_s: 1.0,
            },
            tipform: TipForm {
                volt_v: 3.0,
                z_nm: 0.0,
                length_s: 0.1,
                z_offset_nm: 0.0,
            },
            trace: Trace::default(),
        };
        let top = f.to_lab(f.size_nm.0 / 2.0, f.size_nm.1);
        me.offset_nm = (top.0, -top.1);
        me
    }

    /// A handle for inspection.
    pub fn handle(&self) -> FakeHandle {
        self.handle.clone()
    }

    fn imaging(&self) -> Imaging {
        self.handle.world.world().imaging
    }

    fn set_imaging(&self, f: impl FnOnce(&mut Imaging)) {
        f(&mut self.handle.world.world().imaging);
    }

    fn zlimit_on(&self) -> bool {
        *self.handle.zlimit.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The frame STMAFM scans, in lab nm (y = −Y): the image hangs below the offset point in
    /// STMAFM's axes, turned about it (py-createc's map: centre = offset + (sin, cos) · height / 2).
    fn frame(&self) -> ScanFrame {
        let (w, h) = (self.pixel_nm.0 * self.num.0 as f64, self.pixel_nm.1 * self.num.1 as f64);
        let (s, c) = self.rotation_deg.to_radians().sin_cos();
        let (cx, cy) = (self.offset_nm.0 + s * h / 2.0, self.offset_nm.1 + c * h / 2.0);
        ScanFrame {
            centre_nm: (cx, -cy),
            size_nm: (w, h),
            pixels: self.num,
            angle_deg: self.rotation_deg,
        }
    }

    /// Lab nm of the centre of image pixel (x from the left, y from the first, top, line).
    fn pixel_lab(&self, x: f64, y: f64) -> (f64, f64) {
        let (u, v) = (
            (x + 0.5) * self.pixel_nm.0 - self.pixel_nm.0 * self.num.0 as f64 / 2.0,
            (y + 0.5) * self.pixel_nm.1,
        );
        // STMAFM's axes: along a line (c, −s), down the lines (s, c); the lab's y is −Y.
        let (s, c) = self.rotation_deg.to_radians().sin_cos();
        (self.offset_nm.0 + c * u + s * v, -(self.offset_nm.1 - s * u + c * v))
    }

    fn check_pixel(&self, x: f64, y: f64) -> InstrumentResult<()> {
        let inside = |v: f64, n: usize| v.fract() == 0.0 && v >= 0.0 && v < n as f64;
        if inside(x, self.num.0) && inside(y, self.num.1) {
            Ok(())
        } else {
            Err(bad(format!("pixel ({x}, {y}) is outside the {}×{} image", self.num.0, self.num.1)))
        }
    }

    /// A parameter's value; legacy keys answer strings, as `getparam` does.
    fn get(&self, key: &str) -> InstrumentResult<Value> {
        let im = self.imaging();
        let f = Value::Float;
        let lg = |x: f64| Value::Str(format!("{x}"));
        let dac = |nm: f64| -nm * 10.0 / (GAIN * DAC_STEP_V * PIEZO_XY);
        Ok(match key.to_ascii_lowercase().as_str() {
            "stmafm.scanstatus" => Value::Int(self.statuses.front().copied().unwrap_or(self.idle_status())),
            "slider.zlimit.on" => Value::Str(if self.zlimit_on() { "ON" } else { "OFF" }.into()),
            "slider.zlimit.retract.nm" => f(self.zlimit_retract_nm),
            "scan.biasvoltage.volt" => f(im.bias_mv * 1e-3),
            "biasvolt.[mv]" => lg(im.bias_mv),
            "scan.setpoint.ampere" => f(im.setpoint_pa * 1e-12),
            "fblogiset" => lg(im.setpoint_pa * 10f64.powi(self.preamp - 9)),
            "scan.preampgain.exponent" => Value::Int(self.preamp),
            "gainpre 10^" | "latmangain" => lg(self.preamp as f64),
            "dsp.chk.fbon" => Value::Str(if self.handle.world.world().feedback { "ON" } else { "OFF" }.into()),
            "scan.imagesize.nm.x" => f(self.pixel_nm.0 * self.num.0 as f64),
            "scan.imagesize.nm.y" => f(self.pixel_nm.1 * self.num.1 as f64),
            "delta x [dac]" => lg((self.pixel_nm.0 * 10.0 / (GAIN * DAC_STEP_V * PIEZO_XY)).round()),
            "delta y [dac]" => lg((self.pixel_nm.1 * 10.0 / (GAIN * DAC_STEP_V * PIEZO_XY)).round()),
            "scan.num.x" => Value::Int(self.num.0 as i32),
            "scan.num.y" => Value::Int(self.num.1 as i32),
            "num.x" => lg(self.num.0 as f64),
            "num.y" => lg(self.num.1 as f64),
            "scan.rotation.deg" => f(self.rotation_deg),
            "rotation" => lg(self.rotation_deg),
            "scan.offset.x.nm" => f(self.offset_nm.0),
            "scan.offset.y.nm" => f(self.offset_nm.1),
            "offsetx" => lg(dac(self.offset_nm.0)),
            "offsety" => lg(dac(self.offset_nm.1)),
            "xpiezoconst" | "ypiezoconst" => lg(PIEZO_XY),
            "zpiezoconst" => lg(PIEZO_Z),
            "gainx" | "gainy" => lg(GAIN),
            other => return Err(bad(format!("unknown parameter {other:?}"))),
        })
    }

    fn set(&mut self, key: &str, v: &Value) -> InstrumentResult<()> {
        let x = || num(v);
        let px_of_dac = |d: f64| d * GAIN * DAC_STEP_V * PIEZO_XY / 10.0;
        match key.to_ascii_lowercase().as_str() {
            "scan.biasvoltage.volt" => {
                let mv = x()? * 1e3;
                self.set_imaging(|i| i.bias_mv = mv)
            }
            "biasvolt.[mv]" => {
                let mv = x()?;
                self.set_imaging(|i| i.bias_mv = mv)
            }
            "scan.setpoint.ampere" => {
                let pa = x()? * 1e12;
                self.set_imaging(|i| i.setpoint_pa = pa)
            }
            "fblogiset" => {
                let pa = x()? * 10f64.powi(9 - self.preamp);
                self.set_imaging(|i| i.setpoint_pa = pa)
            }
            "dsp.chk.fbon" => self.handle.world.world().feedback = v.as_text().as_deref() == Some("ON"),
            "scan.imagesize.nm.x" => self.pixel_nm.0 = x()? / self.num.0 as f64,
            "scan.imagesize.nm.y" => self.pixel_nm.1 = x()? / self.num.1 as f64,
            "delta x [dac]" => self.pixel_nm.0 = px_of_dac(x()?.round().max(1.0)),
            "delta y [dac]" => self.pixel_nm.1 = px_of_dac(x()?.round().max(1.0)),
            "scan.num.x" | "num.x" => self.num.0 = x()?.clamp(8.0, 4096.0) as usize,
            "scan.num.y" | "num.y" => self.num.1 = x()?.clamp(8.0, 4096.0) as usize,
            "scan.rotation.deg" | "rotation" => self.rotation_deg = x()?,
            "latman.biasvoltage.volt" => self.latman.bias_v = x()?,
            "latmanvolt" => self.latman.bias_v = x()? * 1e-3,
            "latman.setpoint.ampere" => self.latman.setpoint_a = x()?,
            "latmanlgi" => self.latman.setpoint_a = x()? * 10f64.powi(9 - self.preamp) * 1e-12,
            "latman.latspeed.nm/sec" => self.latman.speed_nm_s = x()?,
            "latman.chk.fb" => {}
            "tip-form.voltage.volt" => self.tipform.volt_v = x()?,
            "tipform_volt" => self.tipform.volt_v = x()? * 1e-3,
            "tip-form.z_approach.nm" => self.tipform.z_nm = x()?,
            "tipform_z" => self.tipform.z_nm = x()? * 1e-3 * PIEZO_Z / 10.0,
            "tip-form.pulselength.sec" => self.tipform.length_s = x()?,
            "tip-form.z_offset.nm" | "tipform_zoffset" => self.tipform.z_offset_nm = x()?,
            "tip-form.latspeed.nm/sec" => {}
            "slider.zlimit.retract.nm" => self.zlimit_retract_nm = x()?,
            // "OFF" releases it, as MacroQueue does after its bracketed moves; mamstm never sends it.
            "slider.zlimit.on" => *self.handle.zlimit.lock().unwrap_or_else(|p| p.into_inner()) = v.as_text().as_deref() == Some("ON"),
            other => return Err(bad(format!("unknown parameter {other:?}"))),
        }
        Ok(())
    }

    fn idle_status(&self) -> i32 {
        match self.opts.status {
            StatusScript::Transitional => 1,
            _ => 0,
        }
    }

    async fn scan_start(&mut self) -> InstrumentResult<Value> {
        self.statuses = match self.opts.status {
            StatusScript::Plain => [2, 2].into(),
            StatusScript::Transitional => [1, 1, 2, 2].into(),
            StatusScript::NeverStarts => return Ok(Value::Empty),
        };
        let frame = self.frame();
        self.sim.set_frame(frame).await?;
        let mut topo = self.sim.scan(Channel::Topography).await?;
        let mut cur = self.sim.scan(Channel::Current).await?;
        if self.zlimit_on() {
            // The tip is held retracted: out of tunnelling range, a flat image and no current.
            let z = self.zlimit_retract_nm.max(1.0) as f32;
            topo.data.iter_mut().for_each(|v| *v = z);
            cur.data.iter_mut().for_each(|v| *v = 0.0);
        }
        if let Some(dir) = self.opts.dat_dir.clone() {
            let n = self.handle.dats.lock().unwrap_or_else(|p| p.into_inner()).len() + 1;
            let path = dir.join(format!("fake{n:04}.dat"));
            let geometry = fake_dat::Geometry {
                offset_nm: self.offset_nm,
                pixel_nm: self.pixel_nm,
                num: self.num,
                rotation_deg: self.rotation_deg,
                bias_mv: self.imaging().bias_mv,
                setpoint_pa: self.imaging().setpoint_pa,
            };
            std::fs::write(&path, fake_dat::dat_file(&geometry, &topo, &cur)).map_err(|e| bad(format!("cannot write {}: {e}", path.display())))?;
            self.handle.dats.lock().unwrap_or_else(|p| p.into_inner()).push(path);
        }
        self.images = Some((topo, cur));
        Ok(Value::Empty)
    }

    fn scan_status(&mut self) -> Value {
        Value::Int(self.statuses.pop_front().unwrap_or(self.idle_status()))
    }

    /// `scandata(channel, unit)`: rows from the first (top) scan line; topography in nm, current
    /// in A; a 2-D array, or a flat one with [`FakeOptions::flat_scan_data`].
    fn scan_data(&self, ch: f64, unit: f64) -> InstrumentResult<Value> {
        let (topo, cur) = self.images.as_ref().ok_or_else(|| bad("no scan data: start a scan first"))?;
        let (img, scale) = match (ch as i32, unit as i32) {
            (1, 4) => (topo, 1.0),
            (2, 3) => (cur, 1e-12),
            other => return Err(bad(format!("channel/unit {other:?} is not simulated"))),
        };
        let (cols, rows) = img.frame.pixels;
        let data: Vec<f64> = img.data.chunks_exact(cols).rev().flatten().map(|v| *v as f64 * scale).collect();
        Ok(if self.opts.flat_scan_data {
            Value::List(data.into_iter().map(Value::Float).collect())
        } else {
            Value::Matrix { rows, cols, data }
        })
    }

    async fn tip_form(&mut self, x: f64, y: f64) -> InstrumentResult<Value> {
        self.check_pixel(x, y)?;
        if self.zlimit_on() {
            return Ok(Value::Empty); // the routine runs with the tip held out of reach
        }
        let at = self.pixel_lab(x, y);
        self.sim.move_tip(at, 20.0).await?;
        let t = self.tipform;
        let p = PulseSpec {
            approach_nm: (t.z_nm - t.z_offset_nm).max(0.0),
            bias_mv: t.volt_v * 1e3,
            duration_s: t.length_s,
            i_max_pa: f64::INFINITY,
        };
        self.sim.pulse(p).await?;
        Ok(Value::Empty)
    }

    async fn latmanip(&mut self, args: &[Value]) -> InstrumentResult<Value> {
        let (x1, y1, x2, y2) = (arg(args, 0)?, arg(args, 1)?, arg(args, 2)?, arg(args, 3)?);
        self.check_pixel(x1, y1)?;
        self.check_pixel(x2, y2)?;
        if self.zlimit_on() {
            self.trace = Trace::default();
            return Ok(Value::Empty);
        }
        let l = self.latman;
        let imaging_a = self.imaging().setpoint_pa * 1e-12;
        let d = DragSpec {
            approach_nm: ((l.setpoint_a / imaging_a).ln() / (2.0 * self.kappa_per_nm)).max(0.0),
            bias_mv: l.bias_v * 1e3,
            start_nm: self.pixel_lab(x1, y1),
            end_nm: self.pixel_lab(x2, y2),
            speed_nm_s: l.speed_nm_s,
        };
        self.trace = self.sim.drag(d).await?;
        Ok(Value::Empty)
    }

    fn latmandata(&self, ch: f64, unit: f64) -> InstrumentResult<Value> {
        let list = |v: Vec<f64>| Value::List(v.into_iter().map(Value::Float).collect());
        let t = &self.trace;
        Ok(match (ch as i32, unit as i32) {
            (0, 0) => list(t.t_s.iter().map(|v| *v as f64).collect()),
            (3, 3) => list(t.current_pa.iter().map(|v| *v as f64 * 1e-12).collect()),
            (15, 4) => list(t.z_nm.iter().map(|v| *v as f64).collect()),
            other => return Err(bad(format!("latmandata channel/unit {other:?} is not simulated"))),
        })
    }

    fn set_offset_volts(&mut self, vx: f64, vy: f64) {
        self.offset_nm = (vx * PIEZO_XY / 10.0, vy * PIEZO_XY / 10.0);
    }

    async fn setp(&mut self, key: &str, v: &Value) -> InstrumentResult<Value> {
        match key {
            "STMAFM.BTN.START" => self.scan_start().await,
            "STMAFM.BTN.STOP" => {
                self.statuses.clear();
                Ok(Value::Empty)
            }
            "STMAFM.CMD.SETXYOFF.VOLT" => {
                let (x, y) = pair(v)?;
                self.set_offset_volts(x, y);
                Ok(Value::Empty)
            }
            "TIP-FORM.CMD.START" => {
                let (x, y) = pair(v)?;
                self.tip_form(x, y).await
            }
            k => self.set(k, v).map(|_| Value::Empty),
        }
    }

    async fn dispatch(&mut self, name: &str, args: &[Value]) -> InstrumentResult<Value> {
        let key = || match args.first() {
            Some(Value::Str(k)) => Ok(k.clone()),
            other => Err(bad(format!("{name}: expected a key string, got {other:?}"))),
        };
        match name {
            "getp" if key()? == "DATA.SCAN" => {
                let (ch, unit) = pair(args.get(1).unwrap_or(&Value::Empty))?;
                self.scan_data(ch, unit)
            }
            "getp" => match self.get(&key()?)? {
                Value::Str(s) => Ok(s.parse().map(Value::Float).unwrap_or(Value::Str(s))),
                v => Ok(v),
            },
            "getparam" => self.get(&key()?),
            "setp" => self.setp(&key()?, args.get(1).unwrap_or(&Value::Empty)).await,
            "setparam" => self.set(&key()?, args.get(1).unwrap_or(&Value::Empty)).map(|_| Value::Empty),
            "scanstart" => self.scan_start().await,
            "scanstatus" => Ok(self.scan_status()),
            "scandata" => self.scan_data(arg(args, 0)?, arg(args, 1)?),
            "setxyoffvolt" => {
                self.set_offset_volts(arg(args, 0)?, arg(args, 1)?);
                Ok(Value::Empty)
            }
            "btn_tipform" => self.tip_form(arg(args, 0)?, arg(args, 1)?).await,
            "latmanip" => self.latmanip(args).await,
            "latmandata" => self.latmandata(arg(args, 0)?, arg(args, 1)?),
            other => Err(bad(format!("unknown name {other:?} (DISP_E_UNKNOWNNAME)"))),
        }
    }
}

impl Transport for FakeStmafm {
    fn describe(&self) -> String {
        "fake STMAFM over the simulator".into()
    }

    async fn invoke(&mut self, name: &str, args: Vec<Value>) -> InstrumentResult<Value> {
        let label = match args.first() {
            Some(Value::Str(k)) if name.starts_with("getp") || name.starts_with("setp") || name.ends_with("param") => format!("{name} {k}"),
            _ => name.to_string(),
        };
        self.handle.calls.lock().unwrap_or_else(|p| p.into_inner()).push(label);
        if name == "getp" && matches!(args.first(), Some(Value::Str(k)) if k == "STMAFM.SCANSTATUS") {
            return Ok(self.scan_status());
        }
        self.dispatch(name, &args).await
    }
}
