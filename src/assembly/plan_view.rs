//! The plan as front-ends draw it ([`BuildView`]): sites, links, the route under way, skipped
//! blocks, and in a mixed build the species of each site.

use super::plan::Plan;
use super::structure::Structure;
use crate::session::build_view::{BuildView, SiteView};

/// A lab position, nm.
type Point = (f64, f64);

/// Before the first plan: the sites where the structure file puts them, all open, so
/// front-ends show a build (and send its commands) from the start.
pub fn initial_view(structure: &Structure) -> BuildView {
    let sites = structure.lab_sites(None);
    let none = Plan {
        filled: vec![],
        moves: vec![],
        unassigned: vec![],
        blocked: None,
    };
    let mut view = view_of(&none, &sites, &[], 0);
    label_species(&mut view, structure, None);
    view
}

/// A mixed build's view names the species of every site and of the moving block.
pub fn label_species(view: &mut BuildView, structure: &Structure, moving: Option<usize>) {
    if structure.species_names.len() > 1 {
        for (v, &k) in view.sites.iter_mut().zip(&structure.site_species) {
            v.species = k;
        }
        (view.species, view.moving_species) = (structure.species_names.clone(), moving);
    }
}

/// The plan as front-ends draw it.
pub fn view_of(plan: &Plan, sites: &[Point], skipped: &[Point], n_plan: u32) -> BuildView {
    let filled: Vec<usize> = plan.filled.iter().map(|f| f.0).collect();
    let first = plan.moves.first();
    BuildView {
        sites: sites
            .iter()
            .enumerate()
            .map(|(i, &at_nm)| SiteView {
                at_nm,
                filled: filled.contains(&i),
                species: 0,
            })
            .collect(),
        links: plan.moves.iter().map(|m| (m.from_nm, m.site)).collect(),
        route: first
            .map(|m| std::iter::once(m.from_nm).chain(m.path_nm.iter().copied()).collect())
            .unwrap_or_default(),
        current_site: first.map(|m| m.site),
        skipped: skipped.to_vec(),
        plans: n_plan,
        species: vec![],
        moving_species: None,
    }
}
