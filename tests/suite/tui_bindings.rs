//! Key-binding schema: overrides, duplicates, unknown actions, unparsable keys.

use mamstm::keymap::{Action, Bindings, Key, KeyError};
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use std::collections::BTreeMap;

fn cfg(pairs: &[(&str, &str)]) -> BTreeMap<String, String> {
    pairs.iter().map(|(a, k)| (a.to_string(), k.to_string())).collect()
}

#[test]
fn duplicate_binding_names_both_actions_and_the_key() {
    let err = Bindings::from_config(&cfg(&[("mode", "p")])).unwrap_err();
    assert_eq!(
        err,
        KeyError::Duplicate {
            key: "p".into(),
            first: "pause",
            second: "mode"
        }
    );
    assert_eq!(err.to_string(), "keys: `p` is bound to both `pause` and `mode`");
}

#[test]
fn unknown_action_and_bad_key_are_rejected() {
    let e = Bindings::from_config(&cfg(&[("paus", "p")])).unwrap_err().to_string();
    assert!(e.starts_with("keys.paus: unknown action (known: pause, mode"), "{e}");
    let e = Bindings::from_config(&cfg(&[("pause", "Ctrl-Bogus")])).unwrap_err().to_string();
    assert!(e.starts_with("keys.pause: `Ctrl-Bogus` is not a key"), "{e}");
}

#[test]
fn overrides_rebind_and_the_status_labels_follow() {
    let b = Bindings::from_config(&cfg(&[("pause", "Space"), ("quit", "Ctrl-q F10")])).unwrap();
    assert_eq!(b.action(&KeyEvent::new(KeyCode::Char(' '), KeyModifiers::NONE)), Some(Action::Pause));
    assert_eq!(b.action(&KeyEvent::new(KeyCode::Char('p'), KeyModifiers::NONE)), None);
    assert_eq!(b.action(&KeyEvent::new(KeyCode::Char('q'), KeyModifiers::CONTROL)), Some(Action::Quit));
    assert_eq!(b.labels(Action::Quit), "Ctrl-q/F10");
    assert_eq!(b.label(Action::Pause), "Space");
}

#[test]
fn shifted_letters_match_with_or_without_the_shift_flag() {
    let b = Bindings::default();
    assert_eq!(b.action(&KeyEvent::new(KeyCode::Char('E'), KeyModifiers::SHIFT)), Some(Action::EpsilonUp));
    assert_eq!(b.action(&KeyEvent::new(KeyCode::Char('E'), KeyModifiers::NONE)), Some(Action::EpsilonUp));
    assert_eq!(b.action(&KeyEvent::new(KeyCode::Left, KeyModifiers::SHIFT)), Some(Action::FineLeft));
    assert_eq!(b.action(&KeyEvent::new(KeyCode::BackTab, KeyModifiers::SHIFT)), Some(Action::PrevPage));
    assert_eq!(Key::parse("Shift-Up").unwrap().to_string(), "Shift-Up");
}

#[test]
fn settings_validation_rejects_bad_keys() {
    let text = "[keys]\npause = \"m\"\n";
    let s: mamstm::config::settings::Settings = toml::from_str(text).unwrap();
    let e = s.validate().unwrap_err().to_string();
    assert!(e.contains("`m` is bound to both `pause` and `mode`"), "{e}");
}

/// The shipped config names every action with its default keys and description, so a user who
/// edits it sees every binding there is (measure_mask was missing from it).
#[test]
fn the_shipped_config_lists_every_action_with_its_default() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/mamstm.toml")).unwrap();
    for &(_, name, keys, desc) in mamstm::keymap::ACTIONS {
        let line = format!("{name} = \"{keys}\"  # {desc}");
        assert!(text.lines().any(|l| l == line), "config/mamstm.toml lacks `{line}`");
    }
}
