//! `mamstm report RUN_DIR`: what a scientist takes home from a run or a build — one
//! self-contained HTML page with the map (the STM image, paths, goals or sites, final
//! positions), manipulations per goal, the reward and distance traces, the instrument time, the
//! measured mask and the settings, plus each figure as SVG and PNG. Read from the run directory
//! alone, so it works for a finished, an aborted, a crashed or a resumed run, and on a copy taken
//! home.

pub mod asm_map;
pub mod backdrop;
pub mod charts;
pub mod html;
pub mod map;
pub mod outcome;
pub mod run_data;

use crate::figure::canvas::{Canvas, RgbImage};
use crate::figure::colormap::ColourMap;
use crate::figure::raster::Raster;
use crate::figure::svg::SvgCanvas;
use html::{Figure, Page};
use map::MapModel;
use run_data::RunData;
use std::path::{Path, PathBuf};

/// PNG pixels per figure pixel: sharp on a slide and on a high-density screen.
const PNG_SCALE: f64 = 2.0;
/// The page's name in the output directory.
pub const PAGE: &str = "report.html";
/// The default output directory, inside the run directory.
pub const DEFAULT_OUT: &str = "report";

/// What a report wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    /// The HTML page.
    pub page: PathBuf,
    /// Every file written, the page included.
    pub files: Vec<PathBuf>,
}

/// How a figure is drawn, on either back-end.
type Draw<'a> = Box<dyn Fn(&mut dyn Canvas) + 'a>;

/// A figure drawn once per back-end: its size and how to draw it.
struct Drawing<'a> {
    stem: &'static str,
    caption: String,
    size: (f64, f64),
    draw: Draw<'a>,
}

impl Drawing<'_> {
    /// The SVG document and the PNG bytes.
    fn render(&self, title: &str) -> (String, Vec<u8>) {
        let mut svg = SvgCanvas::new(self.size.0, self.size.1);
        (self.draw)(&mut svg);
        let mut png = Raster::new(self.size.0, self.size.1, PNG_SCALE);
        (self.draw)(&mut png);
        (svg.finish(title), png.finish().png())
    }
}

/// The map of a run directory and its backdrop.
fn map_of(d: &RunData) -> (MapModel, Option<RgbImage>, String) {
    let source = backdrop::Source::load(&d.images);
    let mut m = MapModel::of(d, source.as_ref().map(backdrop::Source::extent));
    let image = source.as_ref().and_then(|s| s.render(m.view, m.backdrop_pixels(), ColourMap::Grey));
    let what = source.map_or("no image kept (save_images = false)".to_string(), |s| s.what);
    m.title = what.clone();
    (m, image, what)
}

/// build.svg of the build in `run`: the final overview behind the sites and blocks, the paths,
/// axes in nm and a scale bar.
pub fn build_svg(run: &Path) -> Result<String, String> {
    let d = RunData::load(run)?;
    let (m, image, _) = map_of(&d);
    let (size, _) = m.layout();
    let mut c = SvgCanvas::new(size.0, size.1);
    m.draw(&mut c, image.as_ref());
    let filled = d.build.as_ref().and_then(|b| b["filled"].as_u64()).unwrap_or(0);
    let sites = m.build.as_ref().map_or(0, |b| b.sites.len());
    Ok(c.finish(&format!("build: {filled} of {sites} sites filled")))
}

/// Whether `out` may be written into: absent (it is made), or a directory that is not a link
/// when it lies at the fixed name inside the run directory.
fn prepare_out(run: &Path, out: &Path) -> anyhow::Result<()> {
    let fixed = out == run.join(DEFAULT_OUT);
    match std::fs::symlink_metadata(out) {
        Ok(m) if m.file_type().is_symlink() && fixed => {
            anyhow::bail!("{}: a link, not a directory: the report is not written through it", out.display())
        }
        Ok(m) if !m.is_dir() && !m.file_type().is_symlink() => anyhow::bail!("--out {}: not a directory", out.display()),
        Ok(_) => Ok(()),
        Err(_) => std::fs::create_dir_all(out).map_err(|e| anyhow::anyhow!("--out {}: {e}", out.display())),
    }
}

/// Writes the report of the run or build in `run` into `out` (default: `run/report`).
pub fn write(run: &Path, out: Option<&Path>) -> anyhow::Result<Written> {
    let d = RunData::load(run).map_err(anyhow::Error::msg)?;
    let out = out.map_or_else(|| run.join(DEFAULT_OUT), Path::to_path_buf);
    prepare_out(run, &out)?;
    let (m, image, what) = map_of(&d);
    let bars = charts::bars(&d);
    let build = d.build.is_some();
    let mut drawings = vec![Drawing {
        stem: "map",
        caption: format!(
            "The surface ({what}): each {} path, {}, final positions.",
            if build { "move's" } else { "goal's" },
            if build {
                "the structure's sites (green: filled, red: open) and the blocks"
            } else {
                "the goals (numbered) and, in red, each moiety's end with its distance to its last goal"
            }
        ),
        size: m.layout().0,
        draw: Box::new(|c: &mut dyn Canvas| m.draw(c, image.as_ref())),
    }];
    drawings.push(Drawing {
        stem: "per-goal",
        caption: if build {
            "Manipulations per move (red: did not reach its site), with the mean of those that did.".into()
        } else {
            "Manipulations per goal reached, with their mean.".into()
        },
        size: charts::SIZE,
        draw: Box::new(|c: &mut dyn Canvas| charts::per_goal(c, &bars, build)),
    });
    drawings.push(Drawing {
        stem: "reward",
        caption: "Reward of each manipulation.".into(),
        size: charts::SIZE,
        draw: Box::new(|c: &mut dyn Canvas| charts::rewards(c, &d)),
    });
    drawings.push(Drawing {
        stem: "distance",
        caption: "Distance from the moiety to its goal after each manipulation, nm.".into(),
        size: charts::SIZE,
        draw: Box::new(|c: &mut dyn Canvas| charts::distances(c, &d)),
    });
    if charts::has_instrument_time(&d) {
        drawings.push(Drawing {
            stem: "instrument-time",
            caption: "Instrument time over the manipulations, summed: imaging (the frames set and scanned) and the rest (pulses or drags, tip moves, feedback waits).".into(),
            size: charts::SIZE,
            draw: Box::new(|c: &mut dyn Canvas| charts::instrument_time(c, &d)),
        });
    }
    if let Some(mask) = &d.mask {
        drawings.push(Drawing {
            stem: "asm",
            caption: format!(
                "The Action Space Mask the run measured: {} (v, z) pairs, {} drags each.",
                mask.pairs.len(),
                mask.repeats
            ),
            size: asm_map::SIZE,
            draw: Box::new(move |c: &mut dyn Canvas| asm_map::draw(c, mask)),
        });
    }
    let mut files = Vec::new();
    let mut figures = Vec::new();
    for dr in &drawings {
        let (svg, png) = dr.render(&dr.caption);
        for (ext, bytes) in [("svg", svg.as_bytes()), ("png", png.as_slice())] {
            let p = out.join(format!("{}.{ext}", dr.stem));
            crate::util::atomic_write(&p, bytes).map_err(|e| anyhow::anyhow!("write {}: {e}", p.display()))?;
            files.push(p);
        }
        figures.push(Figure {
            stem: dr.stem,
            caption: dr.caption.clone(),
            svg,
        });
    }
    let page = Page {
        title: format!("{} {}", if build { "Build" } else { "Run" }, d.id),
        outcome: outcome::sentence(&d, &bars),
        figures_table: outcome::figures(&d),
        figures: &figures,
        settings: &d.settings,
        source: format!(
            "mamstm {} report of {}, written {}",
            env!("CARGO_PKG_VERSION"),
            crate::util::printable(&run.display().to_string()),
            crate::utc::utc_human(crate::utc::now_s())
        ),
    };
    let path = out.join(PAGE);
    crate::util::atomic_write(&path, html::render(&page).as_bytes()).map_err(|e| anyhow::anyhow!("write {}: {e}", path.display()))?;
    files.push(path.clone());
    Ok(Written { page: path, files })
}
