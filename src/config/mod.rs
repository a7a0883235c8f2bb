//! Configuration: `input.json` (the learning problem) and `config/mamstm.toml` (the instrument,
//! safety limits, keys, UI). Every error names the file, the key path, the value and what is
//! allowed.

pub mod agent_kind;
pub mod createc;
pub mod envelope;
pub mod error;
pub mod explain;
pub mod files;
pub mod grid;
pub mod imaging;
pub mod input;
pub mod mask_file;
pub mod memory;
pub mod parse;
pub mod settings;
pub mod sim_timing;
pub mod space;
pub mod validate;

pub use error::{ConfigError, path_text, positive, within};
pub use files::load;
pub use parse::{parse_json, parse_toml, read_file};
