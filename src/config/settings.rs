//! `config/mamstm.toml`: the instrument, safety limits, key bindings, UI and journal settings.

use super::envelope::SafetySettings;
use super::error::{ConfigError, positive};
use super::parse::{parse_toml, read_file};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// Which instrument the session drives.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum InstrumentKind {
    /// The embedded simulator.
    #[default]
    Sim,
    /// A Nanonis V5 controller over its TCP programming interface.
    Nanonis,
    /// A CreaTec controller through the STMAFM remote interface (COM, Windows only).
    Createc,
}

impl InstrumentKind {
    /// The name as config/mamstm.toml spells it.
    pub fn name(self) -> &'static str {
        match self {
            InstrumentKind::Sim => "sim",
            InstrumentKind::Nanonis => "nanonis",
            InstrumentKind::Createc => "createc",
        }
    }
}

/// `[instrument]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct InstrumentSettings {
    /// `sim`, `nanonis` or `createc`.
    pub kind: InstrumentKind,
    /// Timeout of one instrument call, ms.
    pub timeout_ms: u64,
    /// The simulated instrument.
    pub sim: SimSettings,
    /// The Nanonis connection.
    pub nanonis: NanonisSettings,
    /// The CreaTec STMAFM remote interface.
    pub createc: super::createc::CreatecSettings,
}

impl Default for InstrumentSettings {
    fn default() -> Self {
        Self {
            kind: InstrumentKind::Sim,
            timeout_ms: 5000,
            sim: SimSettings::default(),
            nanonis: NanonisSettings::default(),
            createc: Default::default(),
        }
    }
}

pub use super::imaging::{ImagingSettings, Strategy};

/// `[instrument.sim]`: the simulated surface and its images.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SimSettings {
    /// Side of the square surface, centred on 0, nm.
    pub surface_nm: f64,
    /// White noise of the height map, pm.
    pub noise_pm: f64,
    /// Random offset per scan line, pm.
    pub line_noise_pm: f64,
    /// Background tilt, pm per nm in x and y.
    pub tilt_pm_per_nm: [f64; 2],
    /// Thermal drift of the tip relative to the surface, nm per minute (x, y).
    pub drift_nm_per_min: [f64; 2],
    /// Fixed reference adsorbates (lab nm).
    pub references_nm: Vec<[f64; 2]>,
    /// Waits out the simulated instrument time in real time (`--realtime`); the instrument time
    /// charged is the same either way.
    pub realtime: bool,
    /// A fixed time per scan line, forward and backward, s; 0 = from `timing` (line speed,
    /// pixel time).
    pub line_time_s: f64,
    /// How long each operation takes (`[instrument.sim.timing]`).
    pub timing: super::sim_timing::SimTiming,
}

impl Default for SimSettings {
    fn default() -> Self {
        Self {
            surface_nm: 40.0,
            noise_pm: 5.0,
            line_noise_pm: 5.0,
            tilt_pm_per_nm: [3.0, -2.0],
            drift_nm_per_min: [0.0, 0.0],
            references_nm: vec![],
            realtime: false,
            line_time_s: 0.0,
            timing: Default::default(),
        }
    }
}

/// Smallest `[imaging] frame_nm`: a frame must hold a moiety (an atom is ~0.3 nm) with room
/// around it; finer frames would make the search along a drag path take millions of scans.
pub const MIN_FRAME_NM: f64 = 0.5;
/// Largest `[imaging] frame_nm` (100 µm: beyond any STM scanner's range).
pub const MAX_FRAME_NM: f64 = 1e5;

impl SimSettings {
    /// Checks that every value is finite and physically sensible (the renderer needs σ ≥ 0).
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("instrument.sim.surface_nm", self.surface_nm)?;
        let within = |key: &str, v: f64, lo: f64, hi: f64, unit: &str| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(ConfigError::field(key, v, &format!("{lo} … {hi} {unit}")))
            }
        };
        within("instrument.sim.noise_pm", self.noise_pm, 0.0, 1e4, "pm")?;
        within("instrument.sim.line_noise_pm", self.line_noise_pm, 0.0, 1e4, "pm")?;
        within("instrument.sim.line_time_s", self.line_time_s, 0.0, 10.0, "s")?;
        let pair = |key: &str, v: [f64; 2], hi: f64, unit: &str| {
            if v.iter().all(|x| x.is_finite() && x.abs() <= hi) {
                Ok(())
            } else {
                Err(ConfigError::field(key, format!("{v:?}"), &format!("finite, each within ±{hi} {unit}")))
            }
        };
        pair("instrument.sim.tilt_pm_per_nm", self.tilt_pm_per_nm, 1e4, "pm/nm")?;
        pair("instrument.sim.drift_nm_per_min", self.drift_nm_per_min, 1e3, "nm/min")?;
        self.timing.validate()?;
        for (k, r) in self.references_nm.iter().enumerate() {
            pair(&format!("instrument.sim.references_nm[{k}]"), *r, 1e6, "nm")?;
        }
        Ok(())
    }
}

/// `instrument.nanonis.signals`: the signal index space.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum SignalSpace {
    /// Ask the controller (Util.VersionGet, then Signals.InSlotsGet, then Signals.NamesGet).
    Auto,
    /// Slot indexes 0–23 (Signals.InSlotsGet; up to RT engine R11798).
    Slots,
    /// Real-time signal indexes 0–127 (Signals.NamesGet).
    Rt,
}

/// `instrument.nanonis.tiprec_rows`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum TipRecRows {
    /// The axis whose length equals the channel count holds the channels.
    Auto,
    /// Each row is one channel.
    Channels,
    /// Each row is one sample.
    Samples,
}

/// `instrument.nanonis.grab_rows`: which frame row Scan.FrameDataGrab sends first.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum GrabRows {
    /// In acquisition order: the bottom row first after a scan up, the top row after a scan down.
    Acquisition,
    /// The top row first, whatever the direction.
    TopFirst,
    /// The bottom row first, whatever the direction.
    BottomFirst,
}

/// `instrument.nanonis.scan_direction`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ScanDirection {
    /// Bottom to top.
    Up,
    /// Top to bottom.
    Down,
}

/// `instrument.nanonis.status0_description`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Status0Description {
    /// The command failed (the session stops safely with the controller's words).
    Error,
    /// Logged and taken as success.
    Ignore,
}

/// `instrument.nanonis.props_layout`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum PropsLayoutSetting {
    /// From Util.VersionGet (none: R10862), the others tried if the controller refuses it.
    Auto,
    /// Five fields.
    R10862,
    /// Plus module names.
    R13742,
    /// Plus autopaste.
    R14718,
}

/// `[instrument.nanonis]`: the TCP programming interface.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct NanonisSettings {
    /// Host of the Nanonis PC.
    pub host: String,
    /// Main port (System › Options › TCP Programming Interface).
    pub port: u16,
    /// Second port for control commands (abort, feedback on, withdraw).
    pub control_port: u16,
    /// Which signal index space the controller uses (slots up to R10862, real-time indexes 0–127
    /// from R11798 on); `auto` asks the controller.
    pub signals: SignalSpace,
    /// Name of the Z signal, resolved to its index at connect.
    pub z_signal: String,
    /// Name of the current signal, resolved to its index at connect.
    pub current_signal: String,
    /// Override: index of Z in the controller's index space (instead of resolving `z_signal`).
    pub topo_channel: Option<u32>,
    /// Override: index of the current (instead of resolving `current_signal`).
    pub current_channel: Option<u32>,
    /// TipRec.DataGet orientation: `auto` takes the axis whose length is the channel count.
    pub tiprec_rows: TipRecRows,
    /// Row order of Scan.FrameDataGrab data (docs/nanonis.md: acquisition order by default).
    pub grab_rows: GrabRows,
    /// Slow-scan direction of the session's frames.
    pub scan_direction: ScanDirection,
    /// A non-empty error description under error status 0: `error` (default) or `ignore`.
    pub status0_description: Status0Description,
    /// Scan.PropsSet body layout; `auto` picks it from Util.VersionGet and tries the others.
    pub props_layout: PropsLayoutSetting,
    /// Multiply Nanonis's Z (m) by this to get nm.
    pub z_to_nm: f64,
    /// Poll interval of the I_max watch and of move arrival, ms.
    pub poll_ms: u64,
    /// Tip speed for moves with feedback on (e.g. to a drag's start), nm/s.
    pub move_speed_nm_s: f64,
}

impl Default for NanonisSettings {
    fn default() -> Self {
        Self {
            host: "127.0.0.1".into(),
            port: 6501,
            control_port: 6502,
            signals: SignalSpace::Auto,
            z_signal: "Z (m)".into(),
            current_signal: "Current (A)".into(),
            topo_channel: None,
            current_channel: None,
            tiprec_rows: TipRecRows::Auto,
            grab_rows: GrabRows::Acquisition,
            scan_direction: ScanDirection::Up,
            status0_description: Status0Description::Error,
            props_layout: PropsLayoutSetting::Auto,
            z_to_nm: 1e9,
            poll_ms: 2,
            move_speed_nm_s: 20.0,
        }
    }
}

impl NanonisSettings {
    /// Checks the host, ports, Z scale, move speed and poll interval.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.host.trim().is_empty() {
            return Err(ConfigError::field("instrument.nanonis.host", "\"\"", "a host name or address"));
        }
        if self.port == 0 {
            return Err(ConfigError::field("instrument.nanonis.port", 0, PORT));
        }
        if self.control_port == 0 || self.control_port == self.port {
            return Err(ConfigError::field(
                "instrument.nanonis.control_port",
                self.control_port,
                "1 … 65535 and different from port",
            ));
        }
        if !(self.z_to_nm.is_finite() && self.z_to_nm != 0.0) {
            return Err(ConfigError::field("instrument.nanonis.z_to_nm", self.z_to_nm, "finite and non-zero"));
        }
        super::error::within("instrument.nanonis.move_speed_nm_s", self.move_speed_nm_s, 0.1, 1000.0, "nm/s")?;
        if !(1..=1000).contains(&self.poll_ms) {
            return Err(ConfigError::field("instrument.nanonis.poll_ms", self.poll_ms, POLL_MS));
        }
        for (key, name) in [("z_signal", &self.z_signal), ("current_signal", &self.current_signal)] {
            if name.trim().is_empty() || name.len() > 64 || name.chars().any(char::is_control) {
                return Err(ConfigError::field(
                    &format!("instrument.nanonis.{key}"),
                    format!("{name:?}"),
                    "a signal name as the Signals Manager shows it, 1 … 64 characters, e.g. \"Z (m)\"",
                ));
            }
        }
        let most = match self.signals {
            SignalSpace::Slots => 23,
            _ => 127,
        };
        for (key, v) in [("topo_channel", self.topo_channel), ("current_channel", self.current_channel)] {
            if let Some(v) = v.filter(|v| *v > most) {
                return Err(ConfigError::field(&format!("instrument.nanonis.{key}"), v, &format!("0 … {most}")));
            }
        }
        Ok(())
    }
}

/// Canvas marker of the surface map.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Marker {
    /// Braille dots (finest).
    #[default]
    Braille,
    /// Half blocks.
    HalfBlock,
    /// Plain dots.
    Dot,
}

/// What happens when the SSH connection drops.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum OnHangup {
    /// Keep running headless, journalled, to the end; then the safe state.
    #[default]
    Continue,
    /// Safe state now.
    Abort,
}

/// `[ui]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct UiSettings {
    /// Canvas marker.
    pub marker: Marker,
    /// Least time between manipulations on the simulator, ms (0 = none).
    pub min_interval_ms: u64,
    /// Frame-rate cap.
    pub max_fps: u32,
    /// SIGHUP behaviour.
    pub on_hangup: OnHangup,
}

impl Default for UiSettings {
    fn default() -> Self {
        Self {
            marker: Marker::Braille,
            min_interval_ms: 200,
            max_fps: 30,
            on_hangup: OnHangup::Continue,
        }
    }
}

/// `[journal]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct JournalSettings {
    /// Where run directories go.
    pub runs_dir: String,
    /// Q-table checkpoint interval, manipulations.
    pub checkpoint_every: u64,
    /// Keep every scan image as `images/*.gsf` (docs/journal.md, "Images").
    pub save_images: bool,
    /// Disk budget of the kept images, MiB: past it the oldest frames go (overviews stay).
    pub images_max_mib: u64,
}

impl Default for JournalSettings {
    fn default() -> Self {
        Self {
            runs_dir: "runs".into(),
            checkpoint_every: 100,
            save_images: true,
            images_max_mib: 256,
        }
    }
}

/// `[memory]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct MemorySettings {
    /// Largest Q-table (one mode), MiB; 0 = a third of physical memory.
    pub max_qtable_mib: u64,
}

/// The whole config file.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    /// Instrument.
    pub instrument: InstrumentSettings,
    /// Safety envelope.
    pub safety: SafetySettings,
    /// The session's imaging frame.
    pub imaging: ImagingSettings,
    /// Key bindings: action name → key (e.g. `pause = "p"`).
    pub keys: BTreeMap<String, String>,
    /// UI.
    pub ui: UiSettings,
    /// Journal.
    pub journal: JournalSettings,
    /// Memory limits.
    pub memory: MemorySettings,
}

/// Ranges of the whole-number keys narrower than their type's (said by the check and by a parse
/// error, a negative or a fraction, alike).
const MAX_FPS: &str = "1 … 240";
const PIXELS: &str = "8 … 1024";
const POLL_MS: &str = "1 … 1000";
const PORT: &str = "1 … 65535";
const AT_LEAST_ONE: &str = ">= 1";
/// `[journal] images_max_mib`: 1 MiB (a 512 × 512 image and a little) … 1 TiB.
const IMAGES_MIB: &str = "1 … 1048576 MiB";
/// Its bounds.
const IMAGES_MIB_RANGE: std::ops::RangeInclusive<u64> = 1..=1 << 20;
const WHOLE_RANGES: [(&str, &str); 7] = [
    ("ui.max_fps", MAX_FPS),
    ("imaging.pixels", PIXELS),
    ("instrument.nanonis.poll_ms", POLL_MS),
    ("instrument.nanonis.port", PORT),
    ("instrument.timeout_ms", AT_LEAST_ONE),
    ("journal.checkpoint_every", AT_LEAST_ONE),
    ("journal.images_max_mib", IMAGES_MIB),
];

/// A parse error at a key of [`WHOLE_RANGES`] says the key's range, not only its type's ("≥ 0").
fn with_range(mut e: ConfigError) -> ConfigError {
    if let Some((_, range)) = WHOLE_RANGES.iter().find(|(k, _)| *k == e.key) {
        e.allowed = format!(
            "{}; allowed: {range}",
            e.allowed
                .replace("a whole number ≥ 0", "a whole number")
                .replace("a whole number 0 … 65535", "a whole number")
        );
    }
    e
}

impl Settings {
    /// Reads and validates a config file; a missing default file means the defaults.
    pub fn load(path: &Path, must_exist: bool) -> Result<Self, ConfigError> {
        if !must_exist && !path.exists() {
            return Ok(Self::default());
        }
        let text = read_file(path)?;
        let s: Settings = parse_toml(&text).map_err(|e| with_range(e).in_file(path))?;
        s.validate().map_err(|e| e.in_file(path))?;
        Ok(s)
    }

    /// Checks every range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.safety.validate()?;
        self.instrument.sim.validate()?;
        let frame = self.imaging.frame_nm;
        if !(frame.is_finite() && (MIN_FRAME_NM..=MAX_FRAME_NM).contains(&frame)) {
            let allowed = format!("{MIN_FRAME_NM} … {MAX_FRAME_NM} nm (a frame holds the moiety; beyond any scanner's range)");
            return Err(ConfigError::field("imaging.frame_nm", frame, &allowed));
        }
        if !(8..=1024).contains(&self.imaging.pixels) {
            return Err(ConfigError::field("imaging.pixels", self.imaging.pixels, PIXELS));
        }
        self.imaging.validate_strategy()?;
        self.instrument.nanonis.validate()?;
        self.instrument.createc.validate()?;
        if self.instrument.timeout_ms == 0 {
            return Err(ConfigError::field("instrument.timeout_ms", 0, AT_LEAST_ONE));
        }
        if self.ui.max_fps == 0 || self.ui.max_fps > 240 {
            return Err(ConfigError::field("ui.max_fps", self.ui.max_fps, MAX_FPS));
        }
        if self.journal.runs_dir.trim().is_empty() {
            return Err(ConfigError::field(
                "journal.runs_dir",
                "\"\"",
                "a directory, e.g. \"runs\" (an empty one would put run directories anywhere)",
            ));
        }
        super::error::path_text("journal.runs_dir", &self.journal.runs_dir)?;
        if self.journal.checkpoint_every == 0 {
            return Err(ConfigError::field("journal.checkpoint_every", 0, AT_LEAST_ONE));
        }
        if !IMAGES_MIB_RANGE.contains(&self.journal.images_max_mib) {
            return Err(ConfigError::field("journal.images_max_mib", self.journal.images_max_mib, IMAGES_MIB));
        }
        let physical = super::memory::physical_mib().floor();
        if self.memory.max_qtable_mib as f64 > physical {
            return Err(ConfigError::field(
                "memory.max_qtable_mib",
                self.memory.max_qtable_mib,
                &format!("0 (a third of physical memory) … {physical} (this machine's physical memory, MiB)"),
            ));
        }
        crate::keymap::Bindings::from_config(&self.keys).map_err(|e| ConfigError::message("", e.to_string()))?;
        Ok(())
    }

    /// Remarks for `check`: safety limits far beyond what manipulation usually needs.
    pub fn warnings(&self) -> Vec<String> {
        self.safety.warnings()
    }

    /// Cross-checks input.json against the envelope: a mask pair beyond it is an error.
    pub fn check_input(&self, input: &super::input::Input) -> Result<(), ConfigError> {
        let s = &self.safety;
        let i_max = input.raw.vertical.i_max_pA;
        if i_max > s.i_max_pA {
            return Err(ConfigError::field(
                "vertical.i_max_pA",
                i_max,
                &format!("<= safety.i_max_pA = {}", s.i_max_pA),
            ));
        }
        let speed = input.raw.lateral.speed_nm_s;
        if speed > s.max_drag_speed_nm_s {
            return Err(ConfigError::field(
                "lateral.speed_nm_s",
                speed,
                &format!("<= safety.max_drag_speed_nm_s = {}", s.max_drag_speed_nm_s),
            ));
        }
        let limit = super::memory::limit_mib(self.memory.max_qtable_mib);
        let why = if self.memory.max_qtable_mib == 0 {
            "the memory limit ([memory] max_qtable_mib, default a third of physical memory)"
        } else {
            "[memory] max_qtable_mib"
        };
        for mode in [super::input::Mode::Vertical, super::input::Mode::Lateral] {
            let a = input.actions_for(mode);
            super::memory::check_table(input.states.len() as u128, a.len() as u128, limit, why)?;
            let (mask_file, index) = &input.mask_origin[mode as usize];
            for (k, p) in a.mask.pairs.iter().enumerate() {
                let (v, z) = (a.v.value(p.v), a.z.value(p.z));
                if v.abs() > s.max_bias_mV || z > s.max_approach_nm {
                    let at = index.get(k).copied().unwrap_or(k);
                    let key = match mask_file {
                        Some(_) => format!("pairs[{at}]"),
                        None => format!("{}[{at}]", input.raw.mask.key(mode)),
                    };
                    let e = ConfigError::field(
                        &key,
                        format!("[{v}, {z}]"),
                        &format!(
                            "|v| <= safety.max_bias_mV = {} and z <= safety.max_approach_nm = {}",
                            s.max_bias_mV, s.max_approach_nm
                        ),
                    );
                    return Err(match mask_file {
                        Some(f) => e.in_file(f),
                        None => e,
                    });
                }
            }
        }
        Ok(())
    }
}
