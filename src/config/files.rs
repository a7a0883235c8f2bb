//! Which files a command reads and the one rule for loading them: the default config path may be
//! absent (built-in defaults), a path the user named must exist.

use super::input::Input;
use super::settings::Settings;
use std::path::Path;

/// The config file read when `--config` is not given.
pub const DEFAULT_CONFIG: &str = "config/mamstm.toml";

/// Loads the settings; the file may be missing only when it is the default path.
pub fn load_settings(config: &Path) -> anyhow::Result<Settings> {
    let must_exist = config != Path::new(DEFAULT_CONFIG);
    Ok(Settings::load(config, must_exist)?)
}

/// Loads input.json and the config, cross-checked.
pub fn load(input: &Path, config: &Path) -> anyhow::Result<(Input, Settings)> {
    let loaded = Input::load(input)?;
    let settings = load_settings(config)?;
    settings.check_input(&loaded).map_err(|e| e.in_file(input))?;
    Ok((loaded, settings))
}
