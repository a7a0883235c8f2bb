//! The build report: per site the final placement error, manipulations per move, time; as text,
//! as the `{"build": …}` JSON line, and as an SVG of the final positions over the target.

use crate::geom::labels::{LabelBox, LabelPlacer};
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

    /// An SVG of the final positions (dots) over the target (circles of the goal radius); with
    /// mixed species each species has its own shape (sites and blocks) and block colour, and a
    /// legend names them.
    pub fn svg(&self, frame: [f64; 4]) -> String {
        let [x0, y0, x1, y1] = frame;
        let (w, h) = (x1 - x0, y1 - y0);
        let scale = 600.0 / w.max(h);
        let px = |x: f64| (x - x0) * scale;
        let py = |y: f64| (y1 - y) * scale;
        let mut s = format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{:.0}\" height=\"{:.0}\">\n<title>build: {} of {} sites filled</title>\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n",
            w * scale,
            h * scale,
            self.filled,
            self.sites.len()
        );
        let r_site = (self.radius_nm * scale).max(4.0);
        let sites: Vec<(f64, f64)> = self.sites.iter().map(|r| (px(r.site_nm[0]), py(r.site_nm[1]))).collect();
        // Marks first, then the numbers where they cover no mark, no other number, no legend.
        let mut labels = LabelPlacer::within(LabelBox::at(0.0, 0.0, w * scale, h * scale));
        for &(x, y) in &sites {
            labels.reserve(LabelBox::at(x - r_site, y - r_site, 2.0 * r_site, 2.0 * r_site));
        }
        for b in &self.blocks_nm {
            labels.reserve(LabelBox::at(px(b[0]) - 3.0, py(b[1]) - 3.0, 6.0, 6.0));
        }
        if !self.species_names.is_empty() {
            labels.reserve(LabelBox::at(4.0, 4.0, 150.0, 18.0 * self.species_names.len() as f64 + 8.0));
        }
        s.push_str(&scale_bar(w, scale, h * scale, &mut labels));
        for (i, (r, &(x, y))) in self.sites.iter().zip(&sites).enumerate() {
            let colour = if r.filled { "green" } else { "red" };
            let paint = format!(
                "class=\"site\"{} fill=\"none\" stroke=\"{colour}\" stroke-width=\"2\"",
                self.species_attr(&self.site_species, i)
            );
            let (tx, ty) = number_at(&mut labels, (x, y), r_site, &i.to_string());
            let _ = writeln!(
                s,
                "{}<text x=\"{tx:.1}\" y=\"{ty:.1}\" font-size=\"11\">{i}</text>",
                mark(kind(&self.site_species, i), x, y, r_site, &paint),
            );
        }
        for p in &self.skipped_nm {
            let (x, y, d) = (px(p[0]), py(p[1]), 4.0);
            let _ = writeln!(
                s,
                "<path class=\"skipped\" d=\"M{:.1},{:.1}L{:.1},{:.1}M{:.1},{:.1}L{:.1},{:.1}\" stroke=\"red\" stroke-width=\"2\"/>",
                x - d,
                y - d,
                x + d,
                y + d,
                x - d,
                y + d,
                x + d,
                y - d
            );
        }
        for (j, b) in self.blocks_nm.iter().enumerate() {
            let k = kind(&self.block_species, j);
            let paint = format!(
                "class=\"block\"{} fill=\"{}\"",
                self.species_attr(&self.block_species, j),
                block_colour(k)
            );
            let _ = writeln!(s, "{}", mark(k, px(b[0]), py(b[1]), 3.0, &paint));
        }
        if !self.species_names.is_empty() {
            s.push_str(&self.legend());
        }
        s.push_str("</svg>\n");
        s
    }

    /// ` data-species="name"` for item i of `labels` when species are mixed.
    fn species_attr(&self, labels: &[usize], i: usize) -> String {
        match self.species_names.get(kind(labels, i)) {
            Some(n) => format!(" data-species=\"{}\"", xml_escape(n)),
            None => String::new(),
        }
    }

    /// The legend of mixed species: per species its site shape, its block and its name.
    fn legend(&self) -> String {
        let mut s = String::from("<g class=\"legend\">\n");
        let h = 18.0;
        let height = h * self.species_names.len() as f64 + 8.0;
        let _ = writeln!(
            s,
            "<rect x=\"4\" y=\"4\" width=\"150\" height=\"{height:.0}\" fill=\"white\" stroke=\"grey\"/>"
        );
        for (k, name) in self.species_names.iter().enumerate() {
            let y = 4.0 + h * (k as f64 + 0.5) + 4.0;
            let site = mark(k, 16.0, y, 6.0, "fill=\"none\" stroke=\"grey\" stroke-width=\"2\"");
            let block = mark(k, 34.0, y, 3.0, &format!("fill=\"{}\"", block_colour(k)));
            let _ = writeln!(
                s,
                "{site}{block}<text x=\"46\" y=\"{:.1}\" font-size=\"11\">{} (site, block)</text>",
                y + 4.0,
                xml_escape(name)
            );
        }
        s.push_str("</g>\n");
        s
    }
}

/// An SVG mark centred on (x, y) of radius r for species k, in its shape of the one symbol
/// language ([`super::symbol`]: circle, square, diamond, triangle, then round again; the colour
/// of a block tells those apart).
fn mark(k: usize, x: f64, y: f64, r: f64, paint: &str) -> String {
    use super::symbol::{Shape, shape};
    let poly = |pts: &[(f64, f64)]| {
        let p: Vec<String> = pts.iter().map(|(dx, dy)| format!("{:.1},{:.1}", x + dx * r, y + dy * r)).collect();
        format!("<polygon {paint} points=\"{}\"/>", p.join(" "))
    };
    match shape(k) {
        Shape::Circle => format!("<circle {paint} cx=\"{x:.1}\" cy=\"{y:.1}\" r=\"{r:.1}\"/>"),
        Shape::Square => format!(
            "<rect {paint} x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\"/>",
            x - r,
            y - r,
            2.0 * r,
            2.0 * r
        ),
        Shape::Diamond => poly(&[(0.0, -1.3), (1.3, 0.0), (0.0, 1.3), (-1.3, 0.0)]),
        Shape::Triangle => poly(&[(0.0, -1.3), (1.15, 0.75), (-1.15, 0.75)]),
    }
}

/// Where a site's number goes (text baseline, px): beside its mark on the first side that
/// covers nothing placed (upper right, lower right, upper left, lower left, above, below; then
/// as far again), upper right when every side is taken.
fn number_at(labels: &mut LabelPlacer, (x, y): (f64, f64), r: f64, text: &str) -> (f64, f64) {
    let (w, h) = (6.5 * text.len() as f64, 11.0);
    let mut spots = Vec::new();
    for far in [2.0, 2.0 + h] {
        let (right, left) = (x + r + far, x - r - far - w);
        let (up, down) = (y - r - far - h, y + r + far);
        spots.extend([
            (right, up),
            (right, down),
            (left, up),
            (left, down),
            (x - w / 2.0, up),
            (x - w / 2.0, down),
        ]);
    }
    let first = spots[0];
    let b = labels
        .place(spots.into_iter().map(|(bx, by)| LabelBox::at(bx, by, w, h)))
        .unwrap_or(LabelBox::at(first.0, first.1, w, h));
    // The box's top + the font's ascent is the baseline.
    (b.x0, b.y0 + 9.0)
}

/// A scale bar in the lower left: a round length (about a fifth of the width) and its label.
fn scale_bar(w_nm: f64, scale: f64, h_px: f64, labels: &mut LabelPlacer) -> String {
    let len = crate::geom::nice(w_nm / 5.0);
    let (x, y, l) = (12.0, h_px - 12.0, len * scale);
    labels.reserve(LabelBox::at(x - 2.0, y - 16.0, l.max(40.0) + 4.0, 20.0));
    let text = if len < 1.0 {
        format!("{} pm", (len * 1000.0).round())
    } else {
        format!("{len} nm")
    };
    format!(
        "<g class=\"scale\"><line x1=\"{x:.1}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"black\" stroke-width=\"3\"/><text x=\"{x:.1}\" y=\"{:.1}\" font-size=\"11\">{text}</text></g>\n",
        x + l,
        y - 5.0
    )
}

/// Block fill per species (black for the first: one species looks as it always did).
fn block_colour(k: usize) -> &'static str {
    ["black", "#1f60c4", "#a0522d", "#8e44ad", "#d35400", "#16a085", "#7f8c8d", "#c0392b"][k % 8]
}

/// A species name as SVG text (names come from the structure file).
fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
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
        let svg = r.svg([-10.0, -10.0, 10.0, 10.0]);
        let doc = roxmltree::Document::parse(&svg).unwrap();
        assert_eq!(doc.descendants().filter(|n| n.attribute("class") == Some("site")).count(), 2);
        assert_eq!(doc.descendants().filter(|n| n.attribute("class") == Some("block")).count(), 2);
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
        let svg = r.svg([-10.0, -10.0, 10.0, 10.0]);
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let of = |class: &str, sp: &str| -> Vec<String> {
            (doc.descendants())
                .filter(|n| n.attribute("class") == Some(class) && n.attribute("data-species") == Some(sp))
                .map(|n| format!("{}:{}", n.tag_name().name(), n.attribute("fill").unwrap_or("")))
                .collect()
        };
        assert_eq!(of("site", "Ag"), ["circle:none"]);
        assert_eq!(of("site", "H2Pc"), ["rect:none"]);
        assert_eq!(of("block", "Ag"), ["circle:black"]);
        assert_eq!(of("block", "H2Pc"), ["rect:#1f60c4", "rect:#1f60c4"]);
        let legend = doc.descendants().find(|n| n.attribute("class") == Some("legend")).expect("a legend");
        let names: Vec<&str> = legend
            .descendants()
            .filter(|n| n.is_text())
            .filter_map(|n| n.text())
            .filter(|t| !t.trim().is_empty())
            .collect();
        assert_eq!(names, ["Ag (site, block)", "H2Pc (site, block)"]);
    }

    #[test]
    fn one_species_keeps_the_json_and_has_no_legend() {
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
        assert!(!r.svg([-5.0, -5.0, 5.0, 5.0]).contains("legend"));
    }

    /// Attribute `name="…"` of an SVG element, as a number.
    fn attr(el: &str, name: &str) -> f64 {
        let k = el.find(&format!(" {name}=\"")).unwrap() + name.len() + 3;
        el[k..k + el[k..].find('"').unwrap()].parse().unwrap()
    }

    #[test]
    fn svg_numbers_never_cover_each_other_nor_a_site_and_a_scale_is_drawn() {
        // A dense 4 × 4 grid, 0.5 nm apart, in a 20 nm frame: the old fixed offset put every
        // number on its neighbour's ring.
        let sites: Vec<(f64, f64)> = (0..16).map(|k| (f64::from(k % 4) * 0.5, f64::from(k / 4) * 0.5)).collect();
        let labels = Labels {
            names: &[],
            sites: &[],
            blocks: &[],
        };
        let mut r = BuildReport::default();
        r.measure(&sites, &[(0.0, 0.0)], labels, 0.15);
        r.skipped_nm = vec![[3.0, 3.0]];
        let svg = r.svg([-10.0, -10.0, 10.0, 10.0]);
        let scale = 600.0 / 20.0;
        let texts: Vec<(f64, f64, f64)> = svg
            .split("<text")
            .skip(1)
            .filter_map(|t| {
                let label = &t[t.find('>').unwrap() + 1..t.find("</text>").unwrap()];
                label
                    .parse::<usize>()
                    .ok()
                    .map(|_| (attr(t, "x"), attr(t, "y") - 9.0, 6.5 * label.len() as f64))
            })
            .collect();
        assert_eq!(texts.len(), 16, "every site numbered:\n{svg}");
        let overlap = |a: (f64, f64, f64, f64), b: (f64, f64, f64, f64)| a.0 < b.0 + b.2 && b.0 < a.0 + a.2 && a.1 < b.1 + b.3 && b.1 < a.1 + a.3;
        let boxes: Vec<_> = texts.iter().map(|&(x, y, w)| (x, y, w, 11.0)).collect();
        let placed = boxes.iter().filter(|b| {
            let others = boxes.iter().filter(|o| *o != *b).any(|o| overlap(**b, *o));
            let on_site = sites.iter().any(|&(sx, sy)| {
                let (cx, cy, rr) = ((sx + 10.0) * scale, (10.0 - sy) * scale, 4.5);
                overlap(**b, (cx - rr, cy - rr, 2.0 * rr, 2.0 * rr))
            });
            !others && !on_site
        });
        // The grid is too tight for all 16 beside their rings at this scale: most must be (the
        // rest fall back to the upper right).
        assert!(placed.count() >= 12, "{svg}");
        assert!(
            svg.contains("class=\"scale\"") && svg.contains(">2 nm</text>"),
            "a 2 nm scale bar for a 20 nm frame"
        );
        assert!(svg.contains("class=\"skipped\""), "the skipped block is drawn");
    }
}
