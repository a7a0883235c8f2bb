//! Helpers of the build tests: a simulated build on the library API (blocks scattered off the
//! sites, the director, a headless session configuration).
#![allow(dead_code)]

use mamstm::assembly::Structure;
use mamstm::assembly::director::{BuildDirector, BuildParams};
use mamstm::assembly::overview::overview_frame;
use mamstm::assembly::report::BuildReport;
use mamstm::assembly::scatter::scatter;
use mamstm::config::input::Input;
use mamstm::config::settings::Settings;
use mamstm::instrument::sim::{SimHandle, SimInstrument};
use mamstm::session::run::{MoietyPlan, SessionConfig};
use std::path::Path;
use std::sync::{Arc, Mutex};

/// A build ready to spawn.
pub struct Setup {
    /// The simulated instrument with the scattered blocks.
    pub inst: SimInstrument,
    /// Its handle (to knock blocks about).
    pub sim: SimHandle,
    /// The director.
    pub director: BuildDirector,
    /// Its report.
    pub report: Arc<Mutex<BuildReport>>,
    /// A headless session of at most 5000 manipulations, no pause.
    pub cfg: SessionConfig,
    /// The sites, lab nm.
    pub sites: Vec<(f64, f64)>,
    /// The settings (defaults).
    pub settings: Settings,
}

/// The structure at `rel` (from the repository) with `spare` blocks more than sites.
pub fn setup(input: Input, rel: &str, seed: u64, spare: usize) -> Setup {
    let settings = Settings::default();
    let s = Structure::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)).unwrap();
    let sites = s.lab_sites(None);
    let frame = overview_frame(&sites, &settings);
    let h = frame.size_nm.0 / 2.0 - 2.0;
    let (c, r) = (frame.centre_nm, input.raw.goal.radius_nm);
    let bounds = [c.0 - h, c.1 - h, c.0 + h, c.1 + h];
    let blocks = scatter(sites.len() + spare, bounds, &sites, s.clearance_nm + r, seed).unwrap();
    let plans: Vec<MoietyPlan> = blocks
        .iter()
        .map(|&p| MoietyPlan {
            position_nm: p,
            goals: vec![],
        })
        .collect();
    let inst = mamstm::session::simulated::sim_instrument(&input, &settings, &plans, seed, false);
    let sim = inst.handle();
    let params = BuildParams {
        radius_nm: r,
        overview: frame,
        bounds: [c.0 - h - 1.0, c.1 - h - 1.0, c.0 + h + 1.0, c.1 + h + 1.0],
        move_budget: 400,
        max_fails: 3,
        keep_out_nm: vec![input.raw.moiety.keep_out()],
    };
    let (director, report) = BuildDirector::new(s, params, None).unwrap();
    let cfg = setup_config(input, &settings, seed, &sim);
    Setup {
        inst,
        sim,
        director,
        report,
        cfg,
        sites,
        settings,
    }
}

/// A mixed build of the structure at `rel` (species inputs from its `inputs`, the rest the
/// repository's input.json): one more block per species than it has sites, each block with its
/// species' geometry and response model on the simulator.
pub fn setup_mixed(rel: &str, seed: u64) -> Setup {
    use mamstm::assembly::scatter::{scatter_species, share};
    let settings = Settings::default();
    let s = Structure::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)).unwrap();
    let run_input = Input::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("input.json")).unwrap();
    let sp = mamstm::assembly::species::load(&s.species_names, &s.inputs, &run_input, &settings, &|_| Ok(())).unwrap();
    assert!(sp.mixed(), "{rel} has more than one species");
    let sites = s.lab_sites(None);
    let frame = overview_frame(&sites, &settings);
    let h = frame.size_nm.0 / 2.0 - 2.0;
    let (c, r) = (frame.centre_nm, run_input.raw.goal.radius_nm);
    let bounds = [c.0 - h, c.1 - h, c.0 + h, c.1 + h];
    let counts = share(&s.sites_per_species(), None).unwrap();
    let blocks = scatter_species(&counts, bounds, &sites, s.clearance_nm + r, seed).unwrap();
    let inputs: Vec<&Input> = sp.inputs.iter().collect();
    let inst = mamstm::session::simulated::sim_instrument_species(&inputs, &settings, &blocks, seed, false);
    let sim = inst.handle();
    let params = BuildParams {
        radius_nm: r,
        overview: frame,
        bounds: [c.0 - h - 1.0, c.1 - h - 1.0, c.0 + h + 1.0, c.1 + h + 1.0],
        move_budget: 400,
        max_fails: 3,
        keep_out_nm: sp.inputs.iter().map(|i| i.raw.moiety.keep_out()).collect(),
    };
    let (director, report) = BuildDirector::new(s, params, None).unwrap();
    let mut cfg = setup_config(sp.inputs[0].clone(), &settings, seed, &sim);
    cfg.species = sp.inputs[1..].to_vec();
    Setup {
        inst,
        sim,
        director,
        report,
        cfg,
        sites,
        settings,
    }
}

/// A headless build session of at most 5000 manipulations, no pause, the simulator's re-deposit.
fn setup_config(input: Input, settings: &Settings, seed: u64, sim: &SimHandle) -> SessionConfig {
    SessionConfig {
        max_steps: Some(5000),
        seed,
        redeposit: Some(Arc::new(sim.clone())),
        ..SessionConfig::new(input, settings.clone())
    }
}
