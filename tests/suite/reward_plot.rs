//! docs/rewards.svg is drawn from the code's own reward functions; this test keeps it equal
//! (run with UPDATE_DOCS=1 to rewrite it after changing a reward).

use mamstm::config::input::{Input, Mode};
use mamstm::learn::reward::Reward;
use std::fmt::Write;

const W: f64 = 640.0;
const H: f64 = 300.0;
const PAD: f64 = 50.0;

/// A labelled, coloured curve of (d_{t+1}, r) points.
type Curve<'a> = (&'a str, &'a str, Vec<(f64, f64)>);

/// One panel: curves r(d_{t+1}) with labels.
fn panel(out: &mut String, x0: f64, title: &str, curves: &[Curve]) {
    let (pw, ph) = (W / 2.0 - PAD - 10.0, H - 2.0 * PAD);
    let (ymin, ymax) = (-1.5, 2.0);
    let sx = |d: f64| x0 + PAD + d / 5.0 * pw;
    let sy = |r: f64| PAD + (ymax - r) / (ymax - ymin) * ph;
    writeln!(
        out,
        r##"<text x="{:.1}" y="30" font-size="14" text-anchor="middle">{title}</text>"##,
        x0 + PAD + pw / 2.0
    )
    .unwrap();
    writeln!(
        out,
        r##"<rect x="{:.1}" y="{PAD}" width="{pw:.1}" height="{ph:.1}" fill="none" stroke="#333"/>"##,
        x0 + PAD
    )
    .unwrap();
    for r in [-1.0, 0.0, 1.0, 2.0] {
        let y = sy(r);
        writeln!(out, r##"<line x1="{:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#ddd"/><text x="{:.1}" y="{:.1}" font-size="11" text-anchor="end">{r}</text>"##, sx(0.0), sx(5.0), sx(0.0) - 4.0, y + 4.0).unwrap();
    }
    for d in 0..=5 {
        let x = sx(d as f64);
        writeln!(
            out,
            r##"<text x="{x:.1}" y="{:.1}" font-size="11" text-anchor="middle">{d}</text>"##,
            sy(ymin) + 15.0
        )
        .unwrap();
    }
    writeln!(
        out,
        r##"<text x="{:.1}" y="{:.1}" font-size="12" text-anchor="middle">distance after, d_t+1 (nm)</text>"##,
        x0 + PAD + pw / 2.0,
        H - 8.0
    )
    .unwrap();
    for (k, (label, colour, pts)) in curves.iter().enumerate() {
        let path: Vec<String> = pts.iter().map(|&(d, r)| format!("{:.1},{:.1}", sx(d), sy(r.clamp(ymin, ymax)))).collect();
        writeln!(
            out,
            r##"<polyline fill="none" stroke="{colour}" stroke-width="2" points="{}"/>"##,
            path.join(" ")
        )
        .unwrap();
        writeln!(
            out,
            r##"<text x="{:.1}" y="{:.1}" font-size="11" fill="{colour}">{label}</text>"##,
            sx(3.0),
            sy(1.8) + 14.0 * k as f64
        )
        .unwrap();
    }
}

fn svg() -> String {
    let input = Input::paper();
    let (v, l) = (Reward::new(&input, Mode::Vertical), Reward::new(&input, Mode::Lateral));
    let ds: Vec<f64> = (0..=100).map(|k| k as f64 * 0.05).collect();
    let curve = |f: &dyn Fn(f64) -> f32| ds.iter().map(|&d| (d, f(d) as f64)).collect::<Vec<_>>();
    let mut out = format!(r##"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif">"##);
    out.push('\n');
    let vertical = [
        ("d_t = 1 nm", "#1f77b4", curve(&|d| v.value(1.0, d as f32))),
        ("d_t = 2 nm", "#ff7f0e", curve(&|d| v.value(2.0, d as f32))),
        ("d_t = 4 nm", "#2ca02c", curve(&|d| v.value(4.0, d as f32))),
    ];
    panel(&mut out, 0.0, "vertical: tanh(Δd/a_max) + R_prec", &vertical);
    let lateral = [("any d_t", "#d62728", curve(&|d| l.value(0.0, d as f32)))];
    panel(&mut out, W / 2.0, "lateral: R_prec − 0.25 d_t+1/a_max", &lateral);
    out.push_str("</svg>\n");
    out
}

#[test]
fn docs_reward_plot_matches_the_code() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/rewards.svg");
    let want = svg();
    if std::env::var_os("UPDATE_DOCS").is_some() {
        std::fs::write(&path, &want).unwrap();
    }
    let have = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        have == want,
        "docs/rewards.svg is out of date: run `UPDATE_DOCS=1 cargo test --release --test reward_plot`"
    );
}
