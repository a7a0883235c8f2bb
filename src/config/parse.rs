//! input.json and TOML text to values, every error a [`ConfigError`] naming the key.

use super::error::ConfigError;
use std::path::Path;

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
    short_numbers(msg)
        .replace("expected f64", "expected a number")
        .replace("expected u64", "expected a whole number ≥ 0")
        .replace("expected u32", "expected a whole number ≥ 0")
        .replace("expected u16", "expected a whole number 0 … 65535")
        .replace("expected usize", "expected a whole number ≥ 0")
}

/// A parser's message with every number longer than 24 characters said short (`1e308`, not the
/// 309 digits the parser quotes).
fn short_numbers(msg: &str) -> String {
    let mut out = String::with_capacity(msg.len());
    let mut rest = msg;
    while let Some(i) = rest.find(|c: char| c.is_ascii_digit()) {
        let (before, from) = rest.split_at(i);
        out.push_str(before);
        let len = from.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(from.len());
        let number = &from[..len];
        match number.parse::<f64>() {
            Ok(v) if len > 24 => out.push_str(&crate::util::short_num(v)),
            _ => out.push_str(number),
        }
        rest = &from[len..];
    }
    out.push_str(rest);
    out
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
