//! Noticing a tip change from the model agent's own predictions (issue 24): each effect an action
//! has is scored against the effects it had before, and a CUSUM over the scores raises an alarm
//! when the world stops matching them.
//!
//! Score of effect e of action a, a log-likelihood ratio: ln q(e) − ln p₀(e).
//! - p₀, "the action does what it did": "still" (moved less than the detection noise) with the
//!   held share of stills, else a Gaussian kernel of width [`KERNEL_NM`] around each held moved
//!   effect of the same rotation sense; C = [`PRIOR_WEIGHT`] pseudo-effects of q keep it above 0.
//! - q, "the action does anything": still with probability ½, else a broad Gaussian of
//!   [`BROAD_NM`] around the moiety, any rotation sense equally likely.
//!
//! So a score is at most ln((n + C)/C) and an action that moves as it did scores well below 0.
//! CUSUM: S ← max(0, S + score); an alarm when S > [`THRESHOLD`], and the change is put where S
//! last left 0 (the CUSUM's own estimate of the change point).

/// A displacement below this counts as still: the detection's noise on real images, nm.
pub const STILL_NM: f32 = 0.1;
/// A rotation below this counts as none: the detection's angle noise, degrees (a real
/// molecule's rotation steps are 30–60°, the substrate's symmetry).
pub const STILL_DEG: f32 = 10.0;
/// Least width of the kernel around each held effect, nm (about the simulator's displacement
/// noise); wider where the held effects scatter more ([`kernel_nm`]).
pub const KERNEL_NM: f32 = 0.15;
/// Width of the "anything" alternative, nm.
pub const BROAD_NM: f32 = 1.0;
/// Pseudo-effects of the alternative in p₀.
pub const PRIOR_WEIGHT: f32 = 1.0;
/// Held effects an action needs before its effects are scored (fewer: its move rate is too
/// uncertain, and the agent picks the actions that looked lucky).
pub const MIN_HELD: usize = 8;
/// The alternative's move rate, as a share of the held one.
pub const SLOWER: f32 = 0.5;
/// CUSUM level of an alarm.
pub const THRESHOLD: f64 = 12.0;

/// Whether a held effect is "still": lateral effects carry a moved flag, vertical ones are
/// displacements and rotations measured on images.
pub fn still(e: &[f32; 3], goal_relative: bool) -> bool {
    if goal_relative {
        e[2] == 0.0
    } else {
        e[0].hypot(e[1]) < STILL_NM && e[2].abs() < STILL_DEG
    }
}

/// Rotation sense of an effect: −1, 0 or 1 (always 0 in lateral mode).
fn sense(e: &[f32; 3], goal_relative: bool) -> i8 {
    if goal_relative || e[2].abs() < STILL_DEG {
        0
    } else {
        e[2].signum() as i8
    }
}

/// A 2-D isotropic Gaussian density of width `s` at (dx, dy).
fn gauss2(dx: f32, dy: f32, s: f32) -> f32 {
    let two_s2 = 2.0 * s * s;
    (-(dx * dx + dy * dy) / two_s2).exp() / (std::f32::consts::PI * two_s2)
}

/// The score of effect `e` against an action's held effects (module doc); None with fewer than
/// [`MIN_HELD`] held or a non-finite effect.
pub fn score(held: &[[f32; 3]], e: &[f32; 3], goal_relative: bool) -> Option<f32> {
    if held.len() < MIN_HELD || !e.iter().all(|v| v.is_finite()) {
        return None;
    }
    let n = held.len() as f32;
    let moved = held.iter().filter(|h| !still(h, goal_relative)).count() as f32;
    // The move rate as held (Beta(1, 1) shrunk) against half of it: a tip that stopped moving
    // the moiety with this action.
    let p0 = (moved + 1.0) / (n + 2.0);
    let p1 = SLOWER * p0;
    if still(e, goal_relative) {
        return Some(((1.0 - p1) / (1.0 - p0)).ln());
    }
    // A move: less likely under the alternative, unless it went where this action never took the
    // moiety (one-sided: a move like the held ones is no evidence against a change).
    let s = sense(e, goal_relative);
    let q = gauss2(e[0], e[1], BROAD_NM) / 3.0;
    let like = |h: &&[f32; 3]| !still(h, goal_relative) && sense(h, goal_relative) == s;
    let width = kernel_nm(held.iter().filter(like));
    let near: f32 = held.iter().filter(like).map(|h| gauss2(e[0] - h[0], e[1] - h[1], width) / 3.0).sum();
    let pd = (near + PRIOR_WEIGHT * q) / (moved + PRIOR_WEIGHT);
    Some((p1 / p0).ln() + (q.ln() - pd.ln()).max(0.0))
}

/// The kernel width for these held effects: the rule-of-thumb bandwidth of a 2-D kernel density,
/// σ̂ · n^(−1/6), and never below [`KERNEL_NM`]. A fixed width made every action of a noisier
/// world "surprising" (twice the simulator's noise gave 8 false alarms per 10 000 manipulations).
fn kernel_nm<'a>(effects: impl Iterator<Item = &'a [f32; 3]> + Clone) -> f32 {
    let n = effects.clone().count() as f32;
    if n < 2.0 {
        return KERNEL_NM;
    }
    let (mx, my) = effects.clone().fold((0.0, 0.0), |(x, y), h| (x + h[0] / n, y + h[1] / n));
    let var = effects.map(|h| (h[0] - mx).powi(2) + (h[1] - my).powi(2)).sum::<f32>() / (2.0 * (n - 1.0));
    (var.sqrt() * n.powf(-1.0 / 6.0)).max(KERNEL_NM)
}

/// A raised alarm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Alarm {
    /// Effects observed when it was raised.
    pub at: u64,
    /// Effects observed when the change is estimated to have happened.
    pub since: u64,
    /// The CUSUM level that raised it.
    pub level: f64,
}

/// The sequential test over the scores.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Cusum {
    level: f64,
    /// Effects observed (scored or not).
    clock: u64,
    /// `clock` when the level was last 0.
    zero_at: u64,
}

impl Cusum {
    /// Takes one effect's score (None: not scored) and says whether it raised an alarm; the test
    /// starts again after one.
    pub fn step(&mut self, score: Option<f32>) -> Option<Alarm> {
        self.clock += 1;
        if let Some(s) = score {
            self.level = (self.level + s as f64).max(0.0);
        }
        if self.level == 0.0 {
            self.zero_at = self.clock;
        }
        (self.level > THRESHOLD).then(|| {
            let alarm = Alarm {
                at: self.clock,
                since: self.zero_at,
                level: self.level,
            };
            self.restart();
            alarm
        })
    }

    /// Starts the test again from now (after an alarm, or a change marked by the operator).
    pub fn restart(&mut self) {
        self.level = 0.0;
        self.zero_at = self.clock;
    }

    /// Effects observed.
    pub fn clock(&self) -> u64 {
        self.clock
    }

    /// The current level.
    pub fn level(&self) -> f64 {
        self.level
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_action_that_stops_moving_scores_high_and_one_that_goes_on_scores_low() {
        let moved = [[0.6f32, 0.2, 0.0]; 10];
        // Held 10 of 10 moved: p₀ = 11/12, the alternative half of it.
        let s_still = score(&moved, &[0.0, 0.0, 0.0], false).unwrap();
        assert!((s_still - (1.0f32 - 11.0 / 24.0).ln() + (1.0f32 / 12.0).ln()).abs() < 1e-5, "{s_still}");
        let s_same = score(&moved, &[0.65, 0.15, 0.0], false).unwrap();
        assert!((s_same - 0.5f32.ln()).abs() < 1e-5, "a move like the held ones: {s_same}");
        let s_elsewhere = score(&moved, &[-0.6, -0.2, 0.0], false).unwrap();
        assert!(s_elsewhere > 1.0, "{s_elsewhere}");
        let rotated = score(&moved, &[0.6, 0.2, 60.0], false).unwrap();
        assert!(rotated > 1.0, "a new rotation sense is a surprise: {rotated}");
        assert!(score(&moved[..MIN_HELD - 1], &[0.0; 3], false).is_none(), "too few held");
        assert!(score(&moved, &[f32::NAN, 0.0, 0.0], false).is_none());
        // Detection noise is not a move: a still action that stays still is no evidence, and one
        // that starts moving is not evidence of a tip that stopped moving it either.
        let stills = [[0.03f32, -0.02, 1.5]; 8];
        let s = score(&stills, &[-0.04, 0.05, -2.0], false).unwrap();
        assert!(s.abs() < 0.1, "{s}");
        // Lateral: the moved flag decides.
        let landed = [[0.1f32, 0.0, 1.0]; 9];
        assert!(score(&landed, &[0.0, 0.0, 0.0], true).unwrap() > 1.5);
    }

    #[test]
    fn the_cusum_alarms_on_a_run_of_surprises_and_estimates_where_it_began() {
        let mut c = Cusum::default();
        for _ in 0..100 {
            assert_eq!(c.step(Some(-1.0)), None);
            assert_eq!(c.step(None), None);
        }
        let mut alarm = None;
        for _ in 0..10 {
            alarm = alarm.or(c.step(Some(3.0)));
        }
        let a = alarm.expect("an alarm");
        assert_eq!((a.since, a.at), (200, 205));
        assert_eq!(c.level(), 0.0, "the test starts again");
    }
}
