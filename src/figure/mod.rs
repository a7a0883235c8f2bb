//! Figures drawn once and rendered twice: a figure is drawn on a [`canvas::Canvas`], which is
//! either an SVG document ([`svg::SvgCanvas`], for the HTML report and build.svg) or a pixel
//! buffer written as PNG ([`raster::Raster`], for slides). Both take the same primitives, so the
//! two files of a figure cannot disagree. No font files and no system libraries: SVG text names a
//! generic family, the PNG's text is the public-domain 8 × 8 bitmap font of the `font8x8` crate.

pub mod axes;
pub mod base64;
pub mod canvas;
pub mod colormap;
pub mod raster;
pub mod svg;
