//! `mamstm build --resume RUN_DIR`: what the run's `build.jsonl` says of the build so far (plans,
//! moves, skipped blocks, the reference, the last overview's blocks), for the director to go on
//! from. The agent's tables and counters come back through the session's own resume.

use super::report::MoveReport;
use crate::session::journal::lines::read_lines_capped;
use serde_json::Value;
use std::path::Path;

/// A lab position, nm.
type Point = (f64, f64);

/// The structure's copy in the run directory.
pub const STRUCTURE_COPY: &str = "structure.toml";

/// The build so far, as journalled.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Previous {
    /// Plans made.
    pub plans: u32,
    /// Every move that ended (the one under way at the interruption is not among them).
    pub moves: Vec<MoveReport>,
    /// Blocks skipped, lab nm (where the last plan saw them).
    pub skipped: Vec<Point>,
    /// The reference adsorbate as last seen, lab nm.
    pub reference: Option<Point>,
    /// Every block of the last overview (movable and skipped), lab nm.
    pub blocks: Vec<Point>,
    /// The species of each of `blocks` (a mixed build; all 0 otherwise).
    pub block_species: Vec<usize>,
    /// The block the last plan set moving: its start and its site (the simulator puts it back
    /// where the last manipulation left it).
    pub moving: Option<(Point, usize)>,
    /// The site of a move that started and has no end line (cut off by a kill); in journals
    /// without move lines, the last plan's move.
    pub under_way: Option<usize>,
    /// The journal has `move_start` / `move_end` lines (the plans' `last_move` is then not read:
    /// it repeats the end line before it).
    pub move_lines: bool,
    /// The plan whose move has started (a plan starts one move at most).
    started: Option<u32>,
    /// Sites filled at the last plan.
    pub filled: Vec<usize>,
    /// Blocks knocked off their sites by another block's move, over every plan.
    pub disturbances: u32,
    /// Bytes of complete lines (a torn last line is cut before appending).
    pub good_len: u64,
    /// Bytes of a torn last line (a kill mid-write), dropped: the resume says so.
    pub torn_bytes: u64,
    /// The build's time at the last plan, s, and when that plan was made (Unix s): a resumed
    /// build's report counts the time of every segment.
    pub last_plan_time: Option<(f64, f64)>,
    /// The structure as the build started with it (build.jsonl's first line).
    pub structure: Option<Value>,
    /// The simulator's blocks as scattered at the start, with their species (simulator builds).
    pub scattered: Vec<(Point, usize)>,
}

impl Previous {
    /// The build's time before the resume, s: up to the last plan, plus what ran after it until
    /// the run's last activity (`last_activity_s`, Unix s; status.json).
    pub fn time_before_s(&self, last_activity_s: Option<f64>) -> f64 {
        match self.last_plan_time {
            Some((t, at)) => t + last_activity_s.map_or(0.0, |l| (l - at).max(0.0)),
            None => 0.0,
        }
    }

    /// Manipulations of the moves that ended.
    pub fn manipulations(&self) -> u64 {
        self.moves.iter().map(|m| u64::from(m.manipulations)).sum()
    }
}

fn point(v: &Value) -> Option<Point> {
    Some((v.get(0)?.as_f64()?, v.get(1)?.as_f64()?))
}

fn points(v: &Value) -> Vec<Point> {
    v.as_array().map(|a| a.iter().filter_map(point).collect()).unwrap_or_default()
}

/// Most blocks (movable and skipped) a plan line may hold.
const MAX_BLOCKS: usize = 1000;
/// Most plans a build journal may number (a build re-plans after each of its moves).
const MAX_PLANS: u64 = 1_000_000;
/// Largest |coordinate| of a journalled position, nm (the scanner's whole range, generously).
const MAX_NM: f64 = 1e6;
/// Longest build time a plan line may carry, s (ten years).
const MAX_TIME_S: f64 = 3.2e8;

/// Refuses a position no instrument reaches (not finite, beyond ±[`MAX_NM`]).
fn check_points(key: &str, v: &[Point]) -> Result<(), String> {
    match v
        .iter()
        .find(|p| !(p.0.is_finite() && p.1.is_finite() && p.0.abs() <= MAX_NM && p.1.abs() <= MAX_NM))
    {
        Some(p) => Err(format!("{key}: ({}, {}) nm: allowed: finite, within ±{MAX_NM} nm", p.0, p.1)),
        None => Ok(()),
    }
}

/// The sites of the journalled structure (None before its line).
fn site_count(p: &Previous) -> Option<usize> {
    p.structure.as_ref()?.get("sites_nm")?.as_array().map(Vec::len)
}

/// Refuses a site index the structure does not have.
fn check_site(p: &Previous, key: &str, site: usize) -> Result<(), String> {
    match site_count(p) {
        Some(n) if site >= n => Err(format!("{key} = {site}: allowed: 0 … {} (the structure's sites)", n.saturating_sub(1))),
        _ => Ok(()),
    }
}

/// Longest line of build.jsonl read: a plan of [`MAX_BLOCKS`] blocks and as many sites is
/// under 200 KiB.
const MAX_LINE: usize = 1 << 20;

/// What build.jsonl's lines are.
const KINDS: &str = "allowed: an object with one of structure, plan, scatter, move_start, move_end, resume";

/// Reads `build.jsonl`; an error names the file and the line.
pub fn read(path: &Path) -> Result<Previous, String> {
    let l = read_lines_capped(path, crate::util::MAX_TEXT_BYTES, MAX_LINE)?;
    if l.is_empty() {
        return Err(format!("{}: missing or empty: not a build's run directory", path.display()));
    }
    let mut p = Previous {
        good_len: l.good_len,
        torn_bytes: l.torn_bytes,
        ..Default::default()
    };
    for (i, line) in l.iter().enumerate() {
        let bad = |m: &str| format!("{} line {}: {m}", path.display(), i + 1);
        let v: Value = serde_json::from_str(line).map_err(|e| bad(&format!("not JSON: {e}")))?;
        if let Some(plan) = v.get("plan") {
            take_plan(&mut p, plan).map_err(|m| bad(&m))?;
        } else if let (Some(s), None) = (v.get("structure"), &p.structure) {
            p.structure = Some(s.clone());
        } else if v.get("resume").is_some() {
            // That resume ended the move it found cut off (or there was nothing to end).
            p.under_way = None;
        } else if let Some(m) = v.get("move_start") {
            take_move_start(&mut p, m).map_err(|m| bad(&m))?;
        } else if let Some(m) = v.get("move_end") {
            take_move_end(&mut p, m).map_err(|m| bad(&m))?;
        } else if let Some(s) = v.get("scatter") {
            let at = points(&s["blocks_nm"]);
            if at.len() > MAX_BLOCKS {
                return Err(bad(&format!("{} scattered blocks: allowed: at most {MAX_BLOCKS}", at.len())));
            }
            let species = s["species"].as_array().cloned().unwrap_or_default();
            p.scattered = at
                .into_iter()
                .enumerate()
                .map(|(i, b)| (b, species.get(i).and_then(Value::as_u64).unwrap_or(0) as usize))
                .collect();
        } else if v.get("structure").is_none() {
            // Only the director writes this file: anything else was put there (30 million bare
            // `1` lines once passed, 13 s and 1.9 GB later).
            return Err(bad(&format!("not a line of a build journal; {KINDS}")));
        }
    }
    Ok(p)
}

/// A site index of a line, checked against the structure.
fn site_of(p: &Previous, key: &str, v: &Value) -> Result<usize, String> {
    let site = v.as_u64().map(|s| usize::try_from(s).unwrap_or(usize::MAX));
    let site = site.ok_or_else(|| format!("{key} = {v}: allowed: a site index"))?;
    check_site(p, key, site)?;
    Ok(site)
}

/// One `{"move_start": {"plan", "site", "from_nm"}}` line: a move of the last plan (one a plan),
/// under way until its end line.
fn take_move_start(p: &mut Previous, m: &Value) -> Result<(), String> {
    let site = site_of(p, "move_start.site", &m["site"])?;
    check_points("move_start.from_nm", point(&m["from_nm"]).as_slice())?;
    if p.under_way.is_some() && p.move_lines {
        return Err("move_start: a move is under way (its move_end is missing)".into());
    }
    if m["plan"].as_u64() != Some(u64::from(p.plans)) || p.started == Some(p.plans) {
        return Err(format!("move_start.plan = {}: allowed: {}, the last plan, once", m["plan"], p.plans));
    }
    (p.move_lines, p.under_way, p.started) = (true, Some(site), Some(p.plans));
    Ok(())
}

/// One `{"move_end": {"site", "manipulations", "reached", "why"}}` line: the end of the move
/// under way, a move of the report.
fn take_move_end(p: &mut Previous, m: &Value) -> Result<(), String> {
    let site = site_of(p, "move_end.site", &m["site"])?;
    // Under way: since its move_start, or (a journal begun by an older mamstm) its plan's move.
    if p.under_way != Some(site) {
        return Err(format!("move_end.site = {site}: no move to it is under way (its move_start is missing)"));
    }
    p.moves.push(move_report(site, m, "move_end")?);
    (p.move_lines, p.under_way) = (true, None);
    Ok(())
}

/// How a move ended, from a `move_end` line or a plan's `last_move`.
fn move_report(site: usize, m: &Value, key: &str) -> Result<MoveReport, String> {
    let count = m["manipulations"].as_u64().and_then(|n| u32::try_from(n).ok());
    Ok(MoveReport {
        site,
        manipulations: count.ok_or_else(|| format!("{key}.manipulations = {}: allowed: 0 … 2³² − 1", m["manipulations"]))?,
        reached: m["reached"]
            .as_bool()
            .ok_or_else(|| format!("{key}.reached = {}: allowed: true or false", m["reached"]))?,
        why: m["why"].as_str().unwrap_or_default().chars().take(500).collect(),
        disturbed: m["disturbed"].as_u64().map_or(0, |n| n.min(MAX_BLOCKS as u64) as u32),
    })
}

/// One `{"plan": …}` line: the move that ended before it (journals without move lines), then
/// the state it saw.
fn take_plan(p: &mut Previous, plan: &Value) -> Result<(), String> {
    let last = plan.get("last_move").filter(|v| !v.is_null());
    if let (Some(last), Some((_, site)), false) = (last, p.moving, p.move_lines) {
        p.moves.push(move_report(site, last, "last_move")?);
    }
    let n = plan["n"].as_u64().filter(|&n| n > u64::from(p.plans) && n <= MAX_PLANS);
    p.plans = n.ok_or_else(|| {
        format!(
            "plan.n = {}: allowed: {} … {MAX_PLANS}, after the plans before it",
            plan["n"],
            p.plans + 1
        )
    })? as u32;
    p.last_plan_time = plan["time_s"].as_f64().zip(plan["at_s"].as_f64());
    let knocked = plan["disturbed"].as_array().map_or(0, Vec::len).min(MAX_BLOCKS);
    p.disturbances = p.disturbances.saturating_add(knocked as u32);
    if let Some((t, at)) = p.last_plan_time
        && !((0.0..=MAX_TIME_S).contains(&t) && at.is_finite() && at >= 0.0)
    {
        return Err(format!(
            "plan.time_s = {t}, at_s = {at}: allowed: 0 … {MAX_TIME_S} s and a time since 1970"
        ));
    }
    p.reference = point(&plan["reference_nm"]);
    check_points("plan.reference_nm", p.reference.as_slice())?;
    let fixed = points(&plan["fixed_nm"]);
    check_points("plan.fixed_nm", &fixed)?;
    // The reference is the first fixed adsorbate; the rest are skipped blocks.
    p.skipped = fixed.into_iter().skip(usize::from(p.reference.is_some())).collect();
    let movable = points(&plan["blocks_nm"]);
    check_points("plan.blocks_nm", &movable)?;
    // A build's overview holds tens of blocks; a tampered file must not make planning endless.
    if movable.len() + p.skipped.len() > MAX_BLOCKS {
        return Err(format!(
            "{} blocks and skipped blocks: allowed: at most {MAX_BLOCKS}",
            movable.len() + p.skipped.len()
        ));
    }
    let labels = |key: &str, n: usize| -> Vec<usize> {
        // A species beyond the build's most is no species: read as 0, as a missing label is.
        let species = |k: &Value| {
            k.as_u64()
                .filter(|&k| k < crate::session::journal::layout::MAX_SPECIES as u64)
                .unwrap_or(0) as usize
        };
        let v: Vec<usize> = plan[key].as_array().map(|a| a.iter().map(species).collect()).unwrap_or_default();
        if v.len() == n { v } else { vec![0; n] }
    };
    p.block_species = labels("block_species", movable.len());
    p.block_species.extend(labels("skipped_species", p.skipped.len()));
    p.blocks = movable.into_iter().chain(p.skipped.iter().copied()).collect();
    let first = &plan["moves"][0];
    p.moving = point(&first["from_nm"]).zip(first["site"].as_u64().map(|s| usize::try_from(s).unwrap_or(usize::MAX)));
    if let Some((from, site)) = p.moving {
        check_points("plan.moves[0].from_nm", &[from])?;
        check_site(p, "plan.moves[0].site", site)?;
    }
    if !p.move_lines {
        p.under_way = p.moving.map(|m| m.1);
    }
    p.filled = plan["filled"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|f| f.get(0)?.as_u64())
                .map(|s| usize::try_from(s).unwrap_or(usize::MAX))
                .collect()
        })
        .unwrap_or_default();
    for &s in &p.filled {
        check_site(p, "plan.filled", s)?;
    }
    Ok(())
}

/// The simulated surface to rebuild: the last overview's blocks, the moving one where the last
/// manipulation left it (`last_seen`) when it had moved since that overview.
pub fn surface(prev: &Previous, moved_since: bool, last_seen: Option<Point>) -> Vec<Point> {
    let mut blocks = prev.blocks.clone();
    debug_assert_eq!(blocks.len(), prev.block_species.len());
    if let (true, Some((from, _)), Some(now)) = (moved_since, prev.moving, last_seen) {
        let d = |b: &Point| (b.0 - from.0).hypot(b.1 - from.1);
        if let Some(i) = (0..blocks.len()).min_by(|&a, &b| d(&blocks[a]).total_cmp(&d(&blocks[b]))) {
            blocks[i] = now;
        }
    }
    blocks
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::journal::layout::BUILD_JOURNAL;

    const JOURNAL: &str = r#"{"structure":{"sites_nm":[[0,0],[3,0]]}}
{"plan":{"n":1,"reference_nm":[-9.0,-6.0],"sites_nm":[[0,0],[3,0]],"blocks_nm":[[5,5],[6,6]],"fixed_nm":[[-9.0,-6.0]],"filled":[],"moves":[{"block":0,"site":0,"from_nm":[5,5],"path_nm":[[0,0]]}],"unassigned":[],"blocked":null,"last_move":null}}
{"plan":{"n":2,"reference_nm":[-9.0,-6.0],"sites_nm":[[0,0],[3,0]],"blocks_nm":[[0.1,0],[6,6]],"fixed_nm":[[-9.0,-6.0],[7,-7]],"filled":[[0,0]],"moves":[{"block":1,"site":1,"from_nm":[6,6],"path_nm":[[3,0]]}],"unassigned":[],"blocked":null,"last_move":{"reached":true,"why":"reached","manipulations":12}}}
{"plan":{"n":3,"#;

    #[test]
    fn the_journal_gives_back_moves_skips_and_the_move_under_way() {
        let t = tempfile::tempdir().unwrap();
        let path = t.path().join(BUILD_JOURNAL);
        std::fs::write(&path, JOURNAL).unwrap();
        let p = read(&path).unwrap();
        assert_eq!(p.plans, 2, "the torn third line is left out");
        assert_eq!(p.torn_bytes, "{\"plan\":{\"n\":3,".len() as u64, "and its bytes are told");
        assert_eq!(p.good_len as usize, JOURNAL.rfind('\n').unwrap() + 1);
        assert_eq!(p.moves.len(), 1);
        assert_eq!((p.moves[0].site, p.moves[0].manipulations, p.moves[0].reached), (0, 12, true));
        assert_eq!(p.reference, Some((-9.0, -6.0)));
        assert_eq!(p.skipped, vec![(7.0, -7.0)]);
        assert_eq!(p.blocks, vec![(0.1, 0.0), (6.0, 6.0), (7.0, -7.0)]);
        assert_eq!(p.block_species, vec![0, 0, 0], "one species: all 0");
        assert_eq!(p.time_before_s(Some(1e9)), 0.0, "plans without times (older builds)");
        assert_eq!(p.moving, Some(((6.0, 6.0), 1)));
        assert_eq!(p.filled, vec![0]);
        let s = surface(&p, true, Some((4.0, 2.0)));
        assert_eq!(s, vec![(0.1, 0.0), (4.0, 2.0), (7.0, -7.0)], "the moving block where it was left");
        assert_eq!(surface(&p, false, Some((4.0, 2.0))), p.blocks);
    }

    #[test]
    fn a_line_of_no_known_kind_is_refused() {
        let t = tempfile::tempdir().unwrap();
        let path = t.path().join(BUILD_JOURNAL);
        std::fs::write(&path, format!("{}\n1\n", JOURNAL.lines().next().unwrap())).unwrap();
        let e = read(&path).unwrap_err();
        assert!(
            e.contains("line 2: not a line of a build journal; allowed: an object with one of structure, plan"),
            "{e}"
        );
    }

    #[test]
    fn a_line_beyond_a_mebibyte_is_refused_before_it_is_parsed() {
        let t = tempfile::tempdir().unwrap();
        let path = t.path().join(BUILD_JOURNAL);
        let long = format!("{{\"note\":\"{}\"}}\n", "x".repeat(MAX_LINE));
        std::fs::write(&path, format!("{}\n{long}", JOURNAL.lines().next().unwrap())).unwrap();
        let e = read(&path).unwrap_err();
        assert!(e.contains("line 2:") && e.contains("allowed: at most 1024 KiB a line"), "{e}");
    }

    #[test]
    fn move_lines_give_the_moves_and_the_one_under_way() {
        let t = tempfile::tempdir().unwrap();
        let path = t.path().join(BUILD_JOURNAL);
        let lines = [
            r#"{"structure":{"sites_nm":[[0,0],[3,0]]}}"#,
            r#"{"plan":{"n":1,"moves":[{"site":0,"from_nm":[5,5]}],"last_move":null}}"#,
            r#"{"move_start":{"plan":1,"site":0,"from_nm":[5,5]}}"#,
            r#"{"move_end":{"site":0,"manipulations":7,"reached":false,"why":"interrupted: aborted"}}"#,
            r#"{"resume":{"after_plan":1,"manipulations":7}}"#,
            // last_move repeats the end line before it: not counted twice.
            r#"{"plan":{"n":2,"moves":[{"site":1,"from_nm":[6,6]}],"last_move":{"reached":false,"why":"x","manipulations":7}}}"#,
            r#"{"move_start":{"plan":2,"site":1,"from_nm":[6,6]}}"#,
        ];
        std::fs::write(&path, lines.join("\n") + "\n").unwrap();
        let p = read(&path).unwrap();
        assert_eq!(p.moves.len(), 1, "{:?}", p.moves);
        assert_eq!((p.moves[0].manipulations, p.moves[0].why.as_str()), (7, "interrupted: aborted"));
        assert_eq!((p.under_way, p.moving), (Some(1), Some(((6.0, 6.0), 1))));
        std::fs::write(&path, lines[..4].join("\n") + "\n").unwrap();
        assert_eq!(read(&path).unwrap().under_way, None, "ended: nothing under way");
        let bad = format!("{}\n{}\n", lines[0], r#"{"move_end":{"site":9,"manipulations":1}}"#);
        std::fs::write(&path, bad).unwrap();
        let e = read(&path).unwrap_err();
        assert!(e.contains("line 2: move_end.site = 9: allowed: 0 … 1"), "{e}");
        // Tampered: an end line twice, an end for another site, a start for an old plan or a
        // second start in one plan, a `reached` that is not a boolean.
        for (k, line, key) in [
            (4, lines[3], "line 5: move_end.site = 0: no move to it is under way"),
            (
                3,
                r#"{"move_end":{"site":1,"manipulations":7,"reached":false}}"#,
                "line 4: move_end.site = 1",
            ),
            (
                2,
                r#"{"move_start":{"plan":0,"site":0,"from_nm":[5,5]}}"#,
                "line 3: move_start.plan = 0: allowed: 1",
            ),
            (3, lines[2], "line 4: move_start: a move is under way"),
            (
                3,
                r#"{"move_end":{"site":0,"manipulations":7,"reached":"yes"}}"#,
                "line 4: move_end.reached = \"yes\": allowed: true or false",
            ),
        ] {
            let mut v: Vec<&str> = lines[..k].to_vec();
            v.push(line);
            std::fs::write(&path, v.join("\n") + "\n").unwrap();
            let e = read(&path).unwrap_err();
            assert!(e.contains(key), "{key}: {e}");
        }
    }

    #[test]
    fn a_mixed_builds_blocks_keep_their_species() {
        let t = tempfile::tempdir().unwrap();
        let path = t.path().join(BUILD_JOURNAL);
        let line = r#"{"plan":{"n":1,"time_s":12.5,"at_s":1000.0,"reference_nm":null,"blocks_nm":[[5,5],[6,6]],"block_species":[1,0],"fixed_nm":[[7,-7]],"skipped_species":[1],"filled":[],"moves":[],"last_move":null}}"#;
        std::fs::write(&path, format!("{line}\n")).unwrap();
        let p = read(&path).unwrap();
        assert_eq!(p.blocks, vec![(5.0, 5.0), (6.0, 6.0), (7.0, -7.0)]);
        assert_eq!(p.block_species, vec![1, 0, 1]);
        assert_eq!(p.time_before_s(Some(1003.0)), 15.5, "up to the plan, then to the last activity");
        assert_eq!(p.time_before_s(Some(990.0)), 12.5, "a clock step back adds nothing");
        assert_eq!(p.time_before_s(None), 12.5);
    }

    #[test]
    fn not_a_build_is_one_clear_line() {
        let t = tempfile::tempdir().unwrap();
        let e = read(&t.path().join(BUILD_JOURNAL)).unwrap_err();
        assert!(e.contains("build.jsonl: missing or empty: not a build's run directory"), "{e}");
        std::fs::write(t.path().join(BUILD_JOURNAL), "{\"plan\": {\"n\": \"x\"}}\n").unwrap();
        let e = read(&t.path().join(BUILD_JOURNAL)).unwrap_err();
        assert!(e.contains("line 1: plan.n = \"x\": allowed: 1 …"), "{e}");
    }

    #[test]
    fn a_tampered_journal_is_refused_naming_the_line_and_the_key() {
        // plan n 4294967295 wrapped to 0, a site index of 2⁶⁴ − 1 and `time_s: -1e308` reached
        // the report unchecked.
        let t = tempfile::tempdir().unwrap();
        let path = t.path().join(BUILD_JOURNAL);
        let head = r#"{"structure":{"sites_nm":[[0,0],[3,0]]}}"#;
        let plan = |body: &str| format!(r#"{head}{}{{"plan":{{{body}}}}}{}"#, "\n", "\n");
        for (body, key) in [
            (r#""n":4294967295"#, "plan.n = 4294967295"),
            (r#""n":1,"moves":[{"site":18446744073709551615,"from_nm":[1,1]}]"#, "plan.moves[0].site"),
            (r#""n":1,"filled":[[7,0]]"#, "plan.filled = 7"),
            (r#""n":1,"time_s":-1e308,"at_s":5.0"#, "plan.time_s"),
            (r#""n":1,"blocks_nm":[[1e300,0]]"#, "plan.blocks_nm"),
        ] {
            std::fs::write(&path, plan(body)).unwrap();
            let e = read(&path).unwrap_err();
            assert!(e.contains("line 2: ") && e.contains(key) && e.contains("allowed"), "{body}: {e}");
        }
        let twice = format!("{head}\n{{\"plan\":{{\"n\":1}}}}\n{{\"plan\":{{\"n\":1}}}}\n");
        std::fs::write(&path, twice).unwrap();
        assert!(read(&path).unwrap_err().contains("line 3: plan.n = 1"), "numbers only go up");
    }
}
