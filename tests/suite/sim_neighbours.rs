//! The simulator's neighbour response (docs/simulator.md, "Neighbours"): a pulse moves the moiety
//! nearest the tip, a drag the one on its line nearest its middle, and only a moiety on the tip
//! is put back by a build's redeposit.

use crate::sim_species::pulse_at;
use mamstm::config::input::Input;
use mamstm::config::settings::Settings;
use mamstm::geom::Pose;
use mamstm::instrument::sim::SimInstrument;
use mamstm::instrument::{DragSpec, Instrument};
use mamstm::session::simulated::sim_instrument_species;
use mamstm::sim::contact::{Footprint, contact_nm};

/// Two moieties of one species that move only with the tip at (0.5, 0.5) in their frame (σ_fix
/// 0.01 nm, no noise) and follow drags from 600 mV; no drops, no release scatter.
fn two(a: (f64, f64), b: (f64, f64)) -> SimInstrument {
    let mut i = Input::paper();
    let s = &mut i.raw.simulation;
    (s.fixed_points_nm, s.sigma_fix_nm, s.sigma_noise_nm) = (vec![[0.5, 0.5]], 0.01, 0.0);
    (s.lateral.v_move_at_z0_mV, s.lateral.v_move_slope_mV_per_nm) = (600.0, 0.0);
    (s.lateral.drop_probability, s.lateral.release_sigma_nm) = (0.0, 0.0);
    sim_instrument_species(&[&i], &Settings::default(), &[(a, 0), (b, 0)], 3, false)
}

fn at(sim: &SimInstrument, k: usize) -> (f64, f64) {
    let p = sim.handle().world().moieties[k].pose;
    (p.x, p.y)
}

fn close(a: (f64, f64), b: (f64, f64)) -> bool {
    (a.0 - b.0).hypot(a.1 - b.1) < 1e-9
}

fn run<F: std::future::Future>(f: F) -> F::Output {
    tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap().block_on(f)
}

#[test]
fn a_pulse_moves_the_moiety_nearest_the_tip() {
    // Both along x, so A's hop to (0.4, 0.4) ends 1.6 nm from B, short of touching end to end.
    let mut sim = two((0.0, 0.0), (1.6, 0.0));
    // (2.1, 0.5) is B's fixed point and 2.16 nm from A: B hops by (0.4, 0.4), A stays.
    pulse_at(&mut sim, (2.1, 0.5));
    assert!(close(at(&sim, 1), (2.0, 0.4)), "B at {:?}", at(&sim, 1));
    assert!(close(at(&sim, 0), (0.0, 0.0)), "A at {:?}", at(&sim, 0));
    // (0.5, 0.5) is A's fixed point, 0.71 nm from A and 1.50 nm from B: A hops.
    pulse_at(&mut sim, (0.5, 0.5));
    assert!(close(at(&sim, 0), (0.4, 0.4)), "A at {:?}", at(&sim, 0));
    assert!(close(at(&sim, 1), (2.0, 0.4)), "B at {:?}", at(&sim, 1));
    // A tip at A's fixed point but nearer B (B at 0.3 nm from it) moves B, by B's own frame.
    let mut sim = two((0.0, 0.0), (0.7, 0.3));
    pulse_at(&mut sim, (0.5, 0.5));
    assert!(close(at(&sim, 0), (0.0, 0.0)), "A at {:?}", at(&sim, 0));
    assert!(close(at(&sim, 1), (0.7, 0.3)), "B, off its fixed point, stays: {:?}", at(&sim, 1));
}

#[test]
fn a_drag_moves_the_moiety_on_its_line_nearest_its_middle() {
    let mut sim = two((0.0, 0.0), (2.0, 0.3));
    let d = DragSpec {
        approach_nm: 0.1,
        bias_mv: 900.0,
        start_nm: (-1.0, 0.0),
        end_nm: (4.0, 0.0),
        speed_nm_s: 100.0,
    };
    run(async { sim.drag(d).await.unwrap() });
    // B lies 0.3 nm off the line, 0.58 nm from its middle (1.5, 0); A 1.5 nm from it.
    assert!(close(at(&sim, 1), (4.0, 0.0)), "B at {:?}", at(&sim, 1));
    assert!(close(at(&sim, 0), (0.0, 0.0)), "A at {:?}", at(&sim, 0));
    // A neighbour 1.2 nm off the line is not touched.
    let mut sim = two((0.0, 0.0), (2.5, 1.2));
    run(async { sim.drag(DragSpec { end_nm: (3.0, 0.0), ..d }).await.unwrap() });
    assert!(close(at(&sim, 1), (2.5, 1.2)), "B at {:?}", at(&sim, 1));
    assert!(close(at(&sim, 0), (3.0, 0.0)), "A at {:?}", at(&sim, 0));
}

#[test]
fn only_a_moiety_on_the_tip_is_put_back_by_position() {
    let sim = two((0.0, 0.0), (5.0, 0.0));
    let h = sim.handle();
    let there = Pose {
        x: 1.0,
        y: 1.0,
        theta_deg: 0.0,
    };
    assert!(!h.redeposit_lifted(there), "nothing is on the tip");
    assert!(close(at(&sim, 0), (0.0, 0.0)) && close(at(&sim, 1), (5.0, 0.0)), "nothing moved");
    h.world().moieties[1].on_surface = false;
    assert!(h.redeposit_lifted(there));
    assert!(close(at(&sim, 1), (1.0, 1.0)) && h.world().moieties[1].on_surface);
    assert!(close(at(&sim, 0), (0.0, 0.0)), "the block on the surface stays");
}

#[test]
fn a_hop_stops_where_it_touches_another_moiety() {
    // A hops by (0.4, 0.4) towards B at (1.05, 1.05) (0.78 nm from the tip, A 0.71 nm). Both are
    // 1.5 × 1.0 nm ellipses; A stops where they touch along the line joining them, its centre
    // as far from B's as the two reach towards each other — more than their width, 1.0 nm,
    // as neither lies side-on to the other.
    let mut sim = two((0.0, 0.0), (1.05, 1.05));
    pulse_at(&mut sim, (0.5, 0.5));
    let handle = sim.handle();
    let world = handle.world();
    let foot = |k: usize| {
        let m = &world.moieties[k];
        Footprint {
            pose: m.pose,
            length_nm: m.length_nm,
            width_nm: m.width_nm,
            isotropic: m.isotropic,
        }
    };
    let (a, b) = (foot(0), foot(1));
    let gap = (a.pose.x - 1.05).hypot(a.pose.y - 1.05);
    let touch = contact_nm(&a, &b);
    assert!(
        (gap - touch).abs() < 1e-6,
        "A at {:?}, {gap:.4} nm from B, touching at {touch:.4}",
        a.pose
    );
    assert!(
        touch > 1.05,
        "A turned {:.1}°, B {:.1}°: touching at {touch:.3} nm",
        a.pose.theta_deg,
        b.pose.theta_deg
    );
    assert!((a.pose.x - a.pose.y).abs() < 1e-12 && a.pose.x > 0.0, "on its way: {:?}", a.pose);
    assert!(gap < 1.05f64.hypot(1.05) - 0.1, "it moved: {:?}", a.pose);
    assert!((b.pose.x, b.pose.y) == (1.05, 1.05), "B stays");
}
