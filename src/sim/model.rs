//! Response models of the simulated moiety. Vertical: our reading of the paper's equations
//! (docs/simulator.md lists every reading). Lateral: our own plausible model (the paper gives none).

use super::tip_change::{LateralPatch, MAX_AFTER, TipChange};
use crate::config::error::ConfigError;
use crate::geom::{Pose, wrap_deg};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// The lateral-manipulation model's constants.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
#[allow(non_snake_case)]
pub struct LateralModelFile {
    /// Bias magnitude needed to move the moiety at zero approach, mV.
    pub v_move_at_z0_mV: f64,
    /// How much less bias is needed per nm of approach, mV/nm.
    pub v_move_slope_mV_per_nm: f64,
    /// Width of the move/stay transition in bias, mV.
    pub v_move_width_mV: f64,
    /// Approach beyond which the moiety is picked up onto the tip, nm.
    pub z_pickup_nm: f64,
    /// Width of the pick-up transition, nm.
    pub z_pickup_width_nm: f64,
    /// Scatter of the release point around the drag's end, nm.
    pub release_sigma_nm: f64,
    /// Probability that a following moiety is dropped part-way.
    pub drop_probability: f64,
}

impl Default for LateralModelFile {
    fn default() -> Self {
        Self {
            v_move_at_z0_mV: 700.0,
            v_move_slope_mV_per_nm: 1000.0,
            v_move_width_mV: 20.0,
            z_pickup_nm: 0.43,
            z_pickup_width_nm: 0.005,
            release_sigma_nm: 0.1,
            drop_probability: 0.1,
        }
    }
}

/// The simulated moiety's constants (input.json `simulation`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SimulationFile {
    /// Width σ_fix of the Gaussian translation probability around each fixed point, nm.
    pub sigma_fix_nm: f64,
    /// Fixed points (x_i, y_i) in the moiety frame where a pulse always moves it, nm.
    pub fixed_points_nm: Vec<[f64; 2]>,
    /// σ of the random displacement noise N(0, σ), nm.
    pub sigma_noise_nm: f64,
    /// μ of the rotation probability's Gaussian in the approach z, nm.
    pub rot_mu_nm: f64,
    /// σ_rot of the rotation probability's Gaussian in z, nm.
    pub rot_sigma_nm: f64,
    /// Size of one rotation step, degrees.
    pub rot_step_deg: f64,
    /// Lateral-manipulation model.
    pub lateral: LateralModelFile,
    /// Tip changes during a run (`sim/tip_change.rs`); none by default.
    pub tip_changes: Vec<TipChange>,
}

impl Default for SimulationFile {
    fn default() -> Self {
        Self {
            sigma_fix_nm: 0.50,
            fixed_points_nm: vec![[0.50, 0.50], [-0.40, -0.75], [0.50, -0.75], [-0.50, 0.50]],
            sigma_noise_nm: 0.17,
            rot_mu_nm: 0.0,
            rot_sigma_nm: 1.0,
            rot_step_deg: 60.0,
            lateral: LateralModelFile::default(),
            tip_changes: Vec::new(),
        }
    }
}

impl SimulationFile {
    /// Checks every constant and the tip changes.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.validate_constants("simulation")?;
        validate_changes(self)
    }

    /// Checks the response constants, naming each as `prefix.key`.
    pub fn validate_constants(&self, prefix: &str) -> Result<(), ConfigError> {
        let key = |k: &str| format!("{prefix}.{k}");
        crate::config::error::positive(&key("sigma_fix_nm"), self.sigma_fix_nm)?;
        if self.fixed_points_nm.is_empty() {
            return Err(ConfigError::message(&key("fixed_points_nm"), "at least one [x, y] point"));
        }
        if let Some(p) = self.fixed_points_nm.iter().find(|p| !(p[0].is_finite() && p[1].is_finite())) {
            return Err(ConfigError::field(
                &key("fixed_points_nm"),
                format!("[{}, {}]", p[0], p[1]),
                "finite [x, y] in nm",
            ));
        }
        if !(self.sigma_noise_nm.is_finite() && self.sigma_noise_nm >= 0.0) {
            return Err(ConfigError::field(&key("sigma_noise_nm"), self.sigma_noise_nm, ">= 0"));
        }
        if !self.rot_mu_nm.is_finite() {
            return Err(ConfigError::field(&key("rot_mu_nm"), self.rot_mu_nm, "a finite number of nm"));
        }
        crate::config::error::positive(&key("rot_sigma_nm"), self.rot_sigma_nm)?;
        crate::config::error::within(&key("rot_step_deg"), self.rot_step_deg, -180.0, 180.0, "degrees")?;
        let l = &self.lateral;
        for (k, v) in [
            ("lateral.v_move_at_z0_mV", l.v_move_at_z0_mV),
            ("lateral.v_move_slope_mV_per_nm", l.v_move_slope_mV_per_nm),
            ("lateral.z_pickup_nm", l.z_pickup_nm),
        ] {
            if !v.is_finite() {
                return Err(ConfigError::field(&key(k), v, "a finite number"));
            }
        }
        crate::config::error::positive(&key("lateral.v_move_width_mV"), l.v_move_width_mV)?;
        crate::config::error::positive(&key("lateral.z_pickup_width_nm"), l.z_pickup_width_nm)?;
        if !(0.0..=1.0).contains(&l.drop_probability) {
            return Err(ConfigError::field(&key("lateral.drop_probability"), l.drop_probability, "0 <= p <= 1"));
        }
        if !(l.release_sigma_nm.is_finite() && l.release_sigma_nm >= 0.0) {
            return Err(ConfigError::field(&key("lateral.release_sigma_nm"), l.release_sigma_nm, ">= 0"));
        }
        Ok(())
    }
}

impl SimulationFile {
    /// These constants with tip change `c`'s values put in.
    pub fn apply(&mut self, c: &TipChange) {
        set(&mut self.fixed_points_nm, &c.fixed_points_nm);
        set(&mut self.sigma_fix_nm, &c.sigma_fix_nm);
        set(&mut self.sigma_noise_nm, &c.sigma_noise_nm);
        set(&mut self.rot_mu_nm, &c.rot_mu_nm);
        set(&mut self.rot_sigma_nm, &c.rot_sigma_nm);
        set(&mut self.rot_step_deg, &c.rot_step_deg);
        if let Some(p) = &c.lateral {
            self.lateral.apply(p);
        }
    }
}

impl LateralModelFile {
    /// These constants with patch `p`'s values put in.
    pub fn apply(&mut self, p: &LateralPatch) {
        set(&mut self.v_move_at_z0_mV, &p.v_move_at_z0_mV);
        set(&mut self.v_move_slope_mV_per_nm, &p.v_move_slope_mV_per_nm);
        set(&mut self.v_move_width_mV, &p.v_move_width_mV);
        set(&mut self.z_pickup_nm, &p.z_pickup_nm);
        set(&mut self.z_pickup_width_nm, &p.z_pickup_width_nm);
        set(&mut self.release_sigma_nm, &p.release_sigma_nm);
        set(&mut self.drop_probability, &p.drop_probability);
    }
}

fn set<T: Clone>(slot: &mut T, new: &Option<T>) {
    if let Some(v) = new {
        *slot = v.clone();
    }
}

/// The constants after the changes whose `after` is at most `done` manipulations.
pub fn after(file: &SimulationFile, done: u64) -> SimulationFile {
    let mut out = file.clone();
    for c in file.tip_changes.iter().take_while(|c| c.after <= done) {
        out.apply(c);
    }
    out
}

/// Checks the list: `after` in 1 … [`MAX_AFTER`] and increasing, and the constants after each
/// change valid (an error names `simulation.tip_changes[k].key`).
pub fn validate_changes(file: &SimulationFile) -> Result<(), ConfigError> {
    let mut now = file.clone();
    let mut last = 0;
    for (k, c) in file.tip_changes.iter().enumerate() {
        let key = format!("simulation.tip_changes[{k}]");
        if !(1..=MAX_AFTER).contains(&c.after) || c.after <= last {
            let allowed = format!("{} … {MAX_AFTER}, after the previous change's ({last})", last + 1);
            return Err(ConfigError::field(&format!("{key}.after"), c.after, &allowed));
        }
        last = c.after;
        now.apply(c);
        now.validate_constants(&key)?;
    }
    Ok(())
}

/// What a lateral drag did to the moiety.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LateralOutcome {
    /// It stayed where it was.
    Stayed,
    /// It followed the tip and was released near the end point.
    Moved,
    /// It followed, then was dropped part-way.
    Dropped,
    /// It jumped onto the tip.
    PickedUp,
}

/// The response model built from [`SimulationFile`].
#[derive(Debug, Clone)]
pub struct ResponseModel {
    /// The constants.
    pub file: SimulationFile,
    /// Whether the moiety is isotropic (no rotation is simulated).
    pub isotropic: bool,
    /// Tip changes already put into `file`.
    applied: usize,
}

impl ResponseModel {
    /// A model from its constants.
    pub fn new(file: SimulationFile, isotropic: bool) -> Self {
        Self { file, isotropic, applied: 0 }
    }

    /// The model after `done` manipulations: every tip change due by then put in.
    pub fn after(&self, done: u64) -> Self {
        let mut m = self.clone();
        m.advance(done);
        m
    }

    /// Puts in the tip changes due after `done` manipulations that are not in yet; true when one
    /// was.
    pub fn advance(&mut self, done: u64) -> bool {
        let due = self.file.tip_changes.iter().skip(self.applied).take_while(|c| c.after <= done).count();
        for c in self.file.tip_changes.clone().iter().skip(self.applied).take(due) {
            self.file.apply(c);
        }
        self.applied += due;
        due > 0
    }

    /// p_move = max_i exp(−|a − p_i|² / (2σ_fix²)) for a tip at (a_x, a_y) in the moiety frame.
    pub fn p_move(&self, ax: f64, ay: f64) -> f64 {
        let two_s2 = 2.0 * self.file.sigma_fix_nm.powi(2);
        self.file
            .fixed_points_nm
            .iter()
            .map(|[x, y]| (-((ax - x).powi(2) + (ay - y).powi(2)) / two_s2).exp())
            .fold(0.0, f64::max)
    }

    /// p_rot = exp(−(a_z − μ)² / (2σ_rot²)) / (σ_rot √(2π)), capped at 1; zero when a_y = 0.
    pub fn p_rot(&self, ay: f64, az: f64) -> f64 {
        if ay == 0.0 || self.isotropic {
            return 0.0;
        }
        let s = self.file.rot_sigma_nm;
        let g = (-(az - self.file.rot_mu_nm).powi(2) / (2.0 * s * s)).exp() / (s * (2.0 * std::f64::consts::PI).sqrt());
        g.min(1.0)
    }

    /// Mean displacement of a pulse that moved, moiety frame: (a_x·a_v + sgn(a_v)·a_z, a_y·a_v + sgn(a_v)·a_z).
    pub fn mean_shift(&self, v_mv: f64, z_nm: f64, ax: f64, ay: f64) -> (f64, f64) {
        let v = v_mv / 1000.0;
        let sz = v.signum() * z_nm;
        (ax * v + sz, ay * v + sz)
    }

    /// One vertical pulse with the tip at (a_x, a_y) in the moiety frame: the new pose.
    pub fn pulse(&self, pose: Pose, v_mv: f64, z_nm: f64, ax: f64, ay: f64, rng: &mut impl Rng) -> Pose {
        let mut out = pose;
        // Draw both decisions always, so the number of draws per pulse is fixed.
        let (u_move, u_rot): (f64, f64) = (rng.random(), rng.random());
        let (nx, ny): (f64, f64) = (StandardNormal.sample(rng), StandardNormal.sample(rng));
        if u_move < self.p_move(ax, ay) {
            let (mx, my) = self.mean_shift(v_mv, z_nm, ax, ay);
            let s = self.file.sigma_noise_nm;
            let (lx, ly) = pose.to_lab((mx + s * nx, my + s * ny));
            out.x += lx;
            out.y += ly;
        }
        if u_rot < self.p_rot(ay, z_nm) {
            out.theta_deg = wrap_deg(pose.theta_deg + ay.signum() * self.file.rot_step_deg);
        }
        out
    }

    /// Bias needed to move the moiety laterally at approach z, mV (falls as the approach grows).
    pub fn v_move_mv(&self, z_nm: f64) -> f64 {
        let l = &self.file.lateral;
        l.v_move_at_z0_mV - l.v_move_slope_mV_per_nm * z_nm
    }

    /// Probability that a drag at (v, z) picks the moiety up.
    pub fn p_pickup(&self, z_nm: f64) -> f64 {
        let l = &self.file.lateral;
        logistic((z_nm - l.z_pickup_nm) / l.z_pickup_width_nm)
    }

    /// Probability that the moiety follows a drag at (v, z) (given it is not picked up).
    pub fn p_follow(&self, v_mv: f64, z_nm: f64) -> f64 {
        logistic((v_mv.abs() - self.v_move_mv(z_nm)) / self.file.lateral.v_move_width_mV)
    }

    /// One lateral drag that passes through the moiety's centre and ends at `end` (lab, nm).
    pub fn drag(&self, pose: Pose, v_mv: f64, z_nm: f64, end: (f64, f64), rng: &mut impl Rng) -> (Pose, LateralOutcome) {
        let l = &self.file.lateral;
        let (u_pick, u_follow, u_drop, u_where): (f64, f64, f64, f64) = (rng.random(), rng.random(), rng.random(), rng.random());
        let (nx, ny): (f64, f64) = (StandardNormal.sample(rng), StandardNormal.sample(rng));
        if u_pick < self.p_pickup(z_nm) {
            return (pose, LateralOutcome::PickedUp);
        }
        if u_follow >= self.p_follow(v_mv, z_nm) {
            return (pose, LateralOutcome::Stayed);
        }
        let mut out = pose;
        if u_drop < l.drop_probability {
            out.x += u_where * (end.0 - pose.x);
            out.y += u_where * (end.1 - pose.y);
            return (out, LateralOutcome::Dropped);
        }
        out.x = end.0 + l.release_sigma_nm * nx;
        out.y = end.1 + l.release_sigma_nm * ny;
        (out, LateralOutcome::Moved)
    }
}

fn logistic(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::rng::{Purpose, stream};

    fn model() -> ResponseModel {
        ResponseModel::new(SimulationFile::default(), false)
    }

    const N: usize = 20_000;

    #[test]
    fn moves_always_at_a_fixed_point_and_never_far_away() {
        let m = model();
        let mut rng = stream(3, Purpose::Simulator);
        let p0 = Pose {
            x: 0.0,
            y: 0.0,
            theta_deg: 0.0,
        };
        let moved = |ax, ay, rng: &mut _| (0..N).filter(|_| m.pulse(p0, 600.0, 0.2, ax, ay, rng).x != 0.0).count() as f64 / N as f64;
        assert!(moved(0.5, 0.5, &mut rng) > 0.999);
        assert!(moved(3.0, 3.0, &mut rng) < 0.001);
        // On the grid p_move never falls below ~0.1 (e.g. the corner (1.25, -1.25)).
        assert!(m.p_move(1.25, 1.25) > 0.05);
    }

    #[test]
    fn mean_displacement_matches_definition() {
        let m = model();
        let mut rng = stream(4, Purpose::Simulator);
        let p0 = Pose {
            x: 0.0,
            y: 0.0,
            theta_deg: 30.0,
        };
        let (ax, ay, v, z) = (0.5, -0.75, -700.0, 0.3);
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0);
        for _ in 0..N {
            let p = m.pulse(p0, v, z, ax, ay, &mut rng);
            if p.x != 0.0 || p.y != 0.0 {
                let (fx, fy) = p0.to_frame((p.x, p.y));
                sx += fx;
                sy += fy;
                n += 1;
            }
        }
        let (ex, ey) = m.mean_shift(v, z, ax, ay);
        let se = 0.17 / (n as f64).sqrt();
        assert!((sx / n as f64 - ex).abs() < 5.0 * se, "{} vs {ex}", sx / n as f64);
        assert!((sy / n as f64 - ey).abs() < 5.0 * se, "{} vs {ey}", sy / n as f64);
    }

    #[test]
    fn rotation_frequency_matches_p_rot() {
        let m = model();
        let mut rng = stream(5, Purpose::Simulator);
        let p0 = Pose {
            x: 0.0,
            y: 0.0,
            theta_deg: 0.0,
        };
        let rotated = (0..N).filter(|_| m.pulse(p0, 500.0, 0.4, 0.25, 0.5, &mut rng).theta_deg != 0.0).count() as f64 / N as f64;
        let p = m.p_rot(0.5, 0.4);
        let se = (p * (1.0 - p) / N as f64).sqrt();
        assert!((rotated - p).abs() < 5.0 * se, "{rotated} vs {p}");
        assert_eq!(m.p_rot(0.0, 0.4), 0.0);
    }

    #[test]
    fn lateral_regions() {
        let m = model();
        assert!(m.p_pickup(0.5) > 0.99 && m.p_pickup(0.35) < 1e-6);
        assert!(m.p_follow(800.0, 0.2) > 0.99);
        assert!(m.p_follow(300.0, 0.1) < 1e-6);
    }
}
