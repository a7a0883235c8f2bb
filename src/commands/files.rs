//! The files every subcommand reads: `--input` and `--config`.

use crate::config::files::DEFAULT_CONFIG;
use crate::config::input::Input;
use crate::config::settings::Settings;
use clap::Args;
use std::path::PathBuf;

/// Files every subcommand reads.
#[derive(Debug, Clone, Args)]
pub struct Common {
    /// The learning problem (spaces, rewards, learning parameters).
    #[arg(long, value_name = "FILE", default_value = "input.json")]
    pub input: PathBuf,
    /// Instrument, safety limits, keys and UI settings.
    #[arg(long, value_name = "FILE", default_value = DEFAULT_CONFIG)]
    pub config: PathBuf,
}

impl Common {
    /// Loads both files, cross-checked (the default config may be absent).
    pub fn load(&self) -> anyhow::Result<(Input, Settings)> {
        crate::config::load(&self.input, &self.config)
    }
}

/// Where runs are, for `attach`, `ctl` and `runs`.
#[derive(Debug, Clone, Args)]
pub struct RunsDir {
    /// Where run directories are (default: config [journal] runs_dir).
    #[arg(long, value_name = "DIR")]
    pub runs_dir: Option<PathBuf>,
    /// The config file (for its runs_dir).
    #[arg(long, value_name = "FILE", default_value = DEFAULT_CONFIG)]
    pub config: PathBuf,
}

impl RunsDir {
    /// The runs directory: the flag, else the config's `[journal] runs_dir` (relative to the
    /// working directory, as a run writes them).
    pub fn dir(&self) -> anyhow::Result<PathBuf> {
        if let Some(d) = &self.runs_dir {
            return Ok(d.clone());
        }
        Ok(PathBuf::from(crate::config::files::load_settings(&self.config)?.journal.runs_dir))
    }
}
