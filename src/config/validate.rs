//! Validation of `input.json`: every range checked, the grids and masks built, so an
//! [`InputFile`] becomes an [`Input`] whose spaces are known to be consistent.

use super::error::{ConfigError, positive};
use super::grid::{Closure, Grid, to_units};
use super::input::{Input, InputFile, MaskFile, MaskOrigin, Mode, benchmark_mask, lateral_mask_warning};
use crate::config::space::{ActionSpace, Mask, StateSpace, VzPair};
use std::path::{Path, PathBuf};

/// Fails unless `lo <= v <= hi` (bounds may be open, see `open`).
fn check_range(key: &str, v: f64, lo: f64, hi: f64, allowed: &str) -> Result<(), ConfigError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ConfigError::field(key, v, allowed))
    }
}

/// Smallest goal radius: 0.01 nm is a tenth of the best detection precision (docs/detection.md);
/// 1e-320 passed, and no goal could ever be reached.
const MIN_GOAL_RADIUS_NM: f64 = 0.01;
/// Largest goal radius: a goal 10 nm wide needs no manipulation at the state space's scale.
const MAX_GOAL_RADIUS_NM: f64 = 10.0;
/// Smallest moiety: an adatom images ~0.7 nm wide.
const MIN_MOIETY_NM: f64 = 0.1;
/// Largest moiety: the biggest molecules manipulated so are a few nm.
const MAX_MOIETY_NM: f64 = 20.0;
/// Largest keep-out radius: farther than the action box's reach it keeps nothing out.
const MAX_KEEP_OUT_NM: f64 = 10.0;
/// Largest reward scale factor.
const MAX_REWARD_SCALE: f64 = 1000.0;

/// Fails unless `v` is finite, > 0 and <= `hi`, naming the key.
fn check_range_open(key: &str, v: f64, hi: f64, allowed: &str) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 && v <= hi {
        Ok(())
    } else {
        Err(ConfigError::field(key, v, allowed))
    }
}

impl InputFile {
    /// Validates every range and builds the spaces; `base` resolves a relative mask path.
    pub fn validate(self, base: &Path) -> Result<Input, ConfigError> {
        let s = &self.state_space;
        let d = Grid::new(
            ["state_space.d_min_nm", "state_space.d_max_nm", "state_space.d_step_nm"],
            s.d_min_nm,
            s.d_max_nm,
            s.d_step_nm,
            Closure::Closed,
        )?;
        check_range("state_space.d_min_nm", s.d_min_nm, 0.0, f64::INFINITY, ">= 0")?;
        let phi = Grid::new(
            ["state_space.phi_min_deg", "state_space.phi_max_deg", "state_space.phi_step_deg"],
            s.phi_min_deg,
            s.phi_max_deg,
            s.phi_step_deg,
            Closure::HalfOpen,
        )?;
        let span = to_units("state_space.phi_max_deg", s.phi_max_deg)? - to_units("state_space.phi_min_deg", s.phi_min_deg)?;
        if 360_000 % span != 0 {
            return Err(ConfigError::field(
                "state_space.phi_max_deg",
                s.phi_max_deg,
                "phi_min_deg + 360 (or + 360/n for an n-fold symmetric moiety)",
            ));
        }
        let a = &self.action_space;
        let v = Grid::new(
            ["action_space.v_min_mV", "action_space.v_max_mV", "action_space.v_step_mV"],
            a.v_min_mV,
            a.v_max_mV,
            a.v_step_mV,
            Closure::Closed,
        )?;
        let z = Grid::new(
            ["action_space.z_min_nm", "action_space.z_max_nm", "action_space.z_step_nm"],
            a.z_min_nm,
            a.z_max_nm,
            a.z_step_nm,
            Closure::Closed,
        )?;
        check_range(
            "action_space.z_min_nm",
            a.z_min_nm,
            0.0,
            f64::INFINITY,
            ">= 0 (an approach towards the surface)",
        )?;
        let x = Grid::new(
            ["action_space.x_min_nm", "action_space.x_max_nm", "action_space.x_step_nm"],
            a.x_min_nm,
            a.x_max_nm,
            a.x_step_nm,
            Closure::Closed,
        )?;
        let y = Grid::new(
            ["action_space.y_min_nm", "action_space.y_max_nm", "action_space.y_step_nm"],
            a.y_min_nm,
            a.y_max_nm,
            a.y_step_nm,
            Closure::Closed,
        )?;
        let q = &self.q_learning;
        check_range("q_learning.epsilon", q.epsilon, 0.0, 1.0, "0 <= epsilon <= 1")?;
        if !(q.alpha > 0.0 && q.alpha <= 1.0) {
            return Err(ConfigError::field("q_learning.alpha", q.alpha, "0 < alpha <= 1"));
        }
        if !(q.gamma >= 0.0 && q.gamma < 1.0) {
            return Err(ConfigError::field("q_learning.gamma", q.gamma, "0 <= gamma < 1"));
        }
        check_range("q_learning.q_init", q.q_init, -1000.0, 1000.0, "-1000 <= q_init <= 1000")?;
        // Upper bounds too: 1e308 passed, and every goal was reached before a manipulation.
        check_range(
            "goal.radius_nm",
            self.goal.radius_nm,
            MIN_GOAL_RADIUS_NM,
            MAX_GOAL_RADIUS_NM,
            "0.01 … 10 nm",
        )?;
        positive("vertical.t_max_s", self.vertical.t_max_s)?;
        check_range("vertical.t_max_s", self.vertical.t_max_s, 0.0, 10.0, "0 < t_max_s <= 10")?;
        positive("vertical.i_max_pA", self.vertical.i_max_pA)?;
        super::error::within(
            "lateral.speed_nm_s",
            self.lateral.speed_nm_s,
            0.01,
            super::envelope::HARD_MAX_DRAG_SPEED_NM_S,
            "nm/s",
        )?;
        check_range("lateral.offset_factor", self.lateral.offset_factor, 0.0, 10.0, "0 <= offset_factor <= 10")?;
        check_range("moiety.length_nm", self.moiety.length_nm, MIN_MOIETY_NM, MAX_MOIETY_NM, "0.1 … 20 nm")?;
        check_range("moiety.width_nm", self.moiety.width_nm, MIN_MOIETY_NM, MAX_MOIETY_NM, "0.1 … 20 nm")?;
        if let Some(k) = self.moiety.keep_out_nm {
            check_range("moiety.keep_out_nm", k, 0.0, MAX_KEEP_OUT_NM, "0 … 10 nm (0: no keep-out)")?;
        }
        check_range_open("reward.k_move", self.reward.k_move, MAX_REWARD_SCALE, "0 < k_move <= 1000")?;
        check_range_open("reward.c_prec", self.reward.c_prec, MAX_REWARD_SCALE, "0 < c_prec <= 1000")?;
        check_range(
            "reward.lateral_penalty",
            self.reward.lateral_penalty,
            0.0,
            10.0,
            "0 <= lateral_penalty <= 10",
        )?;
        self.simulation.validate()?;

        // Refuse a table no machine here could hold before building anything per pair (a fine
        // v_step with mask "all" would otherwise enumerate billions of pairs).
        let n_states = d.len as u128 * phi.len as u128;
        let n_pos = x.len as u128 * y.len as u128;
        let ceiling =
            |n_pairs: u128| super::memory::check_table(n_states, n_pairs * n_pos, super::memory::physical_mib(), "this machine's physical memory");
        for mode in [Mode::Vertical, Mode::Lateral] {
            match self.mask.of(mode) {
                MaskFile::Pairs(p) => ceiling(p.len() as u128)?,
                MaskFile::Path(s) if s == "all" => ceiling(v.len as u128 * z.len as u128)?,
                _ => {}
            }
        }
        let states = StateSpace::new(d, phi);
        let space = |mode: Mode| -> Result<(ActionSpace, MaskOrigin), ConfigError> {
            let (mask_file, indexed) = self.mask_pairs(mode, &v, &z, base)?;
            ceiling(indexed.len() as u128)?;
            let (index, pairs): (Vec<usize>, Vec<VzPair>) = indexed.into_iter().unzip();
            let space = ActionSpace::new(v.clone(), z.clone(), y.clone(), x.clone(), Mask::new(pairs));
            Ok((space, (mask_file, index)))
        };
        let ((va, vo), (la, lo)) = (space(Mode::Vertical)?, space(Mode::Lateral)?);
        let actions_by_mode = [va, la];
        let mask_origin = [vo, lo];
        let actions = actions_by_mode[self.mode as usize].clone();
        let mut warnings = Vec::new();
        let (box_x, box_y) = (a.x_max_nm - a.x_min_nm, a.y_max_nm - a.y_min_nm);
        let m = &self.moiety;
        if box_x <= m.length_nm || box_y <= m.width_nm {
            warnings.push(format!(
                "the action box ({box_x} × {box_y} nm) is not larger than the moiety ({} × {} nm); the paper makes it larger by Δl, Δw on each side",
                m.length_nm, m.width_nm
            ));
        }
        if matches!(self.mask.of(Mode::Vertical), MaskFile::Pairs(p) if *p == benchmark_mask()) {
            warnings.push("mask: the paper's benchmark mask (35 pairs) is our assumption; the paper does not list its pairs".into());
        }
        if self.mode == Mode::Lateral
            && let Some(w) = lateral_mask_warning(&self.mask)
        {
            warnings.push(w);
        }
        Ok(Input {
            raw: self,
            path: None,
            states,
            actions,
            actions_by_mode,
            warnings,
            mask_origin,
        })
    }

    /// Resolves a mode's mask into grid pairs, checking each lies on the (v, z) grid. Errors about
    /// a mask file name that file and the pair's index in its `pairs`.
    fn mask_pairs(&self, mode: Mode, v: &Grid, z: &Grid, base: &Path) -> Result<(Option<PathBuf>, IndexedPairs), ConfigError> {
        let mkey = self.mask.key(mode);
        match self.mask.of(mode) {
            MaskFile::PerMode(_) => Err(ConfigError::message(
                &mkey,
                "a per-mode mask names one mask per mode, not another per-mode mask",
            )),
            MaskFile::Pairs(p) => Ok((None, grid_pairs(p.iter().copied().enumerate(), &mkey, v, z)?)),
            MaskFile::Path(s) if s == "all" => {
                let all = (0..v.len).flat_map(|i| (0..z.len).map(move |j| VzPair { v: i, z: j }));
                Ok((None, all.enumerate().collect()))
            }
            MaskFile::Path(s) if s == crate::config::mask_file::BUILTIN_SIM_LATERAL => {
                let list = crate::config::mask_file::moved_pairs_indexed_in(crate::config::mask_file::SIM_LATERAL_JSON)
                    .map_err(|e| ConfigError::message(&mkey, e))?;
                Ok((None, grid_pairs(list.into_iter(), &format!("{mkey} ({s})"), v, z)?))
            }
            MaskFile::Path(s) if s.starts_with("builtin:") => Err(ConfigError::field(
                &mkey,
                s,
                &format!(
                    "the built-in mask `{}`, \"all\", pairs or a mask.json path",
                    crate::config::mask_file::BUILTIN_SIM_LATERAL
                ),
            )),
            MaskFile::Path(s) => {
                super::error::path_text("mask", s)?;
                let path = base.join(s);
                let in_mask = |e: ConfigError| e.in_file(&path);
                let list = crate::config::mask_file::moved_pairs_indexed(&path).map_err(|e| in_mask(ConfigError::message(&mkey, e)))?;
                Ok((Some(path.clone()), grid_pairs(list.into_iter(), "pairs", v, z).map_err(in_mask)?))
            }
        }
    }
}

/// Mask pairs with their index in the list they were written in.
type IndexedPairs = Vec<(usize, VzPair)>;

/// Grid indices of `(index, [v_mV, z_nm])` pairs; `key` names the list in errors (`mask[k]`).
fn grid_pairs(list: impl Iterator<Item = (usize, [f64; 2])>, key: &str, v: &Grid, z: &Grid) -> Result<IndexedPairs, ConfigError> {
    let mut out = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for (k, [vm, zn]) in list {
        let key = format!("{key}[{k}]");
        let vi = v.index_of(vm).ok_or_else(|| {
            ConfigError::field(
                &key,
                format!("[{vm}, {zn}]"),
                &format!("v on the action_space v grid ({} … {} mV step {})", v.min, v.last(), v.step),
            )
        })?;
        let zi = z.index_of(zn).ok_or_else(|| {
            ConfigError::field(
                &key,
                format!("[{vm}, {zn}]"),
                &format!("z on the action_space z grid ({} … {} nm step {})", z.min, z.last(), z.step),
            )
        })?;
        let p = VzPair { v: vi, z: zi };
        if !seen.insert((vi, zi)) {
            return Err(ConfigError::field(&key, format!("[{vm}, {zn}]"), "each pair once"));
        }
        out.push((k, p));
    }
    if out.is_empty() {
        return Err(ConfigError::message("mask", "no (v, z) pair is allowed: the action space is empty"));
    }
    Ok(out)
}
