//! The landing prediction: nothing known, one action's two clusters, neighbours on the grid,
//! drags aimed at another goal, the cap.

use super::*;
use crate::config::input::{Input, InputFile, Mode};
use std::path::Path;

fn input() -> Input {
    InputFile::default().validate(Path::new(".")).unwrap()
}

fn act(v_mv: f64, z_nm: f64, x_nm: f64, y_nm: f64) -> Action {
    Action { v_mv, z_nm, x_nm, y_nm }
}

fn close(a: (f64, f64), b: (f64, f64), tol: f64) -> bool {
    (a.0 - b.0).abs() <= tol && (a.1 - b.1).abs() <= tol
}

#[test]
fn nothing_known_predicts_where_it_was() {
    let l = Landings::new(input().actions_for(Mode::Vertical), false);
    assert!(l.is_empty());
    assert_eq!(l.predict(&act(800.0, 0.2, 0.5, 0.5), (3.0, 0.0), 0.0, 1.0), (0.0, 0.0));
}

#[test]
fn the_larger_cluster_wins_and_is_centred() {
    let mut l = Landings::new(input().actions_for(Mode::Vertical), false);
    let a = act(800.0, 0.2, 1.0, 0.5);
    // Moved to about (1.6, 0.6) three times, stayed twice: the frame goes where it moved.
    for d in [(1.5, 0.5), (1.7, 0.7), (1.6, 0.6)] {
        l.record(&a, (4.0, 0.0), d);
    }
    for _ in 0..2 {
        l.record(&a, (4.0, 0.0), (0.0, 0.0));
    }
    let p = l.predict(&a, (2.0, 1.0), 0.0, 0.5);
    assert!(close(p, (1.6, 0.6), 1e-5), "{p:?}");
    // With a square wide enough for both clusters, its centre lies between them, holding all.
    let p = l.predict(&a, (2.0, 1.0), 0.0, 1.0);
    assert!(close(p, (0.85, 0.35), 1e-5), "{p:?}");
}

#[test]
fn near_actions_count_far_ones_do_not() {
    let mut l = Landings::new(input().actions_for(Mode::Vertical), false);
    // One grid step away in x (0.25 nm): it counts.
    l.record(&act(800.0, 0.2, 0.75, 0.5), (4.0, 0.0), (1.0, 1.0));
    assert!(close(l.predict(&act(800.0, 0.2, 1.0, 0.5), (4.0, 0.0), 0.0, 0.3), (1.0, 1.0), 1e-6));
    // Four steps away in v (400 mV): it does not.
    assert_eq!(l.predict(&act(400.0, 0.2, 0.75, 0.5), (4.0, 0.0), 0.0, 0.3), (0.0, 0.0));
    // A nearer action outweighs a farther one that disagrees.
    l.record(&act(800.0, 0.1, 1.0, 0.5), (4.0, 0.0), (-1.0, -1.0));
    l.record(&act(800.0, 0.2, 1.0, 0.5), (4.0, 0.0), (-1.2, -1.0));
    let p = l.predict(&act(800.0, 0.2, 1.0, 0.5), (4.0, 0.0), 0.0, 0.3);
    assert!(close(p, (-1.1, -1.0), 1e-5), "{p:?}");
}

#[test]
fn a_drag_that_followed_lands_beside_the_new_goal() {
    let mut l = Landings::new(input().actions_for(Mode::Lateral), true);
    let a = act(600.0, 0.2, 0.25, 0.0);
    // Aimed at (3, 0): the drag ended at (3.25, 0) and the moiety landed at (3.2, 0.1).
    l.record(&a, (3.0, 0.0), (3.2, 0.1));
    // Aimed at (0, 2): it is expected at (0.25, 2) + (−0.05, 0.1).
    let p = l.predict(&a, (0.0, 2.0), 0.0, 0.5);
    assert!(close(p, (0.2, 2.1), 1e-5), "{p:?}");
    // A drag that left it where it was predicts that for any goal.
    let mut l = Landings::new(input().actions_for(Mode::Lateral), true);
    l.record(&a, (3.0, 0.0), (0.02, -0.01));
    assert!(close(l.predict(&a, (0.0, 2.0), 0.0, 0.5), (0.02, -0.01), 1e-6));
}

#[test]
fn the_square_is_the_lab_frame_s() {
    let mut l = Landings::new(input().actions_for(Mode::Vertical), false);
    let a = act(800.0, 0.2, 1.0, 0.5);
    // Moiety frame (1, 0) and (0, 1): a square of half 0.5 cannot hold both there, but turned by
    // 45° they lie at (0.71, 0.71) and (−0.71, 0.71) in the lab: still not (1.41 apart in x) …
    l.record(&a, (4.0, 0.0), (1.0, 0.0));
    l.record(&a, (4.0, 0.0), (0.0, 1.0));
    l.record(&a, (4.0, 0.0), (0.0, 1.0));
    let p = l.predict(&a, (4.0, 0.0), 45.0, 0.5);
    let h = std::f64::consts::FRAC_1_SQRT_2;
    assert!(close(p, (-h, h), 1e-5), "{p:?}");
    // … and turned by 90° they lie at (0, 1) and (−1, 0): a square of half 0.5 holds both,
    // one of half 0.4 only the heavier.
    assert!(close(l.predict(&a, (4.0, 0.0), 90.0, 0.5), (-0.5, 0.5), 1e-5));
    assert!(close(l.predict(&a, (4.0, 0.0), 90.0, 0.4), (-1.0, 0.0), 1e-5));
}

#[test]
fn keeps_the_most_recent_and_refuses_non_finite() {
    let mut l = Landings::new(input().actions_for(Mode::Vertical), false);
    let a = act(800.0, 0.2, 1.0, 0.5);
    l.record(&a, (1.0, 0.0), (f64::NAN, 0.0));
    assert!(l.is_empty());
    for _ in 0..KEPT {
        l.record(&a, (1.0, 0.0), (1.0, 0.0));
    }
    for _ in 0..KEPT {
        l.record(&a, (1.0, 0.0), (-1.0, 0.0));
    }
    assert_eq!(l.len(), KEPT);
    assert!(close(l.predict(&a, (1.0, 0.0), 0.0, 0.3), (-1.0, 0.0), 1e-6));
}
