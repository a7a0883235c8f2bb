//! The statistics and the selection, from their definitions.

use super::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

#[test]
fn prediction_is_the_shrunk_mean_distance() {
    let mut e = Effects::new(3, 4);
    let (gx, gy) = (3.0f32, 4.0f32);
    assert_eq!(e.predict(0, gx, gy), 5.0, "no effect seen: nothing happens");
    e.observe(0, 3.0, 0.0, 0.0); // leaves (0, 4): distance 4
    e.observe(0, 0.0, 0.0, 0.0); // stays: 5
    let want = (PRIOR * 5.0 + 4.0 + 5.0) / (PRIOR + 2.0);
    assert!((e.predict(0, gx, gy) - want).abs() < 1e-6);
}

#[test]
fn the_window_forgets_the_oldest_effect() {
    let mut e = Effects::new(1, 2);
    e.observe(0, 1.0, 0.0, 0.0);
    e.observe(0, 2.0, 0.0, 0.0);
    e.observe(0, 3.0, 0.0, 60.0);
    let mut xs: Vec<f32> = e.held(0).iter().map(|s| s[0]).collect();
    xs.sort_by(f32::total_cmp);
    assert_eq!(xs, [2.0, 3.0]);
    assert_eq!(e.tries(0), 3);
}

#[test]
fn greedy_prefers_the_action_that_reliably_helps() {
    let mut e = Effects::new(3, 8);
    // Action 0 moved 1 nm towards the goal once; action 1 moved 0.8 nm four times; 2 never moved.
    e.observe(0, 1.0, 0.0, 0.0);
    for _ in 0..4 {
        e.observe(1, 0.8, 0.0, 0.0);
        e.observe(2, 0.0, 0.0, 0.0);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut buf = Vec::new();
    assert_eq!(e.greedy(5.0, 0.0, 0.0, &|_| true, &mut rng, &mut buf), Some(1));
    // The other way the helpful actions hurt: nothing helps, so an untried or not ruled-out one.
    let a = e.greedy(-5.0, 0.0, 0.0, &|_| true, &mut rng, &mut buf).unwrap();
    assert!(a == 0 || a == 1, "{a}: 2 is ruled out");
    assert!(e.ruled_out(2) && !e.ruled_out(0) && !e.ruled_out(1));
    // A refused action is never chosen.
    assert_eq!(e.greedy(5.0, 0.0, 0.0, &|a| a != 1, &mut rng, &mut buf), Some(0));
    assert_eq!(e.greedy(5.0, 0.0, 0.0, &|_| false, &mut rng, &mut buf), None);
}

#[test]
fn exploration_tries_new_actions_first() {
    let mut e = Effects::new(4, 4);
    e.observe(0, 0.5, 0.0, 0.0);
    e.observe(2, 0.5, 0.0, 0.0);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut buf = Vec::new();
    for _ in 0..50 {
        let a = e.explore(&|_| true, &mut rng, &mut buf).unwrap();
        assert!(a == 1 || a == 3, "{a}");
    }
    e.observe(1, 0.0, 0.0, 0.0);
    e.observe(3, 0.0, 0.0, 0.0);
    assert_eq!(e.explore(&|a| a != 0, &mut rng, &mut buf).map(|a| a != 0), Some(true));
}

#[test]
fn lateral_effects_are_landings_relative_to_the_goal() {
    let mut e = Effects::new(2, 4).goal_relative(true);
    // Aimed at a goal 3 nm ahead, action 0 landed 0.1 nm past it; action 1 did not move.
    e.observe_for(0, (3.0, 0.0), 3.1, 0.0, 0.0);
    e.observe_for(1, (3.0, 0.0), 0.01, 0.0, 0.0);
    // For a goal 4 nm to the side, the landing is still 0.1 nm from the goal, not 3.1 nm away.
    let want = (PRIOR * 4.0 + 0.1) / (PRIOR + 1.0);
    assert!((e.predict(0, 0.0, 4.0) - want).abs() < 1e-5, "{}", e.predict(0, 0.0, 4.0));
    assert!((e.predict(1, 0.0, 4.0) - 4.0).abs() < 1e-6, "an unmoved drag predicts no progress");
    // Goal-free effects would have predicted the 3.1 nm displacement.
    let mut plain = Effects::new(1, 4);
    plain.observe_for(0, (3.0, 0.0), 3.1, 0.0, 0.0);
    assert!(plain.predict(0, 0.0, 4.0) > 3.0);
    for _ in 0..RULE_OUT_AFTER {
        e.observe_for(1, (3.0, 0.0), 0.0, 0.0, 0.0);
    }
    assert!(e.ruled_out(1) && !e.ruled_out(0));
}

#[test]
fn after_a_tip_change_old_effects_are_a_hint_and_ruled_out_actions_reopen() {
    let mut e = Effects::new(2, 8);
    for _ in 0..6 {
        e.observe(0, 1.0, 0.0, 0.0);
        e.observe(1, 0.0, 0.0, 0.0);
    }
    let before = e.predict(0, 3.0, 0.0);
    assert!((before - (PRIOR * 3.0 + 6.0 * 2.0) / (PRIOR + 6.0)).abs() < 1e-5, "{before}");
    assert!(e.ruled_out(1));
    e.tip_changed_at(e.clock());
    let hint = e.predict(0, 3.0, 0.0);
    let want = (PRIOR * 3.0 + OLD_WEIGHT * 6.0 * 2.0) / (PRIOR + OLD_WEIGHT * 6.0);
    assert!(
        (hint - want).abs() < 1e-5 && hint < 3.0 && hint > before,
        "{hint}: still a hint, a weak one"
    );
    assert!(!e.ruled_out(1), "ruled out by the old tip: open again");
    assert_eq!((e.fresh(0), e.fresh(1)), (0, 0));
    // What the action does now soon outweighs what it did.
    for _ in 0..3 {
        e.observe(0, 0.0, 0.0, 0.0);
    }
    assert!(e.predict(0, 3.0, 0.0) > 2.8, "{}", e.predict(0, 3.0, 0.0));
    for _ in 0..RULE_OUT_AFTER {
        e.observe(1, 0.02, -0.03, 1.0);
    }
    assert!(e.ruled_out(1), "moves within the detection noise are not moves");
}

#[test]
fn after_a_tip_change_exploration_draws_the_move_rates() {
    use crate::config::input::{Input, Mode};
    use rand_distr::{Distribution, StandardNormal};
    let space = Input::paper().actions_for(Mode::Vertical).clone();
    let n = space.n_pos();
    let mut e = Effects::new(space.len(), WINDOW).by_position(&space);
    // Tip positions 0 (a corner), 60 (the centre) and 120 (the far corner) are more than 0.75 nm
    // apart: they share no counts. Before the change actions 0 and n + 60 moved the moiety 1 nm
    // along x, action 120 1.2 nm, 4 times each.
    for _ in 0..4 {
        e.observe(0, 1.0, 0.0, 0.0);
        e.observe(n + 60, 1.0, 0.0, 0.0);
        e.observe(120, 1.2, 0.0, 0.0);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut buf = Vec::new();
    let zeros = vec![0.0f32; n];
    let greedy = |e: &Effects, rng: &mut ChaCha8Rng, buf: &mut Vec<usize>| e.greedy(2.0, 0.0, 0.0, &|_| true, rng, buf);
    // Before any change nothing is drawn: the greedy choice.
    assert!(!e.samples_rates());
    let wild: Vec<f32> = (0..n).map(|k| if k == 60 { -3.0 } else { 3.0 }).collect();
    assert_eq!(
        e.explore_sampled(2.0, 0.0, &wild, &|_| true, &mut rng, &mut buf),
        greedy(&e, &mut rng, &mut buf)
    );
    e.tip_changed_at(e.clock());
    assert!(e.samples_rates());
    // Since the change: action 0 moved 16 times in 20 (a rate well known), n + 60 once in once
    // (a rate hardly known), 120 never in 20.
    for k in 0..20 {
        e.observe(0, if k % 5 == 0 { 0.0 } else { 1.0 }, 0.0, 0.0);
        e.observe(120, 0.0, 0.0, 0.0);
    }
    e.observe(n + 60, 1.0, 0.0, 0.0);
    // Draws of 0 give the greedy choice (without a bonus).
    let want = greedy(&e, &mut rng, &mut buf);
    assert_eq!(e.explore_sampled(2.0, 0.0, &zeros, &|_| true, &mut rng, &mut buf), want);
    // Drawn rates: both promising actions are tried (their E d' are 1.22 and 1.24 nm, n + 60's
    // rate 0.94 ± 0.14), the one that stopped moving never.
    let mut chosen = [0usize; 3];
    for _ in 0..400 {
        let draws: Vec<f32> = (0..n).map(|_| StandardNormal.sample(&mut rng)).collect();
        match e.explore_sampled(2.0, 0.0, &draws, &|_| true, &mut rng, &mut buf) {
            Some(0) => chosen[0] += 1,
            Some(a) if a == n + 60 => chosen[1] += 1,
            Some(120) => chosen[2] += 1,
            other => panic!("{other:?}: an action never tried since or before the change"),
        }
    }
    assert!(chosen[0] >= 40 && chosen[1] >= 40 && chosen[2] == 0, "{chosen:?} (greedy: {want:?})");
    // Draws of the wrong length are not used.
    assert_eq!(e.explore_sampled(2.0, 0.0, &wild[..5], &|_| true, &mut rng, &mut buf), want);
}

#[test]
fn after_a_tip_change_a_rotation_alone_is_not_a_move() {
    use crate::config::input::{Input, Mode};
    let space = Input::paper().actions_for(Mode::Vertical).clone();
    let n = space.n_pos();
    let mut e = Effects::new(space.len(), WINDOW).by_position(&space);
    // Before the change action n + 5 shifted the moiety 1 nm along x, 6 times.
    for _ in 0..6 {
        e.observe(n + 5, 1.0, 0.0, 0.0);
    }
    e.tip_changed_at(e.clock());
    // Since then it only turns it (60°, in place), 8 times: for the distance to the goal that is
    // nothing, so the prediction for a goal 3 nm along x is close to "nothing happens" (2.91 nm).
    // Counted as moves, the rotations kept the old shifts' promise: 2.62 nm.
    for _ in 0..8 {
        e.observe(n + 5, 0.0, 0.0, 60.0);
    }
    let d = e.predict(n + 5, 3.0, 0.0);
    assert!(d > 2.85, "{d}");
    // Still not ruled out: it does something.
    assert!(!e.ruled_out(n + 5));
}
