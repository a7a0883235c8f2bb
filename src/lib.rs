//! mamstm: autonomous single-molecule manipulation with an STM tip, learnt by tabular Q-learning
//! with virtual goals (after Ramsauer, Cartus, Hofmann, Comput. Phys. Commun. 2024).
//!
//! The engine (config, learn, sim, bench, instrument, session, vision, formats) knows nothing of
//! the terminal; `ui` holds the front-ends.

pub mod asm;
pub mod assembly;
pub mod bench;
pub mod blocking;
pub mod commands;
pub mod config;
pub mod figure;
pub mod formats;
pub mod geom;
pub mod host;
pub mod image;
pub mod instrument;
pub mod keymap;
pub mod learn;
pub mod plain_file;
pub mod preflight;
pub mod report;
pub mod runs;
pub mod session;
pub mod signals;
pub mod sim;
pub mod ui;
pub mod utc;
pub mod util;
pub mod vision;
