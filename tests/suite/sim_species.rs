//! The simulator with building blocks of several species: every pulse and drag acts by the
//! response model of the species of the moiety under the tip (`session::simulated::sim_instrument_species`).

use mamstm::config::input::Input;
use mamstm::config::settings::Settings;
use mamstm::instrument::sim::SimInstrument;
use mamstm::instrument::{DragSpec, Instrument, PulseSpec};
use mamstm::session::simulated::{sim_instrument, sim_instrument_species};

/// A species whose pulses move it only with the tip at `fixed` (moiety frame, σ_fix 0.01 nm,
/// no noise) and whose drags move it from `v_move` mV up; no drops, no release scatter.
fn species(fixed: [f64; 2], v_move: f64, size_nm: f64, isotropic: bool) -> Input {
    let mut i = Input::paper();
    let s = &mut i.raw.simulation;
    (s.fixed_points_nm, s.sigma_fix_nm, s.sigma_noise_nm) = (vec![fixed], 0.01, 0.0);
    (s.lateral.v_move_at_z0_mV, s.lateral.v_move_slope_mV_per_nm) = (v_move, 0.0);
    (s.lateral.drop_probability, s.lateral.release_sigma_nm) = (0.0, 0.0);
    i.raw.moiety.length_nm = size_nm;
    i.raw.moiety.width_nm = size_nm.min(i.raw.moiety.width_nm);
    i.raw.moiety.isotropic = isotropic;
    i
}

const MOLECULE: (f64, f64) = (0.0, 0.0);
const ADATOM: (f64, f64) = (10.0, 0.0);

/// Species 0 a molecule (moves with the tip at (0.5, 0.5), drags from 600 mV), species 1 an
/// adatom (tip at (−1, −1), drags from 100 mV); the molecule at the origin, the adatom at x = 10 nm.
fn world() -> SimInstrument {
    let (mol, atom) = (species([0.5, 0.5], 600.0, 1.5, false), species([-1.0, -1.0], 100.0, 0.7, true));
    sim_instrument_species(&[&mol, &atom], &Settings::default(), &[(MOLECULE, 0), (ADATOM, 1)], 5, false)
}

fn at(sim: &SimInstrument, k: usize) -> (f64, f64) {
    let p = sim.handle().world().moieties[k].pose;
    (p.x, p.y)
}

/// One 600 mV pulse at 0.1 nm approach with the tip at `tip` (lab, nm); also sim_neighbours'.
pub(crate) fn pulse_at(sim: &mut SimInstrument, tip: (f64, f64)) {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    rt.block_on(async {
        sim.move_tip(tip, 100.0).await.unwrap();
        let p = PulseSpec {
            approach_nm: 0.1,
            bias_mv: 600.0,
            duration_s: 0.1,
            i_max_pa: 1e9,
        };
        sim.pulse(p).await.unwrap();
    });
}

fn close(a: (f64, f64), b: (f64, f64)) -> bool {
    (a.0 - b.0).hypot(a.1 - b.1) < 1e-9
}

#[test]
fn blocks_take_the_geometry_and_species_of_their_input() {
    let sim = world();
    let w = sim.handle().world().moieties.clone();
    assert_eq!((w[0].species, w[1].species), (0, 1));
    assert!(!w[0].isotropic && w[0].length_nm == 1.5);
    assert!(w[1].isotropic && w[1].width_nm == 0.7 && w[1].length_nm == 0.7);
    assert!(close(at(&sim, 0), MOLECULE) && close(at(&sim, 1), ADATOM));
}

#[test]
fn a_pulse_acts_by_the_model_of_the_moiety_under_the_tip() {
    let mut sim = world();
    // At the molecule's fixed point: it moves by the mean shift, (a·v + z, a·v + z) = (0.4, 0.4).
    pulse_at(&mut sim, (0.5, 0.5));
    assert!(close(at(&sim, 0), (0.4, 0.4)), "molecule at {:?}", at(&sim, 0));
    // The same offset from the adatom is far from the adatom's fixed point: it stays.
    pulse_at(&mut sim, (ADATOM.0 + 0.5, ADATOM.1 + 0.5));
    assert!(close(at(&sim, 1), ADATOM), "adatom at {:?}", at(&sim, 1));
    // At the adatom's fixed point it moves by (−0.6 + 0.1, −0.6 + 0.1).
    pulse_at(&mut sim, (ADATOM.0 - 1.0, ADATOM.1 - 1.0));
    assert!(close(at(&sim, 1), (ADATOM.0 - 0.5, ADATOM.1 - 0.5)), "adatom at {:?}", at(&sim, 1));
    // And that offset from the molecule does not move the molecule.
    pulse_at(&mut sim, (0.4 - 1.0, 0.4 - 1.0));
    assert!(close(at(&sim, 0), (0.4, 0.4)), "molecule at {:?}", at(&sim, 0));
}

#[test]
fn a_drag_acts_by_the_model_of_the_moiety_dragged() {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let mut sim = world();
    let drag = |from: (f64, f64)| DragSpec {
        approach_nm: 0.1,
        bias_mv: 300.0,
        start_nm: (from.0 - 1.0, from.1),
        end_nm: (from.0 + 2.0, from.1),
        speed_nm_s: 100.0,
    };
    rt.block_on(async {
        sim.drag(drag(MOLECULE)).await.unwrap();
        sim.drag(drag(ADATOM)).await.unwrap();
    });
    // 300 mV is below the molecule's 600 mV and above the adatom's 100 mV.
    assert!(close(at(&sim, 0), MOLECULE), "molecule at {:?}", at(&sim, 0));
    assert!(close(at(&sim, 1), (ADATOM.0 + 2.0, ADATOM.1)), "adatom at {:?}", at(&sim, 1));
}

#[test]
fn the_one_species_simulator_is_unchanged() {
    let plans = [mamstm::session::run::MoietyPlan {
        position_nm: (1.0, 2.0),
        goals: vec![(3.0, 2.0)],
    }];
    let input = Input::paper();
    let sim = sim_instrument(&input, &Settings::default(), &plans, 1, false);
    let w = sim.handle().world().moieties.clone();
    assert_eq!(w.len(), 1);
    assert_eq!((w[0].species, w[0].length_nm, w[0].width_nm, w[0].isotropic), (0, 1.5, 1.0, false));
    assert!(close(at(&sim, 0), (1.0, 2.0)));
}
