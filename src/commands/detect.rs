//! `mamstm detect FILE`: read a scan, detect adsorbates of the expected size (input.json's
//! `moiety`, or `--size-nm` / `--atoms`), print them (text or JSON), optionally a PNG.

use crate::formats::{self, Direction};
use crate::vision::{DetectParams, Polarity, Report, Shape, detect};
use anyhow::Context;
use std::path::PathBuf;

/// `mamstm detect`.
#[derive(Debug, clap::Args)]
pub struct DetectArgs {
    /// A Nanonis .sxm or CreaTec .dat file, or a .gsf image a run kept.
    pub file: PathBuf,
    /// Channel name (default: Z).
    #[arg(long)]
    pub channel: Option<String>,
    /// Use the backward (right-to-left) frame instead of the forward one.
    #[arg(long)]
    pub backward: bool,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Also write a PNG of the levelled image with the detections marked.
    #[arg(long, value_name = "OUT")]
    pub png: Option<PathBuf>,
    /// Adsorbates as bumps, depressions, or decided from the image.
    #[arg(long, value_enum, default_value = "auto")]
    pub polarity: Polarity,
    /// Expected apparent size, nm: L (round) or L,W (default: input.json's moiety).
    #[arg(long, value_name = "L[,W]")]
    pub size_nm: Option<String>,
    /// The adsorbates are atoms: round, no orientation, touching neighbours always split.
    #[arg(long)]
    pub atoms: bool,
    /// The learning problem whose `moiety` sets the expected size (used when present).
    #[arg(long, value_name = "FILE", default_value = "input.json")]
    pub input: PathBuf,
    /// Segmentation threshold, noise σ.
    #[arg(long, default_value_t = DetectParams::default().threshold_sigma)]
    pub threshold_sigma: f64,
    /// Smallest feature, nm (default: 0.3 × the expected width).
    #[arg(long)]
    pub min_size_nm: Option<f64>,
    /// Largest feature, nm (default: 5 nm or 3.3 × the expected length).
    #[arg(long)]
    pub max_size_nm: Option<f64>,
}

/// Largest expected adsorbate, nm.
const MAX_SIZE_NM: f64 = 20.0;

/// The detector settings the flags and input.json ask for; one error line per bad flag.
pub fn params(args: &DetectArgs) -> anyhow::Result<DetectParams> {
    let moiety = if args.input.is_file() || args.input != std::path::Path::new("input.json") {
        crate::config::input::Input::load(&args.input)?.raw.moiety
    } else {
        crate::config::input::MoietyFile::default()
    };
    let (l, w) = match &args.size_nm {
        Some(text) => parse_size(text)?,
        None => (moiety.length_nm, moiety.width_nm),
    };
    let isotropic = args.atoms || (args.size_nm.is_none() && moiety.isotropic) || args.size_nm.as_ref().is_some_and(|t| !t.contains(','));
    let mut p = DetectParams::for_moiety(l, w, isotropic);
    p.polarity = args.polarity;
    let positive = |name: &str, v: f64, max: f64| {
        anyhow::ensure!(v.is_finite() && v > 0.0 && v <= max, "--{name} = {v}: must be in (0, {max}]");
        Ok(v)
    };
    p.threshold_sigma = positive("threshold-sigma", args.threshold_sigma, 1000.0)?;
    if let Some(v) = args.min_size_nm {
        p.min_size_nm = positive("min-size-nm", v, 100.0)?;
    }
    if let Some(v) = args.max_size_nm {
        p.max_size_nm = positive("max-size-nm", v, 1000.0)?;
    }
    anyhow::ensure!(
        p.min_size_nm < p.max_size_nm,
        "--min-size-nm {} must be below --max-size-nm {}",
        p.min_size_nm,
        p.max_size_nm
    );
    Ok(p)
}

/// `L` or `L,W` in nm, each in (0, 20].
fn parse_size(text: &str) -> anyhow::Result<(f64, f64)> {
    let bad = || anyhow::anyhow!("--size-nm '{text}': expected L or L,W in nm, each in (0, {MAX_SIZE_NM}]");
    let nums: Vec<f64> = text
        .split(',')
        .map(|t| t.trim().parse::<f64>().map_err(|_| bad()))
        .collect::<Result<_, _>>()?;
    if nums.is_empty() || nums.len() > 2 || nums.iter().any(|v| !(v.is_finite() && *v > 0.0 && *v <= MAX_SIZE_NM)) {
        return Err(bad());
    }
    Ok((nums[0], *nums.get(1).unwrap_or(&nums[0])))
}

/// Runs the subcommand.
pub fn run(args: &DetectArgs) -> anyhow::Result<()> {
    let params = params(args)?;
    let scan = formats::read(&args.file)?;
    let dir = if args.backward { Direction::Backward } else { Direction::Forward };
    let channel = scan.channel(args.channel.as_deref(), dir).with_context(|| {
        format!(
            "{}: no {:?} channel '{}' (channels: {})",
            args.file.display(),
            dir,
            args.channel.as_deref().unwrap_or("Z"),
            scan.channel_names().join(", ")
        )
    })?;
    let img = &channel.image;
    let report = detect(img, &params, Shape::Auto);
    let found = &report.detections;
    if let Some(out) = &args.png {
        crate::vision::png_out::write_png(img, found, out)?;
    }
    if args.json {
        println!("{}", serde_json::to_string(&json(&args.file, img, &report, &params))?);
    } else {
        print_table(&args.file, img, &report, &params);
    }
    Ok(())
}

/// The `--json` object; x_nm, y_nm are frame coordinates, lab_* instrument coordinates.
fn json(file: &std::path::Path, img: &crate::image::ScanImage, report: &Report, p: &DetectParams) -> serde_json::Value {
    let dets: Vec<serde_json::Value> = report
        .detections
        .iter()
        .map(|d| {
            serde_json::json!({
                "x_nm": d.frame_x_nm, "y_nm": d.frame_y_nm, "lab_x_nm": d.x_nm, "lab_y_nm": d.y_nm,
                "height": d.height, "size_nm": d.size_nm, "orientation_deg": d.orientation_deg,
                "edge": d.edge, "confidence": d.confidence,
            })
        })
        .collect();
    serde_json::json!({
        "file": file.display().to_string(), "channel": img.channel, "unit": img.unit,
        "pixel_nm": img.frame.pixel_nm().0, "frame": img.frame, "detections": dets,
        "expected": p.expected, "streak_rows": report.streak_rows,
    })
}

fn print_table(file: &std::path::Path, img: &crate::image::ScanImage, report: &Report, p: &DetectParams) {
    let (f, found, e) = (&img.frame, &report.detections, &p.expected);
    println!(
        "{}: channel {} ({}), {}×{} px, {:.3}×{:.3} nm, {:.4} nm/px",
        file.display(),
        img.channel,
        img.unit,
        f.pixels.0,
        f.pixels.1,
        f.size_nm.0,
        f.size_nm.1,
        f.pixel_nm().0
    );
    println!(
        "expected: {} {:.2}×{:.2} nm; {} streak line(s) repaired",
        if e.isotropic { "round" } else { "anisotropic" },
        e.length_nm,
        e.width_nm,
        report.streak_rows.len()
    );
    if let Some(g) = &report.ghost {
        println!(
            "double tip: {} ghost(s) dropped, copies at ({:.3}, {:.3}) nm from their adsorbates, {:.0} % of their height",
            g.dropped,
            g.offset_nm.0,
            g.offset_nm.1,
            100.0 * g.ratio
        );
    }
    println!("{} adsorbate(s); frame x, y from the lower-left corner; instrument x, y", found.len());
    println!(
        "{:>3} {:>9} {:>9} {:>11} {:>11} {:>10} {:>8} {:>7} {:>5} {:>5}",
        "#", "x nm", "y nm", "instr x nm", "instr y nm", "height", "size nm", "θ deg", "edge", "conf"
    );
    for (i, d) in found.iter().enumerate() {
        let theta = d.orientation_deg.map_or("-".to_string(), |t| format!("{t:.1}"));
        println!(
            "{:>3} {:>9.3} {:>9.3} {:>11.3} {:>11.3} {:>10.3e} {:>8.3} {:>7} {:>5} {:>5.2}",
            i,
            d.frame_x_nm,
            d.frame_y_nm,
            d.x_nm,
            d.y_nm,
            d.height,
            d.size_nm,
            theta,
            if d.edge { "yes" } else { "" },
            d.confidence
        );
    }
}
