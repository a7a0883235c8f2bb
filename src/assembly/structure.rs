//! The structure file (`mamstm build STRUCTURE.toml`): target sites in nm, absolute or relative
//! to a reference adsorbate, an optional species per site (each with its own input.json), a
//! clearance and an optional order.

use crate::config::{ConfigError, parse_toml, read_file};
use crate::util::short_num as short;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Largest clearance accepted, nm (beyond it no two moieties fit in one scan frame).
pub const MAX_CLEARANCE_NM: f64 = 10.0;
/// Least clearance accepted, nm: closer, two moieties touch (an adatom images ~0.7 nm wide, an
/// H₂Pc ~1.5 nm), detection cannot tell them apart and a pulse on one moves the other.
pub const MIN_CLEARANCE_NM: f64 = 1.0;
/// Largest number of sites (the assignment is O(n³); beyond this a build is not one session).
pub const MAX_SITES: usize = 200;

/// The file as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StructureFile {
    /// Target sites, nm (each `[x, y]`; checked to be two numbers).
    sites_nm: Vec<Vec<f64>>,
    /// When given, sites are relative to this adsorbate (lab nm where it is now).
    reference_nm: Option<Vec<f64>>,
    /// Species of each site (same length as sites_nm).
    species: Option<Vec<String>>,
    /// Species name → its input.json (relative to the structure file's directory).
    inputs: Option<BTreeMap<String, String>>,
    /// No moiety passes within this distance of another moiety or a filled site, nm.
    clearance_nm: Option<f64>,
    /// The order in which sites are filled (a permutation of 0 … n−1).
    order: Option<Vec<usize>>,
}

/// A validated structure.
#[derive(Debug, Clone, PartialEq)]
pub struct Structure {
    /// Sites as written (relative to the reference when there is one), nm.
    pub sites_nm: Vec<(f64, f64)>,
    /// The reference adsorbate's lab position when the structure was set, nm.
    pub reference_nm: Option<(f64, f64)>,
    /// Species per site as written (empty: one species everywhere).
    pub species: Vec<String>,
    /// The distinct species, in order of first appearance (empty when none is named).
    pub species_names: Vec<String>,
    /// Per site, its species as an index into `species_names` (all 0 when none is named).
    pub site_species: Vec<usize>,
    /// Per species name, its input.json resolved against the file's directory (None: the run's).
    pub inputs: Vec<Option<PathBuf>>,
    /// Clearance, nm.
    pub clearance_nm: f64,
    /// Fill order, when fixed by the file.
    pub order: Option<Vec<usize>>,
}

/// Default clearance, nm: beyond the simulator's 3 nm pulse reach minus the tip offset, so a
/// pulse on one block does not move a neighbour.
pub const DEFAULT_CLEARANCE_NM: f64 = 2.5;

impl Structure {
    /// The structure as build.jsonl's first line records it (and a resume compares its copy
    /// with).
    pub fn journalled(&self) -> serde_json::Value {
        serde_json::json!({
            "sites_nm": self.sites_nm, "reference_nm": self.reference_nm, "species": self.species,
            "clearance_nm": self.clearance_nm, "order": self.order,
        })
    }

    /// Reads and validates a structure file; errors name the file, the key and the range.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let base = path.parent().unwrap_or(Path::new(""));
        Self::parse_in(&read_file(path)?, base).map_err(|e| e.in_file(path))
    }

    /// Parses and validates structure TOML text; relative `inputs` stay relative to the current
    /// directory.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        Self::parse_in(text, Path::new(""))
    }

    /// Parses and validates structure TOML text whose relative paths are relative to `base`.
    fn parse_in(text: &str, base: &Path) -> Result<Self, ConfigError> {
        let f: StructureFile = parse_toml(text)?;
        let n = f.sites_nm.len();
        if n == 0 || n > MAX_SITES {
            return Err(ConfigError::field(
                "sites_nm",
                format!("{n} sites"),
                &format!("1 … {MAX_SITES} sites [x, y]"),
            ));
        }
        let sites: Vec<[f64; 2]> = f
            .sites_nm
            .iter()
            .enumerate()
            .map(|(i, p)| xy(&format!("sites_nm[{i}]"), p))
            .collect::<Result<_, _>>()?;
        let clearance = f.clearance_nm.unwrap_or(DEFAULT_CLEARANCE_NM);
        if !(clearance.is_finite() && (MIN_CLEARANCE_NM..=MAX_CLEARANCE_NM).contains(&clearance)) {
            return Err(ConfigError::field(
                "clearance_nm",
                short(clearance),
                &format!("{MIN_CLEARANCE_NM} … {MAX_CLEARANCE_NM} nm"),
            ));
        }
        check_spacing(&sites, clearance)?;
        let species = check_species(f.species, n)?;
        let (species_names, site_species) = label(&species, n);
        let inputs = resolve_inputs(f.inputs, &species_names, base)?;
        if let Some(o) = &f.order {
            check_order(o, n)?;
        }
        let reference = match &f.reference_nm {
            Some(p) => Some(xy("reference_nm", p)?).map(|p| (p[0], p[1])),
            None => None,
        };
        if reference.is_some() {
            check_reference(&sites, clearance)?;
        }
        Ok(Self {
            sites_nm: sites.iter().map(|p| (p[0], p[1])).collect(),
            reference_nm: reference,
            species,
            species_names,
            site_species,
            inputs,
            clearance_nm: clearance,
            order: f.order,
        })
    }

    /// Sites of each species, in the order of `species_names` (one entry, all sites, when no
    /// species is named): what `scatter::share` shares blocks by.
    pub fn sites_per_species(&self) -> Vec<usize> {
        let mut n = vec![0; self.species_names.len().max(1)];
        for &k in &self.site_species {
            n[k] += 1;
        }
        n
    }

    /// The sites in lab nm, given where the reference adsorbate is now (ignored when absolute).
    pub fn lab_sites(&self, reference_now: Option<(f64, f64)>) -> Vec<(f64, f64)> {
        let o = match (self.reference_nm, reference_now) {
            (Some(_), Some(r)) => r,
            (Some(r), None) => r,
            (None, _) => (0.0, 0.0),
        };
        self.sites_nm.iter().map(|s| (s.0 + o.0, s.1 + o.1)).collect()
    }
}

/// `[x, y]` as two finite numbers, nm.
fn xy(key: &str, p: &[f64]) -> Result<[f64; 2], ConfigError> {
    match p {
        [x, y] if x.is_finite() && y.is_finite() && x.abs() < 1e6 && y.abs() < 1e6 => Ok([*x, *y]),
        _ => Err(ConfigError::field(
            key,
            format!("[{}]", p.iter().take(3).map(|v| short(*v)).collect::<Vec<_>>().join(", ")),
            "[x, y]: two finite numbers, nm (|x|, |y| < 10⁶)",
        )),
    }
}

/// Sites relative to a reference: none may lie within the clearance of the reference itself
/// (at [0, 0] in the file's frame), which stays put.
fn check_reference(sites: &[[f64; 2]], clearance: f64) -> Result<(), ConfigError> {
    match sites.iter().position(|s| s[0].hypot(s[1]) < clearance) {
        Some(i) => Err(ConfigError::field(
            &format!("sites_nm[{i}]"),
            format!("[{}, {}]", sites[i][0], sites[i][1]),
            &format!("at least clearance_nm = {clearance} nm from the reference adsorbate (sites are relative to it)"),
        )),
        None => Ok(()),
    }
}

/// Two sites closer than the clearance could never both be filled safely.
fn check_spacing(sites: &[[f64; 2]], clearance: f64) -> Result<(), ConfigError> {
    for i in 0..sites.len() {
        for j in i + 1..sites.len() {
            let d = (sites[i][0] - sites[j][0]).hypot(sites[i][1] - sites[j][1]);
            if d < clearance {
                return Err(ConfigError::field(
                    &format!("sites_nm[{j}]"),
                    format!("{:?}, {d:.2} nm from sites_nm[{i}]", sites[j]),
                    &format!("at least clearance_nm = {clearance} nm from every other site"),
                ));
            }
        }
    }
    Ok(())
}

/// One non-empty species name per site, when species are named at all.
fn check_species(species: Option<Vec<String>>, n: usize) -> Result<Vec<String>, ConfigError> {
    let Some(s) = species else { return Ok(vec![]) };
    if s.len() != n {
        return Err(ConfigError::field(
            "species",
            format!("{} names", s.len()),
            &format!("one name per site ({n})"),
        ));
    }
    if let Some(i) = s.iter().position(|x| x.trim().is_empty()) {
        return Err(ConfigError::field(&format!("species[{i}]"), format!("{:?}", s[i]), "a non-empty name"));
    }
    // Names are printed in reports and on the map: one line each, nothing a terminal acts on.
    // Also the invisible format characters (zero-width, bidirectional overrides): a name must
    // read as what it is.
    let hidden = |c: char| matches!(c, '\u{200B}'..='\u{200F}' | '\u{202A}'..='\u{202E}' | '\u{2060}'..='\u{206F}' | '\u{FEFF}');
    if let Some(i) = s
        .iter()
        .position(|x| x.chars().any(|c| c.is_control() || hidden(c)) || x.chars().count() > 32)
    {
        return Err(ConfigError::field(
            &format!("species[{i}]"),
            format!("{:?}", s[i].chars().take(40).collect::<String>()),
            "a name of at most 32 characters, no control or invisible characters",
        ));
    }
    Ok(s)
}

/// The distinct names in order of first appearance, and each site's index into them.
fn label(species: &[String], n: usize) -> (Vec<String>, Vec<usize>) {
    let mut names: Vec<String> = Vec::new();
    let mut per_site = Vec::with_capacity(n);
    for s in species {
        let k = names.iter().position(|x| x == s).unwrap_or_else(|| {
            names.push(s.clone());
            names.len() - 1
        });
        per_site.push(k);
    }
    per_site.resize(n, 0);
    (names, per_site)
}

/// Every key of `inputs` must be a species of the file; paths resolve against `base`.
fn resolve_inputs(inputs: Option<BTreeMap<String, String>>, names: &[String], base: &Path) -> Result<Vec<Option<PathBuf>>, ConfigError> {
    let mut out = vec![None; names.len()];
    let Some(map) = inputs else { return Ok(out) };
    if names.is_empty() {
        return Err(ConfigError::message(
            "inputs",
            "needs `species` (one name per site) to name the species the input files are for",
        ));
    }
    for (key, path) in map {
        let Some(k) = names.iter().position(|x| *x == key) else {
            let allowed: Vec<String> = names.iter().map(|x| format!("{x:?}")).collect();
            return Err(ConfigError::field(
                &format!("inputs.{key}"),
                format!("{path:?}"),
                &format!("a species of `species`: {}", allowed.join(", ")),
            ));
        };
        if path.trim().is_empty() {
            return Err(ConfigError::field(
                &format!("inputs.{key}"),
                "\"\"",
                "the path of an input.json (relative to the structure file's directory, or absolute)",
            ));
        }
        out[k] = Some(base.join(path));
    }
    Ok(out)
}

/// The order must name every site exactly once.
fn check_order(order: &[usize], n: usize) -> Result<(), ConfigError> {
    let mut seen = vec![false; n];
    for (k, &i) in order.iter().enumerate() {
        if i >= n || seen[i] {
            return Err(ConfigError::field(
                &format!("order[{k}]"),
                i,
                &format!("each site index 0 … {} exactly once", n - 1),
            ));
        }
        seen[i] = true;
    }
    if order.len() != n {
        return Err(ConfigError::field(
            "order",
            format!("{} indices", order.len()),
            &format!("all {n} site indices"),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str) -> String {
        Structure::parse(text).unwrap_err().to_string()
    }

    #[test]
    fn parses_a_ring_with_defaults() {
        let s = Structure::parse("sites_nm = [[0, 0], [3, 0], [0, 3]]").unwrap();
        assert_eq!(s.sites_nm.len(), 3);
        assert_eq!(s.clearance_nm, DEFAULT_CLEARANCE_NM);
        assert_eq!(s.lab_sites(None)[1], (3.0, 0.0));
    }

    #[test]
    fn relative_sites_follow_the_reference() {
        let s = Structure::parse("reference_nm = [1, 2]\nsites_nm = [[3, 0]]").unwrap();
        assert_eq!(s.lab_sites(None), vec![(4.0, 2.0)]);
        assert_eq!(s.lab_sites(Some((2.0, 2.0))), vec![(5.0, 2.0)]);
    }

    #[test]
    fn bad_files_name_the_key_and_range() {
        assert!(err("sites_nm = []").contains("sites_nm = 0 sites: allowed: 1"));
        assert!(err("sites_nm = [[0, 0]]\nclearance_nm = -1").contains("clearance_nm = -1: allowed: 1 … 10 nm"));
        assert!(err("sites_nm = [[0, 0]]\nclearance_nm = 0.5").contains("clearance_nm = 0.5: allowed: 1 … 10 nm"));
        assert!(err("sites_nm = [[0, 0]]\nclearance_nm = 1e-300").contains("clearance_nm = 1e-300: allowed"));
        assert!(err("sites_nm = [[0, 0, 0]]").contains("sites_nm[0] = [0, 0, 0]: allowed: [x, y]"));
        assert!(err("sites_nm = [[1e300, 0]]").contains("sites_nm[0] = [1e300, 0]: allowed"));
        assert!(err("reference_nm = [1, 2, 3]\nsites_nm = [[5, 0]]").contains("reference_nm = [1, 2, 3]"));
        let e = err("reference_nm = [0, 0]\nsites_nm = [[0, 0], [5, 0]]");
        assert!(
            e.contains("sites_nm[0] = [0, 0]: allowed: at least clearance_nm = 2.5 nm from the reference"),
            "{e}"
        );
        let e = err("sites_nm = [[0, 0], [5, 0]]\nspecies = [\"Ag\", \"H\\u001b[2J\"]");
        let rlo = err("sites_nm = [[0, 0], [5, 0]]\nspecies = [\"Ag\", \"\u{202e}Ag\"]");
        assert!(rlo.contains("species[1]") && rlo.contains("invisible"), "{rlo}");
        assert!(
            e.contains("species[1]") && e.contains("no control or invisible characters") && !e.contains('\u{1b}'),
            "{e}"
        );
        assert!(err("sites_nm = [[0, 0], [1, 0]]").contains("sites_nm[1]"));
        assert!(err("sites_nm = [[0, 0], [5, 0]]\norder = [0, 0]").contains("order[1] = 0"));
        assert!(err("sites_nm = [[0, 0], [5, 0]]\norder = [1]").contains("order = 1 indices"));
        assert!(err("sites_nm = [[0, 0], [5, 0]]\nspecies = [\"Ag\"]").contains("species = 1 names"));
        assert!(err("sites_nm = [[0, 0], [5, 0]]\nspecies = [\"Ag\", \" \"]").contains("species[1] = \" \": allowed: a non-empty name"));
        assert!(err("sites_nm = [[0, 0]]\nsitez = 1").contains("unknown field"));
        assert!(err("sites_nm = [[0, \"a\"]]").contains("sites_nm"));
    }

    const MIXED: &str = "sites_nm = [[0, 0], [5, 0], [10, 0], [15, 0]]\nspecies = [\"H2Pc\", \"Ag\", \"H2Pc\", \"Cu\"]\n";

    #[test]
    fn mixed_species_are_labelled_in_order_of_first_appearance() {
        let s = Structure::parse(MIXED).unwrap();
        assert_eq!(s.species_names, ["H2Pc", "Ag", "Cu"]);
        assert_eq!(s.site_species, [0, 1, 0, 2]);
        assert_eq!(s.inputs, [None, None, None]);
        assert_eq!(s.species.len(), 4, "the raw names are kept (build.jsonl and resume read them)");
        let one = Structure::parse("sites_nm = [[0, 0], [5, 0]]").unwrap();
        assert!(one.species_names.is_empty());
        assert_eq!(one.site_species, [0, 0]);
        assert!(one.inputs.is_empty());
        assert_eq!((s.sites_per_species(), one.sites_per_species()), (vec![2, 1, 1], vec![2]));
    }

    #[test]
    fn inputs_resolve_against_the_structure_files_directory() {
        let dir = tempfile::tempdir().unwrap();
        let abs = dir.path().join("elsewhere/cu.json");
        let text = format!("{MIXED}[inputs]\nAg = \"adatom.json\"\nCu = {:?}\n", abs.to_str().unwrap());
        let file = dir.path().join("s.toml");
        std::fs::write(&file, &text).unwrap();
        let s = Structure::load(&file).unwrap();
        assert_eq!(s.inputs, [None, Some(dir.path().join("adatom.json")), Some(abs.clone())]);
        // Without a file, relative paths stay relative (to the current directory).
        let s = Structure::parse(&text).unwrap();
        assert_eq!(s.inputs[1].as_deref(), Some(Path::new("adatom.json")));
    }

    #[test]
    fn bad_inputs_name_the_key_and_what_is_allowed() {
        let e = err(&format!("{MIXED}[inputs]\nAu = \"au.json\""));
        assert_eq!(e, "inputs.Au = \"au.json\": allowed: a species of `species`: \"H2Pc\", \"Ag\", \"Cu\"");
        let e = err(&format!("{MIXED}[inputs]\nAg = \" \""));
        assert!(e.starts_with("inputs.Ag = \"\": allowed: the path of an input.json"), "{e}");
        let e = err("sites_nm = [[0, 0]]\n[inputs]\nAg = \"adatom.json\"");
        assert!(e.contains("inputs") && e.contains("needs `species`"), "{e}");
        assert!(err(&format!("{MIXED}[inputs]\nAg = 3")).contains("inputs"));
        for e in [err(&format!("{MIXED}[inputs]\nAu = \"au.json\"")), err("sites_nm = [[0, 0]]\n[inputs]")] {
            assert_eq!(e.lines().count(), 1, "{e}");
        }
    }
}
