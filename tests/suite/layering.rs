//! The module map stays navigable: no file-level import cycles in src/, and imports only point
//! down (front-ends → session → instrument, learn, vision → formats, config, geometry). Read from
//! the source text, so a new `use` that breaks the layering fails here.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Every .rs file under src/ by module path (`session::run::mask`; the crate root is "").
fn modules() -> BTreeMap<String, PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    walk(&src, &mut files);
    files
        .into_iter()
        .map(|p| {
            let rel = p.strip_prefix(&src).unwrap().with_extension("");
            let mut parts: Vec<String> = rel.iter().map(|c| c.to_string_lossy().into_owned()).collect();
            if matches!(parts.last().map(String::as_str), Some("mod" | "lib" | "main")) {
                parts.pop();
            }
            (parts.join("::"), p)
        })
        .collect()
}

/// The source without comments and without its `#[cfg(test)]` tail (tests may import anything).
fn code(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let text = text.split("#[cfg(test)]").next().unwrap_or_default();
    text.lines()
        .map(|l| l.split("//").next().unwrap_or_default())
        .collect::<Vec<_>>()
        .join("\n")
}

/// The longest module prefix of `path` that is a file.
fn resolve<'a>(path: &str, mods: &'a BTreeMap<String, PathBuf>) -> Option<&'a str> {
    let mut parts: Vec<&str> = path.split("::").filter(|s| !s.is_empty()).collect();
    while !parts.is_empty() {
        if let Some((k, _)) = mods.get_key_value(&parts.join("::")) {
            return Some(k);
        }
        parts.pop();
    }
    None
}

/// Paths in a file, written anywhere (`use` lines, expressions, re-exports): after `crate::`,
/// `self::`, `super::` (chains of them too), and after a child module's name in its parent
/// (`children`: the modules one level below `module`); `{a, b}` groups are expanded one level.
fn imported(module: &str, children: &BTreeSet<String>, text: &str) -> Vec<String> {
    let ident = |c: char| c.is_alphanumeric() || c == '_' || c == ':';
    // `super` of any file's module (a mod.rs is named for its folder) is its parent.
    let parent = |m: &str| m.rsplit_once("::").map_or(String::new(), |(p, _)| p.to_string());
    let mut prefixes = vec![("crate::".to_string(), String::new()), ("self::".to_string(), module.to_string())];
    let (mut up, mut base) = (String::new(), module.to_string());
    for _ in 0..4 {
        up.push_str("super::");
        base = parent(&base);
        prefixes.push((up.clone(), base.clone()));
    }
    for c in children {
        let name = c.rsplit("::").next().unwrap_or_default();
        prefixes.push((format!("{name}::"), c.clone()));
    }
    // Longest first, each place read once: `super::super::x` is not also `super::` + `super::x`.
    prefixes.sort_by_key(|p| std::cmp::Reverse(p.0.len()));
    let mut out = Vec::new();
    let mut taken: Vec<std::ops::Range<usize>> = Vec::new();
    for (prefix, base) in &prefixes {
        let mut from = 0;
        while let Some(i) = text[from..].find(prefix.as_str()).map(|i| i + from) {
            from = i + prefix.len();
            let before = text[..i].chars().last();
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') || taken.iter().any(|r| r.contains(&i)) {
                continue;
            }
            taken.push(i..from);
            let rest = &text[from..];
            let path: String = rest.chars().take_while(|&c| ident(c)).collect();
            let path = path.trim_end_matches(':').to_string();
            let join = |tail: &str| match (base.is_empty(), tail.is_empty()) {
                (true, _) => tail.to_string(),
                (false, true) => base.clone(),
                (false, false) => format!("{base}::{tail}"),
            };
            let after = rest[path.len()..].trim_start_matches("::");
            // `super::{a, b}` imports a and b, not the parent itself.
            if !(path.is_empty() && after.starts_with('{')) {
                out.push(join(&path));
            }
            if let Some(group) = after.strip_prefix('{').and_then(|g| g.split('}').next()) {
                for item in group.split(',') {
                    let item = item.trim().split([' ', ':']).next().unwrap_or_default();
                    if !item.is_empty() && item != "self" {
                        out.push(join(&if path.is_empty() { item.to_string() } else { format!("{path}::{item}") }));
                    }
                }
            }
        }
    }
    out
}

/// module → the file modules it imports.
fn graph() -> BTreeMap<String, BTreeSet<String>> {
    let mods = modules();
    let mut g = BTreeMap::new();
    for (m, path) in &mods {
        let children: BTreeSet<String> = mods
            .keys()
            .filter(|k| k.rsplit_once("::").map_or(!k.is_empty() && m.is_empty(), |(p, _)| p == m))
            .cloned()
            .collect();
        let deps: BTreeSet<String> = imported(m, &children, &code(path))
            .iter()
            .filter_map(|p| resolve(p, &mods))
            .filter(|d| d != m && !d.is_empty())
            .map(str::to_string)
            .collect();
        g.insert(m.clone(), deps);
    }
    g
}

/// A cycle through `start`, if any (depth-first search).
fn cycle_from(g: &BTreeMap<String, BTreeSet<String>>, start: &str) -> Option<Vec<String>> {
    fn dfs(g: &BTreeMap<String, BTreeSet<String>>, at: &str, start: &str, path: &mut Vec<String>, seen: &mut BTreeSet<String>) -> bool {
        for next in g.get(at).into_iter().flatten() {
            if next == start {
                return true;
            }
            if seen.insert(next.clone()) {
                path.push(next.clone());
                if dfs(g, next, start, path, seen) {
                    return true;
                }
                path.pop();
            }
        }
        false
    }
    let mut path = vec![start.to_string()];
    dfs(g, start, start, &mut path, &mut BTreeSet::new()).then_some(path)
}

#[test]
fn no_file_level_import_cycles() {
    let g = graph();
    assert!(g.len() > 50, "the source walk found only {} modules", g.len());
    // One cycle per group of files that reach each other, each said once.
    let mut seen = BTreeSet::new();
    let mut cycles = Vec::new();
    for m in g.keys() {
        if seen.contains(m) {
            continue;
        }
        if let Some(c) = cycle_from(&g, m) {
            seen.extend(c.iter().cloned());
            cycles.push(format!("{} → {m}", c.join(" → ")));
        }
    }
    // None at all, inside folders too: a folder's mod.rs holds no item its children use while
    // it uses them (such items live in a child file of their own).
    assert!(cycles.is_empty(), "{} import cycles:\n{}", cycles.len(), cycles.join("\n"));
}

#[test]
fn imports_point_down() {
    // (module prefix, what it must not import): the engine knows nothing of the front-ends, the
    // session nothing of the launcher, the lower layers nothing of the layers above them.
    let rules: &[(&str, &[&str])] = &[
        // Figures are drawn from plain data: nothing of the engine, the journal or the front-ends.
        (
            "figure",
            &[
                "config",
                "learn",
                "sim",
                "vision",
                "instrument",
                "session",
                "ui",
                "commands",
                "assembly",
                "runs",
                "host",
                "bench",
                "report",
                "formats",
            ],
        ),
        ("report", &["ui", "commands", "host"]),
        ("geom", &["config", "learn", "sim", "vision", "instrument", "session", "ui", "commands"]),
        // The spaces moved to config::space: config no longer reaches up into learn.
        ("config", &["session", "ui", "commands", "instrument", "vision", "bench", "learn"]),
        ("learn", &["session", "ui", "commands", "instrument", "vision", "sim", "bench"]),
        ("sim", &["session", "ui", "commands", "instrument", "learn", "bench"]),
        ("vision", &["session", "ui", "commands", "instrument", "learn"]),
        ("formats", &["session", "ui", "commands", "instrument", "learn", "vision", "config"]),
        ("instrument", &["session", "ui", "commands", "learn", "asm", "bench"]),
        ("asm", &["session", "ui", "commands"]),
        ("session", &["ui", "commands", "bench", "assembly", "host", "runs"]),
        ("bench", &["session", "ui", "commands", "instrument"]),
        // Above the session: the assembly directs it, the host serves it, runs reads its journals.
        ("assembly", &["ui", "commands", "host", "runs"]),
        ("runs", &["ui", "commands", "assembly"]),
        ("host", &["ui", "commands", "assembly"]),
    ];
    let g = graph();
    let mut bad = Vec::new();
    for (m, deps) in &g {
        let top = m.split("::").next().unwrap_or_default();
        for (layer, forbidden) in rules {
            if top == *layer {
                for d in deps {
                    let dtop = d.split("::").next().unwrap_or_default();
                    if forbidden.contains(&dtop) {
                        bad.push(format!("{m} imports {d}"));
                    }
                }
            }
        }
    }
    assert!(bad.is_empty(), "imports that point up:\n{}", bad.join("\n"));
}

#[test]
fn only_the_commands_know_the_command_line() {
    // The commands sit on top: nothing imports them, and clap is theirs alone (the engine's
    // enums get their `ValueEnum` in commands::values).
    let g = graph();
    let mut bad = Vec::new();
    for (m, deps) in &g {
        let top = m.split("::").next().unwrap_or_default();
        if top != "commands" && deps.iter().any(|d| d.split("::").next() == Some("commands")) {
            bad.push(format!("{m} imports the commands"));
        }
    }
    for (m, path) in modules() {
        if m.split("::").next() != Some("commands") && code(&path).contains("clap") {
            bad.push(format!("{m} uses clap"));
        }
    }
    assert!(g.keys().any(|m| m == "commands::run"), "the commands were found");
    assert!(bad.is_empty(), "the command line leaks below the commands:\n{}", bad.join("\n"));
}

#[test]
fn the_engine_does_not_use_the_terminal_crates() {
    let engine = [
        "geom",
        "config",
        "learn",
        "sim",
        "vision",
        "formats",
        "instrument",
        "asm",
        "session",
        "bench",
        "image",
        "assembly",
        "runs",
        "host",
        "preflight",
    ];
    let mut bad = Vec::new();
    for (m, path) in modules() {
        let top = m.split("::").next().unwrap_or_default().to_string();
        let text = code(&path);
        if engine.contains(&top.as_str()) && (text.contains("ratatui") || text.contains("crossterm")) {
            bad.push(m);
        }
    }
    assert!(bad.is_empty(), "engine modules using ratatui/crossterm: {bad:?}");
}

#[test]
fn a_cycle_is_found_when_there_is_one() {
    // The checker itself can fail: a made-up graph with a loop.
    let mut g = BTreeMap::new();
    g.insert("a".to_string(), BTreeSet::from(["b".to_string()]));
    g.insert("b".to_string(), BTreeSet::from(["c".to_string()]));
    g.insert("c".to_string(), BTreeSet::from(["a".to_string()]));
    assert_eq!(cycle_from(&g, "a"), Some(vec!["a".into(), "b".into(), "c".into()]));
    g.insert("c".to_string(), BTreeSet::new());
    assert_eq!(cycle_from(&g, "a"), None);
}

#[test]
fn imports_are_read_wherever_they_are_written() {
    // What the checker once missed: `super::` from a file that is not a mod.rs, chains of it,
    // paths inside expressions, groups, and a child's name in its parent.
    let children = BTreeSet::from(["a::b::kid".to_string()]);
    let text = "fn f() { super::sib::g(); super::super::top::h(); let x = crate::z::Y; }\nuse super::{one, two::Three};\npub use kid::K;";
    let got: BTreeSet<String> = imported("a::b", &children, text).into_iter().collect();
    for want in ["a::sib::g", "top::h", "z::Y", "a::one", "a::two", "a::b::kid::K"] {
        assert!(got.contains(want), "{want} not in {got:?}");
    }
    assert!(!got.contains("a"), "a group names its items, not the parent: {got:?}");
    let itself: Vec<String> = imported("a::b", &children, "use super::Item;");
    assert_eq!(itself, ["a::Item"], "an item of the parent is the parent's");
}
