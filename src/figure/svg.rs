//! The SVG back-end: plain SVG 1.1 text, a generic font family, images inlined as PNG `data:`
//! URLs; the document scales to its container (`viewBox`) in a web page.

use super::canvas::{Anchor, Canvas, Paint, Rgb, RgbImage};
use std::fmt::Write as _;

/// An SVG document being drawn.
pub struct SvgCanvas {
    width: f64,
    height: f64,
    body: String,
}

impl SvgCanvas {
    /// An empty document of `width` × `height` px with a white background.
    pub fn new(width: f64, height: f64) -> Self {
        let mut c = Self {
            width,
            height,
            body: String::new(),
        };
        c.body.push_str("<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n");
        c
    }

    /// The finished document, with `title` as its `<title>`.
    pub fn finish(self, title: &str) -> String {
        format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w:.0}\" height=\"{h:.0}\" viewBox=\"0 0 {w:.0} {h:.0}\" font-family=\"sans-serif\">\n<title>{}</title>\n{}</svg>\n",
            escape(title),
            self.body,
            w = self.width,
            h = self.height,
        )
    }
}

/// Text for SVG and HTML: `&`, `<`, `>` and `"` escaped, control characters dropped.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\n' | '\t' => out.push(c),
            c if c.is_control() => {}
            c => out.push(c),
        }
    }
    out
}

/// The paint's attributes: class, species, fill, stroke, opacity.
fn attrs(p: &Paint) -> String {
    let mut s = String::new();
    if !p.class.is_empty() {
        let _ = write!(s, " class=\"{}\"", escape(p.class));
    }
    if let Some(sp) = p.species {
        let _ = write!(s, " data-species=\"{}\"", escape(sp));
    }
    let fill = p.fill.map_or("none".to_string(), Rgb::hex);
    let _ = write!(s, " fill=\"{fill}\"");
    if let Some(c) = p.stroke {
        let _ = write!(s, " stroke=\"{}\" stroke-width=\"{}\"", c.hex(), num(p.width));
    }
    if p.opacity < 1.0 {
        let _ = write!(s, " opacity=\"{}\"", num(p.opacity));
    }
    s
}

/// A number with at most one decimal (enough at pixel scale, short files).
fn num(v: f64) -> String {
    let r = (v * 10.0).round() / 10.0;
    if r == r.trunc() { format!("{r:.0}") } else { format!("{r:.1}") }
}

/// `x,y x,y …`.
fn points(pts: &[(f64, f64)]) -> String {
    let p: Vec<String> = pts.iter().map(|&(x, y)| format!("{},{}", num(x), num(y))).collect();
    p.join(" ")
}

impl Canvas for SvgCanvas {
    fn size(&self) -> (f64, f64) {
        (self.width, self.height)
    }

    fn polyline(&mut self, pts: &[(f64, f64)], paint: &Paint) {
        if pts.len() == 2 {
            let (a, b) = (pts[0], pts[1]);
            let _ = writeln!(
                self.body,
                "<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\"{}/>",
                num(a.0),
                num(a.1),
                num(b.0),
                num(b.1),
                attrs(paint)
            );
        } else if pts.len() > 2 {
            let _ = writeln!(self.body, "<polyline points=\"{}\"{}/>", points(pts), attrs(paint));
        }
    }

    fn polygon(&mut self, pts: &[(f64, f64)], paint: &Paint) {
        let _ = writeln!(self.body, "<polygon points=\"{}\"{}/>", points(pts), attrs(paint));
    }

    fn rect(&mut self, x: f64, y: f64, w: f64, h: f64, paint: &Paint) {
        let _ = writeln!(
            self.body,
            "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\"{}/>",
            num(x),
            num(y),
            num(w),
            num(h),
            attrs(paint)
        );
    }

    fn circle(&mut self, c: (f64, f64), r: f64, paint: &Paint) {
        let _ = writeln!(
            self.body,
            "<circle cx=\"{}\" cy=\"{}\" r=\"{}\"{}/>",
            num(c.0),
            num(c.1),
            num(r),
            attrs(paint)
        );
    }

    fn text(&mut self, at: (f64, f64), size: f64, anchor: Anchor, colour: Rgb, text: &str) {
        let anchor = match anchor {
            Anchor::Start => "",
            Anchor::Middle => " text-anchor=\"middle\"",
            Anchor::End => " text-anchor=\"end\"",
        };
        let fill = if colour == Rgb::BLACK {
            String::new()
        } else {
            format!(" fill=\"{}\"", colour.hex())
        };
        let _ = writeln!(
            self.body,
            "<text x=\"{}\" y=\"{}\" font-size=\"{}\"{anchor}{fill}>{}</text>",
            num(at.0),
            num(at.1),
            num(size),
            escape(text)
        );
    }

    fn image(&mut self, img: &RgbImage, x: f64, y: f64, w: f64, h: f64) {
        let _ = writeln!(
            self.body,
            "<image x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" preserveAspectRatio=\"none\" style=\"image-rendering:pixelated\" href=\"data:image/png;base64,{}\"/>",
            num(x),
            num(y),
            num(w),
            num(h),
            super::base64::encode(&img.png())
        );
    }

    fn begin_group(&mut self, class: &str) {
        let _ = writeln!(self.body, "<g class=\"{}\">", escape(class));
    }

    fn end_group(&mut self) {
        self.body.push_str("</g>\n");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_document_parses_and_escapes_what_it_is_given() {
        let mut c = SvgCanvas::new(100.0, 50.0);
        c.circle((10.0, 10.0), 3.0, &Paint::stroke(Rgb::BLACK, 2.0).class("site").species(Some("A<&>\"")));
        c.text((5.0, 40.0), 11.0, Anchor::Middle, Rgb::GREY, "</text><script>");
        c.rect(1.0, 2.0, 3.0, 4.0, &Paint::fill(Rgb::WHITE));
        c.polyline(&[(0.0, 0.0), (1.0, 1.0), (2.0, 0.5)], &Paint::stroke(Rgb::BLACK, 1.0));
        let img = RgbImage {
            width: 2,
            height: 1,
            pixels: vec![Rgb::BLACK, Rgb::WHITE],
        };
        c.image(&img, 0.0, 0.0, 10.0, 5.0);
        let svg = c.finish("t & t");
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let circle = doc.descendants().find(|n| n.has_tag_name("circle")).unwrap();
        assert_eq!(circle.attribute("data-species"), Some("A<&>\""));
        let text = doc.descendants().find(|n| n.has_tag_name("text")).unwrap();
        assert_eq!(text.text(), Some("</text><script>"));
        assert_eq!(doc.descendants().filter(|n| n.has_tag_name("rect")).count(), 2);
        let href = doc.descendants().find(|n| n.has_tag_name("image")).unwrap().attribute("href").unwrap();
        assert!(href.starts_with("data:image/png;base64,iVBORw0KGgo"), "{href}");
    }
}
