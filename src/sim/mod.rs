//! The built-in stochastic simulator of a moiety (paper section 2.1) and its lateral model.

pub mod contact;
pub mod model;
pub mod render;
pub mod rng;
pub mod tip_change;

pub use model::{LateralOutcome, ResponseModel};
