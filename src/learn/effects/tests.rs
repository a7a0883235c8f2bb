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
        let a = e.explore(None, &|_| true, &mut rng, &mut buf).unwrap();
        assert!(a == 1 || a == 3, "{a}");
    }
    e.observe(1, 0.0, 0.0, 0.0);
    e.observe(3, 0.0, 0.0, 0.0);
    assert_eq!(e.explore(None, &|a| a != 0, &mut rng, &mut buf).map(|a| a != 0), Some(true));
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
fn after_a_tip_change_exploration_goes_to_the_least_tried_positions_and_aims() {
    use crate::config::input::{Input, Mode};
    let space = Input::paper().actions_for(Mode::Vertical).clone();
    let n = space.n_pos();
    let mut e = Effects::new(space.len(), 8).by_position(&space);
    // Before the change: action n + 60 (tip position 60, the centre) moved the moiety 1 nm along
    // x, action 60 1 nm along y.
    for _ in 0..4 {
        e.observe(n + 60, 1.0, 0.0, 0.0);
        e.observe(60, 0.0, 1.0, 0.0);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut buf = Vec::new();
    // Before any change exploration draws the untried actions, as always.
    let a = e.explore(Some((2.0, 0.0)), &|_| true, &mut rng, &mut buf).unwrap();
    assert!(a != 60 && a != n + 60 && buf.len() == space.len() - 2, "{a}, {} in the set", buf.len());
    e.tip_changed_at(e.clock());
    // Since the change only the edge of the box was tried: the 3 × 3 positions round the centre
    // are the least tried (the edges' counts reach 0.75 nm in), and of their actions exploration
    // takes the one whose moves bring the goal closer.
    let edge = |p: usize| matches!(p % 11, 0 | 10) || matches!(p / 11, 0 | 10);
    for p in (0..n).filter(|&p| edge(p)) {
        e.observe(p, 0.0, 0.0, 0.0);
    }
    for _ in 0..20 {
        assert_eq!(e.explore(Some((2.0, 0.0)), &|_| true, &mut rng, &mut buf), Some(n + 60));
        assert_eq!(e.explore(Some((0.0, 2.0)), &|_| true, &mut rng, &mut buf), Some(60));
    }
    // A goal no held move helps: any action round the centre may be drawn.
    e.explore(Some((-2.0, -2.0)), &|_| true, &mut rng, &mut buf);
    let central = |a: usize| (4..=6).contains(&(a % n % 11)) && (4..=6).contains(&(a % n / 11));
    assert_eq!(buf.len(), 9 * space.mask.pairs.len(), "{buf:?}");
    assert!(buf.iter().all(|&a| central(a)));
}
