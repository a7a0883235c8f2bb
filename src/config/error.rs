//! One configuration problem (`file: key = value: allowed: …`) and the range checks that make it.

use std::fmt;
use std::path::Path;

/// One configuration problem, printed as `file: key = value: allowed: …`.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    /// The file the value came from, when known.
    pub file: Option<String>,
    /// Dotted key path, e.g. `action_space.v_step_mV`.
    pub key: String,
    /// The offending value as written (empty for parse errors).
    pub value: String,
    /// What would be accepted, or the parser's message.
    pub allowed: String,
}

impl ConfigError {
    /// A value outside its allowed range.
    pub fn field(key: &str, value: impl fmt::Display, allowed: &str) -> Self {
        Self {
            file: None,
            key: key.into(),
            value: compact(value.to_string()),
            allowed: allowed.into(),
        }
    }

    /// A problem that is not about one value (syntax, unknown key, I/O).
    pub fn message(key: &str, msg: impl Into<String>) -> Self {
        Self {
            file: None,
            key: key.into(),
            value: String::new(),
            allowed: msg.into(),
        }
    }

    /// Attaches the file name, unless a file is named already (an included file, such as the
    /// mask file input.json points to, is the more precise place).
    pub fn in_file(mut self, file: &Path) -> Self {
        self.file.get_or_insert_with(|| file.display().to_string());
        self
    }
}

/// A number as written short: `1e308` is shown so, not as its 309 digits.
fn compact(value: String) -> String {
    match value.parse::<f64>() {
        Ok(v) if value.len() > 24 => crate::util::short_num(v),
        _ => value,
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(file) = &self.file {
            write!(f, "{file}: ")?;
        }
        match (self.key.is_empty(), self.value.is_empty()) {
            (true, _) => write!(f, "{}", self.allowed),
            (false, true) => write!(f, "{}: {}", self.key, self.allowed),
            (false, false) => write!(f, "{} = {}: allowed: {}", self.key, self.value, self.allowed),
        }
    }
}

impl std::error::Error for ConfigError {}

/// Fails unless `v` is finite and within `lo … hi` (a key that makes a duration: no value
/// can overflow one), naming the key, the range and its unit.
pub fn within(key: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<(), ConfigError> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(ConfigError::field(key, crate::util::short_num(v), &format!("{lo} … {hi} {unit}")))
    }
}

/// Fails unless `v` is finite and > 0, naming the key.
pub fn positive(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::field(key, v, "> 0"))
    }
}

/// Fails when a path from a file holds a control character: a Windows path written in a TOML
/// `"…"` or JSON string turns `\r`, `\t`, `\n`, `\b`, `\f` into one (`"C:\runs"` is `C:` + CR +
/// `uns`). Either separator, drive letters and spaces are fine.
pub fn path_text(key: &str, path: &str) -> Result<(), ConfigError> {
    match path.chars().find(|c| c.is_control()) {
        None => Ok(()),
        Some(c) => Err(ConfigError::field(
            key,
            path.escape_debug(),
            &format!(
                "a path without control characters (found {:?}: a backslash escape? write Windows paths with forward slashes, \\\\ for each \\, or in TOML as a 'literal string')",
                c
            ),
        )),
    }
}
