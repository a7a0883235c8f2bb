//! Configuration: `input.json` (the learning problem) and `config/mamstm.toml` (the instrument,
//! safety limits, keys, UI). Every error names the file, the key path, the value and what is
//! allowed.

pub mod agent_kind;
pub mod createc;
pub mod envelope;
pub mod explain;
pub mod files;
pub mod grid;
pub mod input;
pub mod mask_file;
pub mod memory;
pub mod settings;
pub mod validate;

pub use files::{Common, load};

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

/// Parses text with serde, turning the error into a [`ConfigError`] with the key path.
pub fn parse_json<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, ConfigError> {
    // Windows editors write a UTF-8 byte-order mark; it is not JSON but means no harm.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let de = &mut serde_json::Deserializer::from_str(text);
    let value = serde_path_to_error::deserialize(&mut *de).map_err(|e| {
        // A syntax error's path ends in `?` (the segment being parsed is unknown): keep the part
        // that is known.
        let key = e.path().to_string();
        let key = key.trim_end_matches('?').trim_end_matches('.');
        ConfigError::message(if key == "." { "" } else { key }, plain(&e.inner().to_string()))
    })?;
    // Text after the closing brace is a paste or merge accident, not a second document.
    de.end()
        .map_err(|e| ConfigError::message("", format!("text after the end of the JSON document: {e}")))?;
    Ok(value)
}

/// serde's type names in words a user reads.
fn plain(msg: &str) -> String {
    msg.replace("expected f64", "expected a number")
        .replace("expected u64", "expected a whole number ≥ 0")
        .replace("expected u32", "expected a whole number ≥ 0")
        .replace("expected u16", "expected a whole number 0 … 65535")
        .replace("expected usize", "expected a whole number ≥ 0")
}

/// Parses TOML text with serde, turning the error into a [`ConfigError`] with the key path.
pub fn parse_toml<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, ConfigError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let de = toml::Deserializer::parse(text).map_err(|e| ConfigError::message("", one_line(&e.to_string())))?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        let key = e.path().to_string();
        let msg = plain(&one_line(&e.inner().to_string()));
        ConfigError::message(if key == "." { "" } else { &key }, msg)
    })
}

/// TOML errors span several lines (location, source excerpt, caret, message): one line of
/// message, location and excerpt.
fn one_line(s: &str) -> String {
    let lines: Vec<&str> = s.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
    let location = lines
        .iter()
        .find_map(|l| l.strip_prefix("TOML parse error "))
        .map(|l| l.trim_end_matches(':'));
    let excerpt = lines.iter().find_map(|l| {
        let (n, rest) = l.split_once('|')?;
        (!n.trim().is_empty() && n.trim().chars().all(|c| c.is_ascii_digit())).then(|| rest.trim())
    });
    let message = lines.last().copied().unwrap_or(s);
    match (location, excerpt) {
        (Some(loc), Some(ex)) => format!("{message} {loc} (`{ex}`)"),
        (Some(loc), None) => format!("{message} {loc}"),
        _ => message.to_string(),
    }
}

/// Reads a file, naming it in the error.
pub fn read_file(path: &Path) -> Result<String, ConfigError> {
    crate::util::read_text(path).map_err(|e| ConfigError::message("", format!("cannot read: {e}")).in_file(path))
}
