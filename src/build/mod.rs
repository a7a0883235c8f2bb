//! Building a structure (issue 17, the paper's Fig 1): many blocks to many target sites.
//! `structure` reads the target, `assign` matches blocks to sites (Kuhn–Munkres), `route` keeps
//! the clearance, `plan` orders the moves; execution reuses the session loop.

pub mod assign;
pub mod cli;
pub mod director;
pub mod plan;
pub mod report;
pub mod resume;
pub mod route;
pub mod scatter;
pub mod species;
pub mod structure;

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
}
