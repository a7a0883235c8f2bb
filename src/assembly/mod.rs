//! Building a structure (issue 17, the paper's Fig 1): many blocks to many target sites.
//! `structure` reads the target, `assign` matches blocks to sites (Kuhn–Munkres), `route` keeps
//! the clearance, `plan` orders the moves; execution reuses the session loop.

pub mod assign;
pub mod build_log;
pub mod director;
pub mod disturb;
pub mod labelled;
pub mod overview;
pub mod park;
pub mod plan;
pub mod plan_view;
pub mod report;
pub mod resume;
pub mod route;
pub mod scatter;
pub mod species;
pub mod stray;
pub mod structure;
pub mod symbol;
pub mod walls;

pub use structure::Structure;

#[cfg(test)]
mod examples {
    /// Every example in docs/structures parses.
    #[test]
    fn example_structures_parse() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/structures");
        let mut n = 0;
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                super::Structure::load(&p).unwrap_or_else(|e| panic!("{e}"));
                n += 1;
            }
        }
        assert!(n >= 4, "ring, line, square lattice, infinity");
        let inf = super::Structure::load(&dir.join("infinity.toml")).unwrap();
        assert!(inf.sites_nm.len() >= 10);
    }

    /// Fig 1: an infinity of ≥ 10 sites, adatoms and H₂Pc, the adatoms' input.json beside it
    /// (it loads, and its moiety is the round adatom), a clearance that suits both.
    #[test]
    fn fig1_has_two_species_and_their_inputs() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/structures");
        let f = super::Structure::load(&dir.join("fig1.toml")).unwrap();
        assert!(f.sites_nm.len() >= 10);
        assert_eq!(f.species_names, ["Ag", "H2Pc"]);
        assert!(f.site_species.contains(&0) && f.site_species.contains(&1));
        assert!(f.clearance_nm >= 3.0, "H2Pc is ~1.5 nm across");
        assert_eq!(f.inputs, [Some(dir.join("adatom.json")), None]);
        let ag = crate::config::input::Input::load(f.inputs[0].as_ref().unwrap()).unwrap_or_else(|e| panic!("{e}"));
        assert!(ag.raw.moiety.isotropic && ag.raw.moiety.length_nm < 1.0, "{:?}", ag.raw.moiety);
    }
}
