//! Paths in the config and on the command line, through the binary: spaces, either separator,
//! drive letters (on Windows: the temporary directory is `C:\…`), and the one clear error for a
//! Windows path whose backslashes a TOML or JSON string turned into control characters.

use crate::journal_common::*;
use std::path::Path;

/// The path as a Windows user writes it: backslashes on Windows, as is elsewhere.
fn backslashed(p: &Path) -> String {
    if cfg!(windows) {
        p.display().to_string().replace('/', "\\")
    } else {
        p.display().to_string()
    }
}

/// The same path with forward slashes (Windows accepts both).
fn forward(p: &Path) -> String {
    p.display().to_string().replace('\\', "/")
}

#[test]
fn paths_with_spaces_and_either_separator_work_end_to_end() {
    let t = tempfile::tempdir().unwrap();
    let root = t.path().join("instrument PC");
    for d in ["my input", "goals dir", "config dir"] {
        std::fs::create_dir_all(root.join(d)).unwrap();
    }
    let input = small_input(&root.join("my input"));
    let goals = root.join("goals dir").join("near goal.toml");
    std::fs::write(&goals, "goals_nm = [[0.8, 0.0]]\n").unwrap();
    let runs = root.join("runs here");
    // A TOML literal string keeps backslashes as they are.
    let cfg = root.join("config dir").join("mamstm.toml");
    std::fs::write(&cfg, format!("[journal]\nruns_dir = '{}'\n", backslashed(&runs))).unwrap();
    let o = mamstm(
        t.path(),
        &[
            "run",
            "--headless",
            "--fast",
            "--input",
            &forward(&input),
            "--config",
            &backslashed(&cfg),
            "--goals",
            &backslashed(&goals),
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", err(&o));
    let run = only_run(&runs);
    assert!(!records(&run).is_empty());
    let listed = mamstm(t.path(), &["runs", "--config", &forward(&cfg)]);
    let text = String::from_utf8_lossy(&listed.stdout);
    assert!(text.contains("finished"), "{text}{}", err(&listed));
    // Resumed by the other spelling of its path: finished, nothing left to do.
    let o = mamstm(
        t.path(),
        &["run", "--headless", "--fast", "--input", &backslashed(&input), "--resume", &forward(&run)],
    );
    assert_eq!(o.status.code(), Some(0), "{}", err(&o));
}

#[test]
fn a_backslash_escape_in_a_toml_path_is_one_clear_error() {
    let t = tempfile::tempdir().unwrap();
    small_input(t.path());
    // In a TOML "basic string" \r is a carriage return: C: + CR + "uns".
    let cfg = config(t.path(), "[journal]\nruns_dir = \"C:\\runs\"\n");
    let o = mamstm(t.path(), &["check", "--config", cfg.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let e = err(&o);
    assert_eq!(e.lines().count(), 1, "{e}");
    assert!(e.contains("journal.runs_dir") && e.contains("control character"), "{e}");
    assert!(e.contains("mamstm.toml"), "names the file: {e}");
}

#[test]
fn a_backslash_escape_in_the_mask_path_is_one_clear_error() {
    let t = tempfile::tempdir().unwrap();
    let p = small_input(t.path());
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
    // As JSON text "masks\new.json": \n is a newline.
    v["mask"] = "masks\new.json".into();
    std::fs::write(&p, v.to_string()).unwrap();
    let o = mamstm(t.path(), &["check"]);
    assert_eq!(o.status.code(), Some(1));
    let e = err(&o);
    assert_eq!(e.lines().count(), 1, "{e}");
    assert!(e.contains("mask") && e.contains("control character"), "{e}");
}
