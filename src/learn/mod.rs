//! The learning engine: binning, rewards, the Q-table, the ε-greedy agent with
//! virtual goals, and a plain reference implementation to check the fast one against.

pub mod agent;
pub mod change;
pub mod effects;
pub mod effects_file;
pub mod landing;
pub mod least;
mod memory;
pub mod naive;
pub mod polar;
pub mod pooled;
pub mod qfile;
pub mod qtable;
pub mod relearn;
pub mod reward;
mod tracker;
pub mod transition;
pub mod zero_runs;

pub use agent::{Agent, Choice};
pub use transition::Transition;
