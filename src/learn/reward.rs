//! Rewards (paper section 1.1.3; our definitions, docs/method.md).
//!
//! a_max = max(|x_min|, |x_max|, |y_min|, |y_max|); d_t before, d_{t+1} after, Δd = d_t − d_{t+1}.
//! - vertical: r = tanh(k_move · Δd / a_max) + max(0, 1 − d_{t+1} / (c_prec · a_max))
//! - lateral:  r = max(0, 1 − d_{t+1} / (c_prec · a_max)) − penalty · d_{t+1} / a_max

use crate::config::input::{Input, Mode};

/// A reward function for one mode, evaluated in f32 (the Q-table's precision).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reward {
    mode: Mode,
    k_over_a: f32,
    inv_prec: f32,
    penalty_over_a: f32,
}

/// tanh in f32 with |error| < 3e-7 (Eigen's rational approximation), vectorisable and the same
/// in every code path that computes rewards.
#[inline(always)]
pub fn tanh_f32(x: f32) -> f32 {
    let x = x.clamp(-7.905_311, 7.905_311);
    let x2 = x * x;
    let p = x2
        * (x2 * (x2 * (x2 * (x2 * (x2 * -2.760_768_5e-16 + 2.000_188e-13) + -8.604_672e-11) + 5.122_297e-8) + 1.485_722_4e-5) + 6.372_619_3e-4)
        + 4.893_524_6e-3;
    let q = x2 * (x2 * (x2 * 1.198_258_4e-6 + 1.185_347_1e-4) + 2.268_434_6e-3) + 4.893_525e-3;
    x * p / q
}

impl Reward {
    /// The reward of `mode` with the shape parameters of `input`.
    pub fn new(input: &Input, mode: Mode) -> Self {
        let a = input.a_max_nm();
        let r = &input.raw.reward;
        Self {
            mode,
            k_over_a: (r.k_move / a) as f32,
            inv_prec: (1.0 / (r.c_prec * a)) as f32,
            penalty_over_a: (r.lateral_penalty / a) as f32,
        }
    }

    /// Precision term: positive only within c_prec · a_max of the goal.
    #[inline(always)]
    pub fn precision(&self, d_next: f32) -> f32 {
        (1.0 - d_next * self.inv_prec).max(0.0)
    }

    /// The vertical reward tanh(k Δd / a_max) + R_prec(d_{t+1}).
    #[inline(always)]
    pub fn vertical(&self, d_t: f32, d_next: f32) -> f32 {
        tanh_f32(self.k_over_a * (d_t - d_next)) + self.precision(d_next)
    }

    /// The lateral reward R_prec(d_{t+1}) − penalty · d_{t+1} / a_max.
    #[inline(always)]
    pub fn lateral(&self, d_next: f32) -> f32 {
        self.precision(d_next) - self.penalty_over_a * d_next
    }

    /// r(d_t, d_{t+1}) in nm.
    #[inline(always)]
    pub fn value(&self, d_t: f32, d_next: f32) -> f32 {
        match self.mode {
            Mode::Vertical => self.vertical(d_t, d_next),
            Mode::Lateral => self.lateral(d_next),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn tanh_is_accurate() {
        for k in -2000..=2000 {
            let x = k as f32 * 0.005;
            assert!((tanh_f32(x) - x.tanh()).abs() < 3e-7, "x={x}");
        }
        assert_eq!(tanh_f32(100.0), tanh_f32(7.905_311));
        assert!((tanh_f32(100.0) - 1.0).abs() < 1e-6);
    }

    fn rv() -> Reward {
        Reward::new(&Input::paper(), Mode::Vertical)
    }

    #[test]
    fn vertical_reward_values() {
        let r = rv();
        // Moving 1.25 nm closer from far away: tanh(1) ≈ 0.7616, no precision term.
        assert!((r.value(4.0, 2.75) - 1.0f32.tanh()).abs() < 1e-6);
        // Reaching the goal exactly from 1 nm: tanh(0.8) + 1.
        assert!((r.value(1.0, 0.0) - (0.8f32.tanh() + 1.0)).abs() < 1e-6);
        assert!(r.value(2.0, 3.0) < 0.0);
    }

    #[test]
    fn lateral_reward_values() {
        let r = Reward::new(&Input::paper(), Mode::Lateral);
        assert!((r.value(0.0, 1.25) - (-0.25)).abs() < 1e-6);
        assert!((r.value(0.0, 0.0) - 1.0).abs() < 1e-6);
    }

    proptest! {
        #[test]
        fn vertical_sign_follows_movement(d in 1.3f32..5.0, step in 0.01f32..1.0) {
            let r = rv();
            prop_assert!(r.value(d, d - step) > 0.0);
            prop_assert!(r.value(d, d + step) < 0.0);
        }

        #[test]
        fn closer_end_is_never_worse(d0 in 0.0f32..5.0, a in 0.0f32..6.0, b in 0.0f32..6.0) {
            let (near, far) = if a < b { (a, b) } else { (b, a) };
            for mode in [Mode::Vertical, Mode::Lateral] {
                let r = Reward::new(&Input::paper(), mode);
                prop_assert!(r.value(d0, near) >= r.value(d0, far));
            }
        }
    }
}
