//! The report page: one self-contained HTML file (styles and figures inline, no script, no
//! network), each figure also linked as the SVG and PNG files beside it.

use crate::figure::svg::escape;
use std::fmt::Write as _;

/// One figure of the page.
pub struct Figure {
    /// File stem of its SVG and PNG (`map` → map.svg, map.png).
    pub stem: &'static str,
    /// Caption.
    pub caption: String,
    /// The SVG document, inlined.
    pub svg: String,
}

/// Everything the page shows.
pub struct Page<'a> {
    /// Title (`Run 2026…-4aa3`).
    pub title: String,
    /// The outcome in words.
    pub outcome: String,
    /// Key figures as (name, value).
    pub figures_table: Vec<(String, String)>,
    /// The figures, in order.
    pub figures: &'a [Figure],
    /// Settings files as (name, text).
    pub settings: &'a [(String, String)],
    /// Where the report came from, for the footer.
    pub source: String,
}

/// The page's styles: readable at a laptop's width, two figures a row on a wide screen.
const STYLE: &str = "body{font-family:system-ui,sans-serif;margin:0 auto;max-width:1320px;padding:16px 24px;color:#222}\
h1{font-size:1.5em;margin:.2em 0}h2{font-size:1.15em;margin:1.2em 0 .4em}\
.outcome{font-size:1.05em;background:#f3f6fa;border-left:4px solid #1f5fa8;padding:8px 12px}\
table{border-collapse:collapse}td{padding:2px 14px 2px 0;vertical-align:top}td:first-child{color:#555}\
.figs{display:grid;grid-template-columns:repeat(auto-fit,minmax(560px,1fr));gap:18px}\
figure{margin:0;border:1px solid #ddd;padding:8px}figure svg{width:100%;height:auto;display:block}\
figcaption{font-size:.9em;color:#444;margin-top:4px}pre{background:#f7f7f7;padding:8px;overflow:auto;font-size:.85em}\
footer{color:#777;font-size:.85em;margin-top:2em}";

/// The page as HTML text.
pub fn render(p: &Page) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<title>{}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<h1>{}</h1>\n<p class=\"outcome\">{}</p>\n<table>\n",
        escape(&p.title),
        escape(&p.title),
        escape(&p.outcome)
    );
    for (k, v) in &p.figures_table {
        let _ = writeln!(s, "<tr><td>{}</td><td>{}</td></tr>", escape(k), escape(v));
    }
    s.push_str("</table>\n<h2>Figures</h2>\n<div class=\"figs\">\n");
    for f in p.figures {
        let _ = write!(
            s,
            "<figure id=\"{stem}\">\n{}<figcaption>{} · <a href=\"{stem}.svg\">SVG</a> · <a href=\"{stem}.png\">PNG</a></figcaption>\n</figure>\n",
            f.svg.trim_end(),
            escape(&f.caption),
            stem = f.stem
        );
    }
    s.push_str("</div>\n<h2>Settings</h2>\n");
    for (name, text) in p.settings {
        let _ = write!(
            s,
            "<details><summary>{}</summary>\n<pre>{}</pre>\n</details>\n",
            escape(name),
            escape(text)
        );
    }
    let _ = write!(s, "<footer>{}</footer>\n</body>\n</html>\n", escape(&p.source));
    s
}
