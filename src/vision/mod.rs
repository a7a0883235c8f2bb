//! Moiety detection in STM height maps, in physical units: levelling on the background, binning
//! to a working pixel set by the expected adsorbate size, thresholded regions split at
//! scale-normalised LoG blobs, and per feature position, apparent height, size, confidence and
//! (for anisotropic moieties) head-to-tail orientation. Method: docs/detection.md.

pub mod benchmark;
pub mod blobs;
pub mod fit;
pub mod found;
pub mod ghost;
pub mod level;
pub mod lm;
pub mod measure;
pub mod overview;
pub mod pair_fit;
pub mod params;
pub mod pipeline;
pub mod png_out;
pub mod prepare;
pub mod refine;
pub mod relocate;
pub mod scenes;
pub mod score;
pub mod segment;
pub mod significance;
pub mod species;
pub mod split;
pub mod streak;

pub use crate::geom::wrap_deg;
pub use found::{Detection, Report, Shape};
pub use params::{DetectParams, Expected, Polarity};
pub use pipeline::{detect, detect_all, find_moiety, find_moiety_apart};
pub use species::{SpeciesProfile, check_distinguishable, detect_species};

#[cfg(test)]
mod species_tests;
#[cfg(test)]
mod tests;
