//! The map: the surface in nm with the STM image behind, each moiety's path, its goals or the
//! structure's sites, the blocks, and the final positions with their errors. One model, drawn on
//! any canvas: the report's SVG and PNG and a build's build.svg are the same drawing.

use super::run_data::RunData;
use crate::assembly::symbol::{Shape, shape};
use crate::figure::axes::{Plot, Span};
use crate::figure::canvas::{Anchor, Canvas, Paint, Rgb, RgbImage};
use crate::geom::labels::{LabelBox, LabelPlacer};

/// Largest side of the plotting box, px.
const SIDE: f64 = 560.0;
/// Margins: left, top, right, bottom, px.
const MARGIN: (f64, f64, f64, f64) = (56.0, 30.0, 16.0, 48.0);
/// Path colours, cycled: bright on a grey image and on white.
const PATHS: [Rgb; 5] = [
    Rgb(255, 127, 14),
    Rgb(23, 190, 207),
    Rgb(227, 70, 190),
    Rgb(188, 189, 34),
    Rgb(44, 160, 44),
];
/// An open site's outline.
const OPEN: Rgb = Rgb(214, 39, 40);
/// A filled site's outline.
const FILLED: Rgb = Rgb(0, 160, 60);

/// One site of a build.
#[derive(Debug, Clone, PartialEq)]
pub struct Site {
    /// Where, lab nm.
    pub at: (f64, f64),
    /// Filled within the goal radius.
    pub filled: bool,
    /// Species index (into `BuildLayer::species`).
    pub species: usize,
}

/// What a build adds to the map.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BuildLayer {
    /// The sites, numbered from 0 as the build numbers them.
    pub sites: Vec<Site>,
    /// Blocks seen in the last overview and their species.
    pub blocks: Vec<((f64, f64), usize)>,
    /// Blocks skipped.
    pub skipped: Vec<(f64, f64)>,
    /// Species names when mixed (empty for one species).
    pub species: Vec<String>,
}

/// Everything the map shows, in lab nm.
#[derive(Debug, Clone, Default)]
pub struct MapModel {
    /// The box shown: x0, y0, x1, y1.
    pub view: [f64; 4],
    /// Each move's path (a run: each goal's), start first.
    pub paths: Vec<Vec<(f64, f64)>>,
    /// A run's goals, numbered from 1.
    pub goals: Vec<(f64, f64)>,
    /// A run's moieties at the end and their distance to their last goal.
    pub finals: Vec<((f64, f64), f64)>,
    /// A build's sites and blocks.
    pub build: Option<BuildLayer>,
    /// Goal radius, nm.
    pub radius_nm: f64,
    /// Title over the map.
    pub title: String,
}

/// `[x, y]` of a JSON pair.
fn pair(v: &serde_json::Value) -> Option<(f64, f64)> {
    Some((v.get(0)?.as_f64()?, v.get(1)?.as_f64()?))
}

/// A build's layer from build-report.json's `build` object.
pub fn build_layer(b: &serde_json::Value) -> BuildLayer {
    let mut names: Vec<String> = Vec::new();
    let mut index = |name: Option<&str>| -> usize {
        let Some(n) = name else { return 0 };
        names.iter().position(|x| x == n).unwrap_or_else(|| {
            names.push(n.to_string());
            names.len() - 1
        })
    };
    let sites = (b["sites"].as_array().into_iter().flatten())
        .filter_map(|s| {
            Some(Site {
                at: pair(&s["site_nm"])?,
                filled: s["filled"].as_bool().unwrap_or(false),
                species: index(s["species"].as_str()),
            })
        })
        .collect();
    let block_species: Vec<Option<&str>> = (b["block_species"].as_array().into_iter().flatten()).map(|v| v.as_str()).collect();
    let blocks = (b["blocks_nm"].as_array().into_iter().flatten())
        .enumerate()
        .filter_map(|(j, p)| Some((pair(p)?, index(block_species.get(j).copied().flatten()))))
        .collect();
    let skipped = (b["skipped_nm"].as_array().into_iter().flatten()).filter_map(pair).collect();
    BuildLayer {
        sites,
        blocks,
        skipped,
        species: if names.len() > 1 { names } else { Vec::new() },
    }
}

impl MapModel {
    /// The map of a run or a build; `extent` is the lab box of its backdrop image, if any.
    pub fn of(d: &RunData, extent: Option<[f64; 4]>) -> Self {
        let mut m = MapModel {
            radius_nm: d.radius_nm,
            build: d.build.as_ref().map(build_layer),
            ..Default::default()
        };
        let mut key = None;
        for s in &d.steps {
            // A new path at each new goal (a build: each move).
            if key != Some((s.moiety, s.goal_nm)) {
                key = Some((s.moiety, s.goal_nm));
                m.paths.push(vec![(s.before.x_nm, s.before.y_nm)]);
            }
            if let Some(p) = m.paths.last_mut() {
                p.push((s.after.x_nm, s.after.y_nm));
            }
        }
        if m.build.is_none() {
            m.goals = d.goals.iter().flatten().map(|g| (g[0], g[1])).collect();
            // Keyed, not indexed: the moiety number comes from an untrusted journal.
            let mut last = std::collections::BTreeMap::new();
            for s in &d.steps {
                last.insert(s.moiety, s);
            }
            m.finals = last.into_values().map(|s| ((s.after.x_nm, s.after.y_nm), s.d_after_nm)).collect();
        }
        m.view = m.fit(extent);
        m
    }

    /// The box that holds everything with a 1 nm margin, and the backdrop's extent.
    fn fit(&self, extent: Option<[f64; 4]>) -> [f64; 4] {
        let mut pts: Vec<(f64, f64)> = self.paths.iter().flatten().copied().collect();
        pts.extend(&self.goals);
        if let Some(b) = &self.build {
            pts.extend(b.sites.iter().map(|s| s.at));
            pts.extend(b.blocks.iter().map(|b| b.0));
        }
        let mut v = pts
            .iter()
            .fold([f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY], |b, p| {
                [b[0].min(p.0 - 1.0), b[1].min(p.1 - 1.0), b[2].max(p.0 + 1.0), b[3].max(p.1 + 1.0)]
            });
        if let Some(e) = extent.filter(|e| e.iter().all(|x| x.is_finite())) {
            v = [v[0].min(e[0]), v[1].min(e[1]), v[2].max(e[2]), v[3].max(e[3])];
        }
        if !v.iter().all(|x| x.is_finite()) {
            return [-5.0, -5.0, 5.0, 5.0];
        }
        if v[2] - v[0] < 1.0 {
            v[2] = v[0] + 1.0;
        }
        if v[3] - v[1] < 1.0 {
            v[3] = v[1] + 1.0;
        }
        v
    }

    /// The figure's size (px) and its plotting box: equal nm per px on both axes.
    pub fn layout(&self) -> ((f64, f64), Plot) {
        let [x0, y0, x1, y1] = self.view;
        let scale = SIDE / (x1 - x0).max(y1 - y0);
        let (w, h) = ((x1 - x0) * scale, (y1 - y0) * scale);
        let (l, t, r, b) = MARGIN;
        let plot = Plot {
            left: l,
            top: t,
            width: w,
            height: h,
            x: Span { lo: x0, hi: x1 },
            y: Span { lo: y0, hi: y1 },
            whole_x: false,
        };
        ((l + w + r, t + h + b), plot)
    }

    /// The backdrop's pixel grid: about one image pixel per two figure pixels.
    pub fn backdrop_pixels(&self) -> (usize, usize) {
        let (_, p) = self.layout();
        (((p.width / 2.0).ceil() as usize).max(1), ((p.height / 2.0).ceil() as usize).max(1))
    }

    /// Draws the map on `c` (made at [`Self::layout`]'s size) over `backdrop`.
    pub fn draw(&self, c: &mut dyn Canvas, backdrop: Option<&RgbImage>) {
        let (_, p) = self.layout();
        if let Some(img) = backdrop {
            c.image(img, p.left, p.top, p.width, p.height);
        }
        p.draw_axes(c, "x (nm)", "y (nm)", backdrop.is_none());
        c.text((p.left + p.width, p.top - 8.0), 12.0, Anchor::End, Rgb::BLACK, &self.title);
        let mut labels = LabelPlacer::within(LabelBox::at(p.left, p.top, p.width, p.height));
        self.reserve_marks(&p, &mut labels);
        scale_bar(c, &p, &mut labels);
        self.draw_paths(c, &p);
        for (i, g) in self.goals.iter().enumerate() {
            let (x, y) = (p.px(g.0), p.py(g.1));
            let r = self.mark_radius(&p);
            c.circle((x, y), r, &Paint::stroke(Rgb::WHITE, 3.0).class("goal-halo"));
            c.circle((x, y), r, &Paint::stroke(Rgb(31, 95, 168), 1.5).class("goal"));
            number(c, &mut labels, (x, y), r, &(i + 1).to_string());
        }
        if let Some(b) = &self.build {
            self.draw_build(c, &p, b, &mut labels);
        }
        for &(at, err) in &self.finals {
            let (x, y) = (p.px(at.0), p.py(at.1));
            let paint = Paint {
                stroke: Some(Rgb::WHITE),
                width: 1.5,
                fill: Some(Rgb(214, 39, 40)),
                ..Paint::default()
            };
            c.circle((x, y), 4.5, &paint.class("final"));
            number(c, &mut labels, (x, y), 5.0, &format!("{err:.2} nm"));
        }
    }

    /// A goal's or site's ring: the goal radius, at least 4 px.
    fn mark_radius(&self, p: &Plot) -> f64 {
        (self.radius_nm * p.width / (p.x.hi - p.x.lo)).max(4.0)
    }

    /// Marks take their place before any number does.
    fn reserve_marks(&self, p: &Plot, labels: &mut LabelPlacer) {
        let r = self.mark_radius(p);
        let mut ring = |(x, y): (f64, f64), r: f64| labels.reserve(LabelBox::at(p.px(x) - r, p.py(y) - r, 2.0 * r, 2.0 * r));
        for g in &self.goals {
            ring(*g, r);
        }
        if let Some(b) = &self.build {
            b.sites.iter().for_each(|s| ring(s.at, r));
            b.blocks.iter().for_each(|b| ring(b.0, 3.0));
        }
        self.finals.iter().for_each(|f| ring(f.0, 4.5));
    }

    /// Each path as a line with a dot at its start.
    fn draw_paths(&self, c: &mut dyn Canvas, p: &Plot) {
        c.begin_group("paths");
        for (i, path) in self.paths.iter().enumerate() {
            let colour = PATHS[i % PATHS.len()];
            let px: Vec<(f64, f64)> = path.iter().map(|&(x, y)| (p.px(x), p.py(y))).collect();
            c.polyline(&px, &Paint::stroke(colour, 1.5).opacity(0.9).class("path"));
            if let Some(&s) = px.first() {
                c.circle(s, 2.5, &Paint::fill(colour));
            }
        }
        c.end_group();
    }

    /// Sites (open marks, green when filled), blocks (filled marks), skipped blocks (✗), legend.
    fn draw_build(&self, c: &mut dyn Canvas, p: &Plot, b: &BuildLayer, labels: &mut LabelPlacer) {
        let r = self.mark_radius(p);
        let name = |k: usize| b.species.get(k).map(String::as_str);
        for (i, s) in b.sites.iter().enumerate() {
            let (x, y) = (p.px(s.at.0), p.py(s.at.1));
            let colour = if s.filled { FILLED } else { OPEN };
            mark(c, shape(s.species), (x, y), r, &Paint::stroke(Rgb::WHITE, 4.0));
            mark(
                c,
                shape(s.species),
                (x, y),
                r,
                &Paint::stroke(colour, 2.0).class("site").species(name(s.species)),
            );
            number(c, labels, (x, y), r, &i.to_string());
        }
        for &(x, y) in &b.skipped {
            let (x, y, d) = (p.px(x), p.py(y), 4.0);
            let paint = Paint::stroke(OPEN, 2.0);
            c.begin_group("skipped");
            c.line((x - d, y - d), (x + d, y + d), &paint);
            c.line((x - d, y + d), (x + d, y - d), &paint);
            c.end_group();
        }
        for &((x, y), k) in &b.blocks {
            let paint = Paint {
                stroke: Some(Rgb::WHITE),
                width: 1.0,
                fill: Some(block_colour(k)),
                ..Paint::default()
            };
            mark(c, shape(k), (p.px(x), p.py(y)), 3.5, &paint.class("block").species(name(k)));
        }
        if !b.species.is_empty() {
            legend(c, p, &b.species);
        }
    }
}

/// Block fill per species (black for the first).
pub fn block_colour(k: usize) -> Rgb {
    [
        Rgb(0, 0, 0),
        Rgb(31, 96, 196),
        Rgb(160, 82, 45),
        Rgb(142, 68, 173),
        Rgb(211, 84, 0),
        Rgb(22, 160, 133),
        Rgb(127, 140, 141),
        Rgb(192, 57, 43),
    ][k % 8]
}

/// A species' mark of radius `r` about (x, y): circle, square, diamond or triangle.
fn mark(c: &mut dyn Canvas, s: Shape, (x, y): (f64, f64), r: f64, paint: &Paint) {
    let poly = |pts: &[(f64, f64)]| pts.iter().map(|(dx, dy)| (x + dx * r, y + dy * r)).collect::<Vec<_>>();
    match s {
        Shape::Circle => c.circle((x, y), r, paint),
        Shape::Square => c.rect(x - r, y - r, 2.0 * r, 2.0 * r, paint),
        Shape::Diamond => c.polygon(&poly(&[(0.0, -1.3), (1.3, 0.0), (0.0, 1.3), (-1.3, 0.0)]), paint),
        Shape::Triangle => c.polygon(&poly(&[(0.0, -1.3), (1.15, 0.75), (-1.15, 0.75)]), paint),
    }
}

/// A label beside a mark on the first side that covers nothing placed (upper right, lower right,
/// upper left, lower left, above, below; then as far again), on a white box so it reads over
/// the image; upper right when every side is taken.
fn number(c: &mut dyn Canvas, labels: &mut LabelPlacer, (x, y): (f64, f64), r: f64, text: &str) {
    let (w, h) = (6.5 * text.chars().count() as f64 + 2.0, 12.0);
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
    c.rect(b.x0, b.y0, w, h, &Paint::fill(Rgb::WHITE).opacity(0.8));
    c.text((b.x0 + 1.0, b.y0 + 10.0), 11.0, Anchor::Start, Rgb::BLACK, text);
}

/// A scale bar in the lower left of the plotting box: a round length, about a fifth of the width.
fn scale_bar(c: &mut dyn Canvas, p: &Plot, labels: &mut LabelPlacer) {
    let w_nm = p.x.hi - p.x.lo;
    let len = crate::geom::nice(w_nm / 5.0);
    let l = len * p.width / w_nm;
    let (x, y) = (p.left + 10.0, p.top + p.height - 10.0);
    let text = if len < 1.0 {
        format!("{} pm", (len * 1000.0).round())
    } else {
        format!("{len} nm")
    };
    labels.reserve(LabelBox::at(x - 4.0, y - 20.0, l.max(40.0) + 8.0, 26.0));
    c.begin_group("scale");
    c.rect(x - 4.0, y - 19.0, l.max(40.0) + 8.0, 25.0, &Paint::fill(Rgb::WHITE).opacity(0.8));
    c.line((x, y), (x + l, y), &Paint::stroke(Rgb::BLACK, 3.0));
    c.text((x, y - 6.0), 11.0, Anchor::Start, Rgb::BLACK, &text);
    c.end_group();
}

/// The legend of mixed species: per species its site shape, its block and its name.
fn legend(c: &mut dyn Canvas, p: &Plot, names: &[String]) {
    let h = 18.0;
    let (x0, y0) = (p.left + 4.0, p.top + 4.0);
    c.begin_group("legend");
    c.rect(
        x0,
        y0,
        150.0,
        h * names.len() as f64 + 8.0,
        &Paint {
            stroke: Some(Rgb::GREY),
            ..Paint::fill(Rgb::WHITE)
        },
    );
    for (k, name) in names.iter().enumerate() {
        let y = y0 + h * (k as f64 + 0.5) + 4.0;
        mark(c, shape(k), (x0 + 12.0, y), 6.0, &Paint::stroke(Rgb::GREY, 2.0));
        mark(c, shape(k), (x0 + 30.0, y), 3.0, &Paint::fill(block_colour(k)));
        c.text((x0 + 42.0, y + 4.0), 11.0, Anchor::Start, Rgb::BLACK, &format!("{name} (site, block)"));
    }
    c.end_group();
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figure::svg::SvgCanvas;

    /// The SVG of a map of `layer` alone over the box `view`.
    fn svg_of(layer: BuildLayer, view: [f64; 4], radius_nm: f64) -> String {
        let m = MapModel {
            view,
            build: Some(layer),
            radius_nm,
            ..Default::default()
        };
        let (size, _) = m.layout();
        let mut c = SvgCanvas::new(size.0, size.1);
        m.draw(&mut c, None);
        c.finish("t")
    }

    #[test]
    fn mixed_species_have_their_shapes_colours_and_a_legend() {
        let b = serde_json::json!({
            "sites": [{"site_nm": [0.0, 0.0], "filled": false, "species": "Ag"}, {"site_nm": [5.0, 0.0], "filled": true, "species": "H2Pc"}],
            "blocks_nm": [[0.05, 0.0], [1.0, 0.0], [5.1, 0.0]],
            "block_species": ["H2Pc", "Ag", "H2Pc"],
            "skipped_nm": [],
        });
        let layer = build_layer(&b);
        assert_eq!(layer.species, ["Ag", "H2Pc"]);
        let svg = svg_of(layer, [-10.0, -10.0, 10.0, 10.0], 0.3);
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let of = |class: &str, sp: &str| -> Vec<String> {
            (doc.descendants())
                .filter(|n| n.attribute("class") == Some(class) && n.attribute("data-species") == Some(sp))
                .map(|n| format!("{}:{}", n.tag_name().name(), n.attribute("fill").unwrap_or("")))
                .collect()
        };
        assert_eq!(of("site", "Ag"), ["circle:none"]);
        assert_eq!(of("site", "H2Pc"), ["rect:none"]);
        assert_eq!(of("block", "Ag"), ["circle:#000000"]);
        assert_eq!(of("block", "H2Pc"), ["rect:#1f60c4", "rect:#1f60c4"]);
        let legend = doc.descendants().find(|n| n.attribute("class") == Some("legend")).expect("a legend");
        let names: Vec<&str> = (legend.descendants())
            .filter(|n| n.has_tag_name("text"))
            .filter_map(|n| n.text())
            .collect();
        assert_eq!(names, ["Ag (site, block)", "H2Pc (site, block)"]);
        let one = serde_json::json!({"sites": [{"site_nm": [0.0, 0.0], "filled": true}], "blocks_nm": [[0.1, 0.0]]});
        let svg = svg_of(build_layer(&one), [-5.0, -5.0, 5.0, 5.0], 0.3);
        assert!(!svg.contains("legend") && !svg.contains("data-species"), "one species: no legend");
    }

    /// Attribute `name` of an element, as a number.
    fn num(n: &roxmltree::Node, name: &str) -> f64 {
        n.attribute(name).unwrap().parse().unwrap()
    }

    #[test]
    fn numbers_never_cover_each_other_nor_a_site_and_a_scale_and_axes_are_drawn() {
        // A dense 4 × 4 grid, 0.5 nm apart, in a 20 nm box.
        let sites: Vec<Site> = (0..16)
            .map(|k| Site {
                at: (f64::from(k % 4) * 0.5, f64::from(k / 4) * 0.5),
                filled: k % 3 == 0,
                species: 0,
            })
            .collect();
        let layer = BuildLayer {
            sites: sites.clone(),
            blocks: vec![((0.0, 0.0), 0)],
            skipped: vec![(3.0, 3.0)],
            species: vec![],
        };
        let svg = svg_of(layer, [-10.0, -10.0, 10.0, 10.0], 0.15);
        let doc = roxmltree::Document::parse(&svg).unwrap();
        assert_eq!(doc.descendants().filter(|n| n.attribute("class") == Some("site")).count(), 16);
        let (_, p) = MapModel {
            view: [-10.0, -10.0, 10.0, 10.0],
            ..Default::default()
        }
        .layout();
        // Site numbers: the texts inside the plotting box that are whole numbers below 16.
        let boxes: Vec<(f64, f64, f64, f64)> = (doc.descendants())
            .filter(|n| n.has_tag_name("text"))
            .filter(|n| n.text().and_then(|t| t.parse::<usize>().ok()).is_some_and(|k| k < 16))
            .filter(|n| num(n, "x") > p.left && num(n, "y") < p.top + p.height)
            .map(|n| (num(&n, "x") - 1.0, num(&n, "y") - 10.0, 6.5 * n.text().unwrap().len() as f64 + 2.0, 12.0))
            .collect();
        assert_eq!(boxes.len(), 16, "every site numbered:\n{svg}");
        let overlap = |a: (f64, f64, f64, f64), b: (f64, f64, f64, f64)| a.0 < b.0 + b.2 && b.0 < a.0 + a.2 && a.1 < b.1 + b.3 && b.1 < a.1 + a.3;
        let r = (0.15 * p.width / 20.0).max(4.0);
        let placed = boxes.iter().filter(|b| {
            let others = boxes.iter().filter(|o| *o != *b).any(|o| overlap(**b, *o));
            let on_site = sites.iter().any(|s| overlap(**b, (p.px(s.at.0) - r, p.py(s.at.1) - r, 2.0 * r, 2.0 * r)));
            !others && !on_site
        });
        assert!(placed.count() >= 12, "{svg}");
        let scale = doc.descendants().find(|n| n.attribute("class") == Some("scale")).expect("a scale bar");
        assert!(
            scale.descendants().any(|n| n.text() == Some("2 nm")),
            "a 2 nm bar for a 20 nm box:\n{svg}"
        );
        assert!(svg.contains("class=\"skipped\""), "the skipped block is drawn");
        let ticks: Vec<&str> = doc.descendants().filter(|n| n.has_tag_name("text")).filter_map(|n| n.text()).collect();
        assert!(
            ticks.contains(&"x (nm)") && ticks.contains(&"-10") && ticks.contains(&"10"),
            "nm axes: {ticks:?}"
        );
    }
}
