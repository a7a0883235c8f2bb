//! `mamstm preflight`: connects to the configured instrument read-only — no motion, no bias or
//! setpoint change, no scan — and reports what a session would use and whatever is missing or
//! outside the safety envelope. Exit 0 when a session could start, 1 with the reasons.

use crate::config::createc::CreatecTransport;
use crate::config::input::Input;
use crate::config::settings::{InstrumentKind, Settings};
use crate::instrument::createc::CreatecInstrument;
use crate::instrument::createc::transport::Transport;
use crate::instrument::nanonis::NanonisInstrument;
use crate::instrument::nanonis::commands::Command;
use crate::instrument::nanonis::replies::Reply;
use crate::instrument::nanonis::scanning::Continuous;
use crate::instrument::{Imaging, Instrument, InstrumentResult};
use serde::Serialize;
use std::path::Path;
use std::time::Duration;

/// What preflight found.
#[derive(Debug, Default, Serialize)]
pub struct Report {
    /// The instrument, as the config names it.
    pub instrument: String,
    /// What was read, in order: (what, value).
    pub facts: Vec<(String, String)>,
    /// What a session will do about something it found (not a failure).
    pub notes: Vec<String>,
    /// Why a session could not start (empty: it could).
    pub problems: Vec<String>,
}

impl Report {
    fn fact(&mut self, what: &str, value: impl std::fmt::Display) {
        self.facts.push((what.into(), value.to_string()));
    }
}

/// Reads the configured instrument and checks it against the envelope (`record`: the CreaTec
/// transcript).
pub async fn gather(settings: &Settings, input: &Input, record: Option<&Path>) -> Report {
    let mut r = Report::default();
    envelope(&mut r, settings);
    match settings.instrument.kind {
        InstrumentKind::Sim => {
            r.instrument = "sim (the embedded simulator)".into();
            r.fact("instrument", "simulator: nothing to connect to");
        }
        InstrumentKind::Nanonis => nanonis(&mut r, settings).await,
        InstrumentKind::Createc => createc(&mut r, settings, input, record).await,
    }
    r
}

fn envelope(r: &mut Report, s: &Settings) {
    let f = &s.safety;
    r.fact(
        "safety envelope",
        format!(
            "|bias| ≤ {} mV, approach ≤ {} nm, I_max {} pA, drag ≤ {} nm/s and ≤ {} pA, area {:?} nm, ≤ {} manipulations; ramps of ≤ {} mV and ×{} per step every {} ms",
            f.max_bias_mV,
            f.max_approach_nm,
            f.i_max_pA,
            f.max_drag_speed_nm_s,
            f.max_drag_current_pA,
            f.area_nm,
            f.max_manipulations,
            f.max_bias_step_mV,
            f.max_setpoint_ratio_per_step,
            f.ramp_dwell_ms
        ),
    );
}

async fn nanonis(r: &mut Report, s: &Settings) {
    let n = &s.instrument.nanonis;
    r.instrument = format!("nanonis at {}:{} (control {})", n.host, n.port, n.control_port);
    let timeout = Duration::from_millis(s.instrument.timeout_ms);
    let mut inst = match NanonisInstrument::open(n, timeout).await {
        Ok(i) => i,
        Err(e) => {
            r.problems.push(format!("cannot open the controller: {e}"));
            return;
        }
    };
    let sig = inst.signals().clone();
    match &sig.version {
        Some(v) => r.fact(
            "version",
            format!("{} {} (host {}, RT engine {})", v.product, v.version, v.host_release, v.rt_release),
        ),
        None => r.fact("version", "Util.VersionGet not answered (R10862 or older)"),
    }
    r.fact("signal index space", sig.generation.describe());
    r.fact("Z", format!("index {} ({})", sig.z, sig.how[0]));
    r.fact("current", format!("index {} ({})", sig.current, sig.how[1]));
    match inst.acq_period_s() {
        Some(t) => r.fact(
            "acquisition period",
            format!("{:.1} ms (I_max watch every {:.1} ms)", t * 1e3, (t * 1e3).max(n.poll_ms as f64)),
        ),
        None => r.notes.push("Util.AcqPeriodGet not answered: the I_max watch polls every poll_ms".into()),
    }
    frame(r, s, inst.frame());
    match inst.continuous() {
        Continuous::On => r
            .notes
            .push("continuous scan is on: a session switches it off before its first frame".into()),
        Continuous::Unknown => r
            .notes
            .push("Scan.PropsGet not answered: continuous scan unknown (a half-filled frame is refused)".into()),
        c => r.fact("continuous scan", format!("{c:?}").to_lowercase()),
    }
    reads(r, s, &mut inst).await;
}

/// The imaging conditions against the envelope.
fn imaging(r: &mut Report, s: &Settings, im: InstrumentResult<Imaging>) -> Option<Imaging> {
    let im = match im {
        Ok(im) => im,
        Err(e) => {
            r.problems.push(format!("cannot read bias and setpoint: {e}"));
            return None;
        }
    };
    r.fact("bias", format!("{:.1} mV", im.bias_mv));
    r.fact("setpoint", format!("{:.1} pA", im.setpoint_pa));
    if im.bias_mv.abs() > s.safety.max_bias_mV {
        r.problems.push(format!(
            "the bias {:.1} mV is beyond safety.max_bias_mV {}",
            im.bias_mv, s.safety.max_bias_mV
        ));
    }
    if im.setpoint_pa.is_nan() || im.setpoint_pa == 0.0 || im.setpoint_pa.abs() > s.safety.i_max_pA {
        r.problems.push(format!(
            "the setpoint {:.1} pA is not within 0 … safety.i_max_pA {}",
            im.setpoint_pa, s.safety.i_max_pA
        ));
    }
    Some(im)
}

/// The frame and whether its centre lies in the allowed area.
fn frame(r: &mut Report, s: &Settings, f: crate::image::ScanFrame) {
    r.fact(
        "scan frame",
        format!(
            "centre ({:.2}, {:.2}) nm, {:.2} × {:.2} nm, {} × {} px, {:.1}°",
            f.centre_nm.0, f.centre_nm.1, f.size_nm.0, f.size_nm.1, f.pixels.0, f.pixels.1, f.angle_deg
        ),
    );
    let [x0, y0, x1, y1] = s.safety.area_nm;
    if !(f.centre_nm.0 >= x0 && f.centre_nm.0 <= x1 && f.centre_nm.1 >= y0 && f.centre_nm.1 <= y1) {
        r.problems
            .push(format!("the frame's centre is outside safety.area_nm {:?}", s.safety.area_nm));
    }
}

/// The live readings: bias, setpoint, current, Z controller, buffer, tip position.
async fn reads(r: &mut Report, s: &Settings, inst: &mut NanonisInstrument) {
    let im = inst.imaging().await;
    imaging(r, s, im);
    let c = inst.connection();
    match c.call(&Command::CurrentGet).await {
        Ok(Reply::F32(i)) => r.fact("current now", format!("{:.1} pA", i as f64 * 1e12)),
        Ok(x) => r.problems.push(format!("Current.Get: unexpected reply {x:?}")),
        Err(e) => r.problems.push(format!("cannot read the current: {e}")),
    }
    match c.call(&Command::ZCtrlOnOffGet).await {
        Ok(Reply::U32(1)) => r.fact("Z controller", "on"),
        Ok(Reply::U32(_)) => r
            .notes
            .push("the Z controller is off: a session switches it on first (its safe state)".into()),
        Ok(x) => r.problems.push(format!("ZCtrl.OnOffGet: unexpected reply {x:?}")),
        Err(e) => r.problems.push(format!("cannot read the Z controller: {e}")),
    }
    match c.call(&Command::ScanBufferGet).await {
        Ok(Reply::Buffer { channels, pixels, lines }) => r.fact(
            "scan buffer now",
            format!("channels {channels:?}, {pixels} × {lines} (a session sets its own)"),
        ),
        Ok(x) => r.problems.push(format!("Scan.BufferGet: unexpected reply {x:?}")),
        Err(e) => r.problems.push(format!("cannot read the scan buffer: {e}")),
    }
    match c.call(&Command::FolMeXYPosGet { wait: 0 }).await {
        Ok(Reply::Xy(x, y)) => {
            let (x, y) = (x * 1e9, y * 1e9);
            r.fact("tip", format!("({x:.2}, {y:.2}) nm"));
            let [x0, y0, x1, y1] = s.safety.area_nm;
            if !(x >= x0 && x <= x1 && y >= y0 && y <= y1) {
                r.problems
                    .push(format!("the tip ({x:.2}, {y:.2}) nm is outside safety.area_nm {:?}", s.safety.area_nm));
            }
        }
        Ok(x) => r.problems.push(format!("FolMe.XYPosGet: unexpected reply {x:?}")),
        Err(e) => r.problems.push(format!("cannot read the tip position: {e}")),
    }
}

/// A CreaTec STMAFM (over COM, or the fake with `transport = "fake"`), read-only: the driver's
/// connect only reads (status, Z limit, calibration, imaging, frame).
async fn createc(r: &mut Report, s: &Settings, input: &Input, record: Option<&Path>) {
    let c = &s.instrument.createc;
    r.instrument = format!("createc {} (api {:?}, transport {:?})", c.prog_id, c.api, c.transport).to_lowercase();
    let timeout = Duration::from_millis(s.instrument.timeout_ms);
    match c.transport {
        CreatecTransport::Fake => {
            let plans = [crate::session::plan::MoietyPlan {
                position_nm: (0.0, 0.0),
                goals: vec![],
            }];
            let sim = crate::session::simulated::sim_instrument(input, s, &plans, 1, false);
            match crate::instrument::createc::open_fake(c, sim, record).await {
                Ok(mut inst) => createc_reads(r, s, &mut inst).await,
                Err(e) => r.problems.push(format!("cannot open the fake STMAFM: {e:#}")),
            }
        }
        CreatecTransport::Com => match crate::instrument::createc::open(c, timeout, record).await {
            Ok(mut inst) => createc_reads(r, s, &mut inst).await,
            Err(e) => r.problems.push(format!("cannot open STMAFM: {e:#}")),
        },
    }
}

async fn createc_reads<T: Transport>(r: &mut Report, s: &Settings, inst: &mut CreatecInstrument<T>) {
    let c = &s.instrument.createc;
    let cal = inst.calibration();
    r.fact(
        "calibration",
        format!(
            "piezo {:.2} / {:.2} / {:.2} Å/V, HV gains {} / {}, preamp 10^{}",
            cal.piezo.0, cal.piezo.1, cal.piezo.2, cal.gain.0, cal.gain.1, cal.preamp
        ),
    );
    frame(r, s, inst.frame());
    let im = inst.imaging().await;
    if let Some(im) = imaging(r, s, im) {
        // The deepest approach the envelope allows, as a latman setpoint: deeper drags are refused.
        let z = s.safety.max_approach_nm;
        let need = crate::instrument::createc::units::latman_setpoint_pa(im.setpoint_pa, z, c.kappa_per_nm);
        let cap = s.safety.max_drag_current_pA.min(c.max_latman_setpoint_pA);
        let reach = (cap / im.setpoint_pa).ln() / (2.0 * c.kappa_per_nm);
        r.fact(
            "drag current",
            format!("at most {cap:.0} pA: drags reach z = {reach:.2} nm (κ = {} /nm)", c.kappa_per_nm),
        );
        if need > cap {
            r.notes.push(format!(
                "a drag at safety.max_approach_nm = {z} nm would need {need:.0} pA: drags deeper than {reach:.2} nm are refused"
            ));
        }
    }
    match inst.tip_position().await {
        Ok((x, y)) => r.fact(
            "scan offset",
            format!("({x:.2}, {y:.2}) nm (x the frame's centre, y its top edge: docs/createc.md)"),
        ),
        Err(e) => r.problems.push(format!("cannot read the scan offset: {e}")),
    }
}

/// The report on stdout: text lines and a verdict, or one JSON object.
pub fn print(r: &Report, json: bool) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    if json {
        let _ = writeln!(out, "{}", serde_json::to_string(r).unwrap_or_default());
        return;
    }
    let _ = writeln!(out, "instrument: {}", r.instrument);
    for (k, v) in &r.facts {
        let _ = writeln!(out, "  {k}: {v}");
    }
    for n in &r.notes {
        let _ = writeln!(out, "note: {n}");
    }
    for p in &r.problems {
        let _ = writeln!(out, "problem: {p}");
    }
    let verdict = if r.problems.is_empty() {
        "preflight passed: a session can start (nothing was changed on the instrument)"
    } else {
        "preflight failed: fix the problems above (nothing was changed on the instrument)"
    };
    let _ = writeln!(out, "{verdict}");
}
