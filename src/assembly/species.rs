//! The species of a mixed build (the paper's Fig 1: adatoms and H₂Pc): each gets its own input
//! (moiety geometry, spaces, mask, mode, simulation constants), so its own agent, mask and mode.
//! Loaded and checked here, before the run directory exists.

use crate::config::input::Input;
use crate::config::settings::Settings;
use crate::vision::species::{SpeciesProfile, check_distinguishable};
use anyhow::{Context, bail};
use std::path::PathBuf;

/// The inputs of a build's species, in species order (species 0 first).
#[derive(Debug, Clone)]
pub struct SpeciesInputs {
    /// Species names as the structure gives them (empty for a build of one unnamed species).
    pub names: Vec<String>,
    /// One input per species (one for a single-species build).
    pub inputs: Vec<Input>,
}

impl SpeciesInputs {
    /// A single-species build: the run's input.
    pub fn single(input: Input) -> Self {
        Self {
            names: vec![],
            inputs: vec![input],
        }
    }

    /// Whether more than one species is built.
    pub fn mixed(&self) -> bool {
        self.inputs.len() > 1
    }

    /// The name of species k for messages (`species 1` when unnamed).
    pub fn name(&self, k: usize) -> String {
        self.names.get(k).cloned().unwrap_or_else(|| format!("species {k}"))
    }
}

/// Loads every species' input: `paths[k]` (from the structure's `inputs`), or the run's input
/// when None. `adjust` is applied to each as to the run's input (`--agent`). Every input must
/// pass the settings' checks and share the run's goal radius (the plan calls a site filled with
/// one radius); together their tables must fit the memory limit.
pub fn load(
    names: &[String],
    paths: &[Option<PathBuf>],
    run_input: &Input,
    settings: &Settings,
    adjust: &dyn Fn(&mut Input) -> anyhow::Result<()>,
) -> anyhow::Result<SpeciesInputs> {
    if names.len() <= 1 && paths.iter().all(Option::is_none) {
        return Ok(SpeciesInputs {
            names: names.to_vec(),
            inputs: vec![run_input.clone()],
        });
    }
    let most = crate::session::journal::layout::MAX_SPECIES;
    if names.len() > most {
        bail!("species: {} names: allowed: at most {most} species in one build", names.len());
    }
    let mut inputs = Vec::with_capacity(names.len());
    for (k, name) in names.iter().enumerate() {
        let input = match paths.get(k).and_then(Option::as_ref) {
            None => run_input.clone(),
            Some(p) => {
                let mut i = Input::load(p).with_context(|| format!("inputs.{name}"))?;
                adjust(&mut i)?;
                settings.check_input(&i).map_err(|e| e.in_file(p))?;
                i
            }
        };
        let (r, r0) = (input.raw.goal.radius_nm, run_input.raw.goal.radius_nm);
        if r != r0 {
            bail!("inputs.{name}: goal.radius_nm = {r}: allowed: {r0}, the run's input's (one goal radius decides when a site is filled)");
        }
        inputs.push(input);
    }
    check_memory(names, &inputs, settings)?;
    let profiles: Vec<SpeciesProfile> = names.iter().zip(&inputs).map(|(n, i)| SpeciesProfile::of(n, &i.raw.moiety)).collect();
    // Detection must tell the species apart in the overview, or blocks go to wrong sites.
    check_distinguishable(&profiles).map_err(|e| anyhow::anyhow!("inputs: {e}"))?;
    Ok(SpeciesInputs {
        names: names.to_vec(),
        inputs,
    })
}

/// The tables of every species are held at once: their sum must fit the limit too.
fn check_memory(names: &[String], inputs: &[Input], settings: &Settings) -> anyhow::Result<()> {
    let limit = crate::config::memory::limit_mib(settings.memory.max_qtable_mib);
    let mib = |i: &Input| (i.states.len() * i.actions_for(i.raw.mode).len() * 4) as f64 / (1u64 << 20) as f64;
    let total: f64 = inputs.iter().map(mib).sum();
    if total > limit {
        let each: Vec<String> = names.iter().zip(inputs).map(|(n, i)| format!("{n} {:.0} MiB", mib(i))).collect();
        bail!(
            "the species' Q-tables need {total:.0} MiB together ({}): allowed: at most [memory] max_qtable_mib = {limit} MiB",
            each.join(", ")
        );
    }
    Ok(())
}
