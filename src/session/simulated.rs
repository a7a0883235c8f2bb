//! The simulated instrument a session runs on, built from input.json and the config with the
//! planned moieties on its surface (one species, or several for a mixed build).

use super::plan::MoietyPlan;
use crate::config::input::Input;
use crate::config::settings::Settings;
use crate::geom::Pose;
use crate::instrument::sim::{SimInstrument, SimMoiety};
use crate::sim::model::ResponseModel;

/// The simulated instrument with the planned moieties on its surface.
pub fn sim_instrument(input: &Input, settings: &Settings, plans: &[MoietyPlan], seed: u64, realtime: bool) -> SimInstrument {
    let blocks: Vec<((f64, f64), usize)> = plans.iter().map(|p| (p.position_nm, 0)).collect();
    sim_instrument_species(&[input], settings, &blocks, seed, realtime)
}

/// The simulated instrument with building blocks of several species: block k at `blocks[k].0`
/// (lab nm) with the moiety geometry and simulation constants of `inputs[blocks[k].1]`. A
/// species index without an input takes the last input (callers check their indices).
pub fn sim_instrument_species(inputs: &[&Input], settings: &Settings, blocks: &[((f64, f64), usize)], seed: u64, realtime: bool) -> SimInstrument {
    let last = inputs.len().saturating_sub(1);
    let moieties = blocks
        .iter()
        .filter_map(|&((x, y), k)| {
            let m = &inputs.get(k.min(last))?.raw.moiety;
            Some(SimMoiety {
                pose: Pose { x, y, theta_deg: 0.0 },
                length_nm: m.length_nm,
                width_nm: m.width_nm,
                isotropic: m.isotropic,
                on_surface: true,
                species: k.min(last),
            })
        })
        .collect();
    let models = inputs
        .iter()
        .map(|i| ResponseModel::new(i.raw.simulation.clone(), i.raw.moiety.isotropic))
        .collect();
    let mut s = settings.instrument.sim.clone();
    s.realtime |= realtime;
    SimInstrument::with_species(s, models, moieties, seed)
}
