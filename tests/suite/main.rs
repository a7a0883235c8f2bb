//! The integration tests, one binary: each file beside this one is the tests of one feature, and
//! the `*_common` folders are the scaffolding they share. One binary rather than one per file
//! because each binary links the whole library again: 68 of them took most of CI's build time
//! (docs/architecture.md, "Tests"). `cargo test --release --test suite -- FILE::` runs one file's tests.

// Shared scaffolding.
mod attach_common;
mod build_common;
mod journal_common;
mod sim_server_common;
mod spawn_common;
mod tmux_common;
mod tui_common;

// One module per feature.
mod adatom_input;
mod agent_bench;
mod agent_drift;
mod agent_model;
mod asm_sweep;
mod attach;
mod attach_nanonis;
mod attach_protocol;
mod bench_cli;
mod bench_curve;
mod bench_optimal;
mod bench_plateau;
mod bench_world;
mod build;
mod build_examples;
mod build_launch;
mod build_resume;
mod build_species;
mod build_steer;
mod cli;
mod config_fixtures;
mod createc_day_one;
mod createc_driver;
mod createc_units;
mod detect_bench;
mod detect_scale;
mod gsf_format;
mod harden_2;
mod harden_3;
mod harden_inputs;
mod harden_journal;
mod harden_scans;
mod idle_goals;
mod images_budget;
mod instrument_time;
mod journal_checkpoint;
mod journal_faults;
mod journal_figures;
mod journal_goals;
mod journal_images;
mod journal_kill;
mod lateral_mode;
mod layering;
mod learn_record;
mod locate_in_frame;
mod nanonis_codec;
mod nanonis_dialects;
mod nanonis_driver;
mod nanonis_errors;
mod paths;
mod preflight;
mod qtable_file;
mod ramps;
#[cfg(unix)]
mod report_browser;
mod report_html;
mod reward_plot;
mod run_lock;
mod runs_prune;
mod scan_files;
mod session_createc;
mod session_loop;
mod session_nanonis;
mod session_species;
mod signals;
mod sim_neighbours;
mod sim_species;
mod tui_bindings;
mod tui_build;
mod tui_keys;
mod tui_screen;
mod tui_tmux;
mod virtual_goals;
