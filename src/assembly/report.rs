//! The build report: per site the final placement error, manipulations per move, time; as text,
//! and as the `{"build": …}` JSON line (`mamstm report` draws build.svg from it).

use serde::Serialize;
use std::fmt::Write as _;

/// One site at the end.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SiteReport {
    /// The site, lab nm (where the reference says it is now).
    pub site_nm: [f64; 2],
    /// Distance to the nearest block, nm (None: no block seen at all).
    pub error_nm: Option<f64>,
    /// A block within the goal radius.
    pub filled: bool,
    /// The site's species, with mixed species only (the key is absent otherwise).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub species: Option<String>,
}

/// Species labels for `measure`: the structure's species names and each site's and block's index
/// into them. The default (nothing labelled) is one species everywhere.
#[derive(Debug, Clone, Copy, Default)]
pub struct Labels<'a> {
    /// Distinct species names (`Structure::species_names`).
    pub names: &'a [String],
    /// Per site, its species (empty: all 0).
    pub sites: &'a [usize],
    /// Per block, its species (empty: all 0).
    pub blocks: &'a [usize],
}

/// Label i of `v`, 0 when unlabelled.
fn kind(v: &[usize], i: usize) -> usize {
    v.get(i).copied().unwrap_or(0)
}

/// One move.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MoveReport {
    /// Site index.
    pub site: usize,
    /// Manipulations it took.
    pub manipulations: u32,
    /// Whether the block got there.
    pub reached: bool,
    /// How it ended.
    pub why: String,
    /// Blocks this move knocked off their sites (seen at the next overview).
    pub disturbed: u32,
}

/// The state of a build, updated at every overview.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct BuildReport {
    /// Every site.
    pub sites: Vec<SiteReport>,
    /// Sites filled.
    pub filled: usize,
    /// Manipulations in all.
    pub manipulations: u64,
    /// Manipulations of each move that reached its site, in order (learning shows as a falling
    /// trend; `moves` has every move, also those skipped, failed or interrupted).
    pub manipulations_per_move: Vec<u32>,
    /// Every move.
    pub moves: Vec<MoveReport>,
    /// Plans made (the first and every re-plan).
    pub plans: u32,
    /// Blocks knocked off their sites by a move that was not their own, in all.
    pub disturbances: u32,
    /// Blocks skipped after failing too often, lab nm.
    pub skipped_nm: Vec<[f64; 2]>,
    /// Blocks seen in the last overview, lab nm.
    pub blocks_nm: Vec<[f64; 2]>,
    /// Why the build stopped short, if it did.
    pub stopped: Option<String>,
    /// Every site filled within the goal radius.
    pub complete: bool,
    /// Wall time, s.
    pub time_s: f64,
    /// Goal radius, nm.
    pub radius_nm: f64,
    /// Instrument time of the build, s (simulated on the simulator, measured otherwise).
    pub instrument_s: f64,
    /// Of it, imaging (frames set and scanned), s.
    pub imaging_s: f64,
    /// Scans taken.
    pub scans: u64,
    /// Of the instrument time, what no journal record holds (after each process's last
    /// manipulation), s.
    pub unrecorded_s: f64,
    /// Species names when mixed (empty for one species); not in the JSON: each site names its own.
    #[serde(skip)]
    pub species_names: Vec<String>,
    /// Species of each site (index into `species_names`), for the SVG.
    #[serde(skip)]
    pub site_species: Vec<usize>,
    /// Species of each block in `blocks_nm`, for the SVG.
    #[serde(skip)]
    pub block_species: Vec<usize>,
    /// Species name of each block in `blocks_nm`, with mixed species only (the key is absent
    /// otherwise): `mamstm report` draws each block in its species' shape from it.
    #[serde(rename = "block_species", skip_serializing_if = "Vec::is_empty")]
    pub block_species_names: Vec<String>,
}

impl BuildReport {
    /// Per-site errors from the blocks seen: each site against the nearest block of its species.
    pub fn measure(&mut self, sites: &[(f64, f64)], blocks: &[(f64, f64)], labels: Labels, radius: f64) {
        self.radius_nm = radius;
        let mixed = labels.names.len() > 1;
        self.sites = sites
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let k = kind(labels.sites, i);
                let e = (blocks.iter().enumerate())
                    .filter(|(j, _)| kind(labels.blocks, *j) == k)
                    .map(|(_, b)| (b.0 - s.0).hypot(b.1 - s.1))
                    .min_by(f64::total_cmp);
                SiteReport {
                    site_nm: [s.0, s.1],
                    error_nm: e,
                    filled: e.is_some_and(|e| e < radius),
                    species: labels.names.get(k).filter(|_| mixed).cloned(),
                }
            })
            .collect();
        self.filled = self.sites.iter().filter(|s| s.filled).count();
        self.complete = self.filled == self.sites.len();
        self.blocks_nm = blocks.iter().map(|b| [b.0, b.1]).collect();
        self.species_names = if mixed { labels.names.to_vec() } else { vec![] };
        self.site_species = (0..sites.len()).map(|i| kind(labels.sites, i)).collect();
        self.block_species = (0..blocks.len()).map(|j| kind(labels.blocks, j)).collect();
        self.block_species_names = if mixed {
            self.block_species
                .iter()
                .map(|&k| labels.names.get(k).cloned().unwrap_or_default())
                .collect()
        } else {
            vec![]
        };
    }

    /// The report as text lines.
    pub fn text(&self) -> String {
        let mut s = String::new();
        for (i, r) in self.sites.iter().enumerate() {
            let e = r.error_nm.map_or("no block".into(), |e| format!("{e:.3} nm"));
            let state = if r.filled { "filled" } else { "OPEN" };
            let sp = r.species.as_ref().map_or(String::new(), |n| format!(" {n}"));
            let _ = writeln!(s, "site {i:>3}{sp} ({:7.2}, {:7.2}) nm: error {e}  {state}", r.site_nm[0], r.site_nm[1]);
        }
        if !self.species_names.is_empty() {
            let _ = writeln!(s, "{}", self.per_species());
        }
        let per = &self.manipulations_per_move;
        let _ = writeln!(
            s,
            "{} of {} sites filled within {} nm; {} manipulations in {} {}, {:.1} s; {} {}",
            self.filled,
            self.sites.len(),
            self.radius_nm,
            self.manipulations,
            self.moves.len(),
            plural(self.moves.len(), "move", "moves"),
            self.time_s,
            self.plans,
            plural(self.plans as usize, "plan", "plans")
        );
        let _ = writeln!(s, "manipulations per move that reached its site: {per:?}");
        let _ = writeln!(
            s,
            "disturbances: {} (blocks knocked off their sites by another block's move)",
            self.disturbances
        );
        let t = crate::instrument::ledger::InstrumentTime {
            instrument_s: self.instrument_s,
            imaging_s: self.imaging_s,
            scans: self.scans,
            pixels: 0,
        };
        let _ = writeln!(s, "instrument time {}", t.describe());
        if let Some(why) = &self.stopped {
            let _ = writeln!(s, "stopped short: {why}");
        }
        s
    }

    /// "Ag: 5 of 6 filled; H2Pc: 4 of 5 filled" (mixed species).
    fn per_species(&self) -> String {
        let each: Vec<String> = (self.species_names.iter().enumerate())
            .map(|(k, name)| {
                let of_k: Vec<&SiteReport> = (self.sites.iter().enumerate())
                    .filter(|(i, _)| kind(&self.site_species, *i) == k)
                    .map(|(_, r)| r)
                    .collect();
                let filled = of_k.iter().filter(|r| r.filled).count();
                format!("{name}: {filled} of {} filled", of_k.len())
            })
            .collect();
        each.join("; ")
    }

    /// Sets the instrument time: all of it, and the part in no record.
    pub fn set_instrument_time(&mut self, all: &crate::instrument::ledger::InstrumentTime, unrecorded_s: f64) {
        (self.instrument_s, self.imaging_s, self.scans) = (all.instrument_s, all.imaging_s, all.scans);
        self.unrecorded_s = unrecorded_s;
    }

    /// The last line of `--json`.
    pub fn json(&self) -> String {
        serde_json::json!({ "build": self }).to_string()
    }
}

/// `one` for 1, `many` otherwise.
fn plural(n: usize, one: &'static str, many: &'static str) -> &'static str {
    if n == 1 { one } else { many }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_filled_and_outputs() {
        let mut r = BuildReport::default();
        r.measure(&[(0.0, 0.0), (5.0, 0.0)], &[(0.1, 0.0), (5.0, 2.0)], Labels::default(), 0.3);
        assert_eq!(r.filled, 1);
        assert!(!r.complete);
        assert!((r.sites[0].error_nm.unwrap() - 0.1).abs() < 1e-12);
        assert!((r.sites[1].error_nm.unwrap() - 2.0).abs() < 1e-12);
        let v: serde_json::Value = serde_json::from_str(&r.json()).unwrap();
        assert_eq!(v["build"]["sites"][1]["site_nm"][0], 5.0);
    }

    fn mixed() -> BuildReport {
        // Site 0 (Ag) has an H2Pc block on it and its own Ag block 1 nm off; site 1 (H2Pc) has
        // its block 0.1 nm off.
        let names = ["Ag".to_string(), "H2Pc".to_string()];
        let labels = Labels {
            names: &names,
            sites: &[0, 1],
            blocks: &[1, 0, 1],
        };
        let mut r = BuildReport::default();
        r.measure(&[(0.0, 0.0), (5.0, 0.0)], &[(0.05, 0.0), (1.0, 0.0), (5.1, 0.0)], labels, 0.3);
        r
    }

    #[test]
    fn each_site_is_measured_against_blocks_of_its_species() {
        let r = mixed();
        assert!(
            (r.sites[0].error_nm.unwrap() - 1.0).abs() < 1e-12,
            "the H2Pc on the Ag site does not count"
        );
        assert!(!r.sites[0].filled);
        assert!((r.sites[1].error_nm.unwrap() - 0.1).abs() < 1e-12);
        assert_eq!((r.filled, r.complete), (1, false));
        // No block of a site's species at all: no error, not filled.
        let names = ["Ag".to_string(), "H2Pc".to_string()];
        let mut r = BuildReport::default();
        let labels = Labels {
            names: &names,
            sites: &[1],
            blocks: &[0],
        };
        r.measure(&[(0.0, 0.0)], &[(0.0, 0.0)], labels, 0.3);
        assert_eq!((r.sites[0].error_nm, r.sites[0].filled), (None, false));
    }

    #[test]
    fn mixed_species_are_named_in_json_text_and_svg() {
        let r = mixed();
        let v: serde_json::Value = serde_json::from_str(&r.json()).unwrap();
        assert_eq!(v["build"]["sites"][0]["species"], "Ag");
        assert_eq!(v["build"]["sites"][1]["species"], "H2Pc");
        assert_eq!(v["build"]["sites"][1]["filled"], true, "the existing fields stay");
        assert!(v["build"].get("species_names").is_none());
        let t = r.text();
        assert!(t.contains("site   0 Ag (   0.00,    0.00) nm: error 1.000 nm  OPEN"), "{t}");
        assert!(t.contains("site   1 H2Pc ("), "{t}");
        assert!(t.contains("Ag: 0 of 1 filled; H2Pc: 1 of 1 filled"), "{t}");
        assert_eq!(v["build"]["block_species"], serde_json::json!(["H2Pc", "Ag", "H2Pc"]));
    }

    #[test]
    fn one_species_keeps_the_json() {
        let names = ["H2Pc".to_string()];
        let mut r = BuildReport::default();
        let labels = Labels {
            names: &names,
            sites: &[0],
            blocks: &[0],
        };
        r.measure(&[(0.0, 0.0)], &[(0.1, 0.0)], labels, 0.3);
        let v: serde_json::Value = serde_json::from_str(&r.json()).unwrap();
        let mut keys: Vec<&String> = v["build"]["sites"][0].as_object().unwrap().keys().collect();
        keys.sort();
        assert_eq!(keys, ["error_nm", "filled", "site_nm"]);
        assert!(!r.text().contains("H2Pc"));
        assert!(v["build"].get("block_species").is_none());
    }
}
