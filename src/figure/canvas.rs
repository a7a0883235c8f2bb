//! What a figure is drawn with: a few primitives in pixels (y down, as in SVG), each with its
//! paint; an SVG and a raster back-end implement them alike.

/// An sRGB colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rgb(pub u8, pub u8, pub u8);

impl Rgb {
    /// Black.
    pub const BLACK: Rgb = Rgb(0, 0, 0);
    /// White.
    pub const WHITE: Rgb = Rgb(255, 255, 255);
    /// Mid grey, for frames and grid lines.
    pub const GREY: Rgb = Rgb(128, 128, 128);

    /// `#rrggbb`.
    pub fn hex(self) -> String {
        format!("#{:02x}{:02x}{:02x}", self.0, self.1, self.2)
    }
}

/// How a mark is painted: its outline, its fill, their opacity, and for SVG readers a class and
/// a species name (`class="site" data-species="Ag"`).
#[derive(Debug, Clone, Copy)]
pub struct Paint<'a> {
    /// Outline colour (none: no outline).
    pub stroke: Option<Rgb>,
    /// Outline width, px.
    pub width: f64,
    /// Fill colour (none: not filled).
    pub fill: Option<Rgb>,
    /// Opacity of outline and fill, 0–1.
    pub opacity: f64,
    /// SVG class of the element (empty: none).
    pub class: &'a str,
    /// SVG `data-species` of the element.
    pub species: Option<&'a str>,
}

impl Default for Paint<'_> {
    fn default() -> Self {
        Self {
            stroke: None,
            width: 1.0,
            fill: None,
            opacity: 1.0,
            class: "",
            species: None,
        }
    }
}

impl<'a> Paint<'a> {
    /// An outline of `width` px.
    pub fn stroke(colour: Rgb, width: f64) -> Self {
        Self {
            stroke: Some(colour),
            width,
            ..Self::default()
        }
    }

    /// A fill.
    pub fn fill(colour: Rgb) -> Self {
        Self {
            fill: Some(colour),
            ..Self::default()
        }
    }

    /// The same paint with SVG class `class`.
    pub fn class(self, class: &'a str) -> Self {
        Self { class, ..self }
    }

    /// The same paint at `opacity`.
    pub fn opacity(self, opacity: f64) -> Self {
        Self { opacity, ..self }
    }

    /// The same paint naming a species.
    pub fn species(self, species: Option<&'a str>) -> Self {
        Self { species, ..self }
    }
}

/// Where a text's anchor point lies along it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    /// At its start (left).
    Start,
    /// At its middle.
    Middle,
    /// At its end (right).
    End,
}

/// An RGB image, row 0 at the top, to be drawn stretched over a rectangle.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbImage {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// `width × height` pixels, row-major from the top.
    pub pixels: Vec<Rgb>,
}

impl RgbImage {
    /// The image as PNG bytes (8-bit RGB).
    pub fn png(&self) -> Vec<u8> {
        let bytes: Vec<u8> = self.pixels.iter().flat_map(|p| [p.0, p.1, p.2]).collect();
        let mut out = Vec::new();
        let mut enc = png::Encoder::new(&mut out, self.width.max(1) as u32, self.height.max(1) as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        // Writing into memory fails only on a size that does not match, which cannot happen here.
        if let Ok(mut w) = enc.write_header() {
            let _ = w.write_image_data(&bytes);
        }
        out
    }
}

/// A surface to draw a figure on, in pixels with y down.
pub trait Canvas {
    /// Width and height, px.
    fn size(&self) -> (f64, f64);
    /// An open polyline through `pts`.
    fn polyline(&mut self, pts: &[(f64, f64)], paint: &Paint);
    /// A closed polygon.
    fn polygon(&mut self, pts: &[(f64, f64)], paint: &Paint);
    /// A circle of radius `r` about `c`.
    fn circle(&mut self, c: (f64, f64), r: f64, paint: &Paint);
    /// A text of `size` px whose baseline passes through `at`.
    fn text(&mut self, at: (f64, f64), size: f64, anchor: Anchor, colour: Rgb, text: &str);
    /// `img` stretched over the rectangle at `(x, y)` of `w` × `h` px, pixels kept sharp.
    fn image(&mut self, img: &RgbImage, x: f64, y: f64, w: f64, h: f64);
    /// Opens a group of SVG class `class` (drawn as usual on a raster).
    fn begin_group(&mut self, class: &str);
    /// Closes the last group opened.
    fn end_group(&mut self);

    /// A rectangle with its top-left corner at (x, y).
    fn rect(&mut self, x: f64, y: f64, w: f64, h: f64, paint: &Paint) {
        self.polygon(&[(x, y), (x + w, y), (x + w, y + h), (x, y + h)], paint);
    }

    /// A straight line.
    fn line(&mut self, a: (f64, f64), b: (f64, f64), paint: &Paint) {
        self.polyline(&[a, b], paint);
    }
}
