//! The build on the session: after every move, the overview's detections are re-planned from
//! scratch (blocks knocked off, lost, picked up or newly arrived are simply what the overview
//! shows), the first move of the plan becomes the session's next goal list, and a block that
//! fails too often in a row is skipped. Every plan is journalled in `build.jsonl`.

use super::build_log::BuildLog;
use super::plan::{Blocked, Move, Obstacle, Plan, PlanInput, plan};
use super::plan_view::{initial_view, label_species, view_of};
use super::report::{BuildReport, Labels, MoveReport};
use super::route::min_clearance;
use super::structure::Structure;
use crate::image::ScanFrame;
use crate::session::build_view::{BuildView, Interrupt};
use crate::session::director::{Directive, Director, MoveResult};
use crate::session::run::MoietyPlan;
use crate::vision::Detection;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// A lab position, nm.
type Point = (f64, f64);

/// Positions with their species, side by side (the planner takes them apart).
#[derive(Debug, Default)]
struct Labelled {
    at: Vec<Point>,
    species: Vec<usize>,
}

impl Labelled {
    fn push(&mut self, p: Point, k: usize) {
        self.at.push(p);
        self.species.push(k);
    }
}

/// A detection within this distance of a remembered block is that block, nm.
const SAME_BLOCK_NM: f64 = 1.0;
/// A move stops when the block comes closer to another moiety than this fraction of what its
/// route keeps from it.
const STRAY_FRACTION: f64 = 0.5;
/// The reference is looked for this far from where it was last seen, nm.
const REFERENCE_REACH_NM: f64 = 1.5;

/// How a build is run.
#[derive(Debug, Clone)]
pub struct BuildParams {
    /// A block within this distance of its site fills it, nm (input.json goal.radius_nm).
    pub radius_nm: f64,
    /// The overview imaged before every plan.
    pub overview: ScanFrame,
    /// Where moieties may go, [x0, y0, x1, y1], nm.
    pub bounds: [f64; 4],
    /// Most manipulations of one move.
    pub move_budget: u32,
    /// Failed moves in a row before a block is skipped.
    pub max_fails: u32,
}

/// The director of a build.
pub struct BuildDirector {
    structure: Structure,
    p: BuildParams,
    reference: Option<(f64, f64)>,
    /// Failed moves in a row per block, by where the block was last seen.
    fails: Vec<((f64, f64), u32)>,
    skipped: Vec<(f64, f64)>,
    /// Skipped blocks near open sites, said once each.
    walls: super::walls::WallWatch,
    current: Option<(usize, (f64, f64))>,
    /// The other moieties of the move under way, each with the least distance allowed to it.
    keep_out: Vec<(Point, f64)>,
    last_filled: Vec<usize>,
    last_count: Option<usize>,
    log: Option<BuildLog>,
    report: Arc<Mutex<BuildReport>>,
    started: Instant,
    /// The build's time before this process (a resumed build), s.
    time_before_s: f64,
    /// The last plan, for front-ends.
    view: Option<BuildView>,
    /// A move the user ended, for the next plan's journal line (`last_move`).
    interrupted: Option<MoveResult>,
}

impl BuildDirector {
    /// A director; `journal` is the run directory's `build.jsonl`, which gets the structure now
    /// and every plan later.
    pub fn new(structure: Structure, p: BuildParams, journal: Option<std::path::PathBuf>) -> Result<(Self, Arc<Mutex<BuildReport>>), String> {
        let (mut d, report) = Self::open(structure, p, journal.map(|j| (j, None)))?;
        let mut line = journalled(&d.structure);
        line["radius_nm"] = serde_json::json!(d.p.radius_nm);
        d.journal(serde_json::json!({ "structure": line }));
        Ok((d, report))
    }

    /// A director that goes on from `prev` (build.jsonl of the run, whose torn tail is cut);
    /// `manipulations` is the run's journalled total, so a move under way at the interruption
    /// is reported as such; `time_before_s` the build's time so far.
    pub fn resume(
        structure: Structure,
        p: BuildParams,
        journal: std::path::PathBuf,
        prev: &super::resume::Previous,
        manipulations: u64,
        time_before_s: f64,
    ) -> Result<(Self, Arc<Mutex<BuildReport>>), String> {
        if prev.manipulations() > manipulations {
            return Err(format!(
                "{}: its moves took {} manipulations, but the run's journal holds {manipulations}: not this run's build journal, or edited",
                journal.display(),
                prev.manipulations()
            ));
        }
        let (mut d, report) = Self::open(structure, p, Some((journal, Some(prev.good_len))))?;
        (d.skipped, d.last_filled) = (prev.skipped.clone(), prev.filled.clone());
        // Cut off before its first plan, the build still has the structure's reference (it
        // was taken for a block and dragged into the structure).
        if prev.plans > 0 {
            d.reference = prev.reference;
        }
        d.last_count = (prev.plans > 0).then_some(prev.blocks.len());
        d.time_before_s = time_before_s;
        if let Some(v) = &mut d.view {
            v.plans = prev.plans;
            for &i in &prev.filled {
                if let Some(s) = v.sites.get_mut(i) {
                    s.filled = true;
                }
            }
        }
        {
            let mut r = report.lock().unwrap_or_else(|p| p.into_inner());
            r.moves = prev.moves.clone();
            r.manipulations_per_move = prev.moves.iter().filter(|m| m.reached).map(|m| m.manipulations).collect();
            r.skipped_nm = prev.skipped.iter().map(|s| [s.0, s.1]).collect();
            r.plans = prev.plans;
        }
        // A move cut off without its end line (kill -9, power): its manipulations are the ones
        // the run journalled beyond the moves that ended. Journalled now, so a later resume does
        // not merge it with the next one.
        let under_way = manipulations.saturating_sub(prev.manipulations());
        if let (Some(site), true) = (prev.under_way, under_way > 0) {
            let m = u32::try_from(under_way).unwrap_or(u32::MAX);
            d.end_move(site, m, false, "interrupted (resumed)");
        }
        d.journal(serde_json::json!({"resume": {"after_plan": prev.plans, "manipulations": manipulations}}));
        Ok((d, report))
    }

    /// The director and its report, the journal opened for appending (cut to its whole lines
    /// first when their length is given).
    fn open(
        structure: Structure,
        p: BuildParams,
        journal: Option<(std::path::PathBuf, Option<u64>)>,
    ) -> Result<(Self, Arc<Mutex<BuildReport>>), String> {
        let log = match journal {
            Some((path, good_len)) => Some(BuildLog::open(&path, good_len)?),
            None => None,
        };
        let report = Arc::new(Mutex::new(BuildReport::default()));
        let d = Self {
            view: Some(initial_view(&structure)),
            reference: structure.reference_nm,
            structure,
            p,
            fails: vec![],
            skipped: vec![],
            walls: Default::default(),
            current: None,
            keep_out: Vec::new(),
            last_filled: vec![],
            last_count: None,
            log,
            report: report.clone(),
            started: Instant::now(),
            time_before_s: 0.0,
            interrupted: None,
        };
        Ok((d, report))
    }

    /// Writes a line of the caller's to build.jsonl now (the simulator's scatter): the file has
    /// one writer, the director.
    pub fn record(&mut self, v: serde_json::Value) -> Result<(), String> {
        self.journal(v);
        self.flush_journal()
    }

    fn journal(&mut self, v: serde_json::Value) {
        if let Some(log) = &mut self.log {
            log.write(v.to_string());
        }
    }

    /// A move that ended (reached, failed, skipped, interrupted): one entry of the report's
    /// `moves` and one `{"move_end": …}` line of build.jsonl, which `--resume` reads back.
    fn end_move(&mut self, site: usize, manipulations: u32, reached: bool, why: &str) {
        self.journal(serde_json::json!({"move_end": {
            "site": site, "manipulations": manipulations, "reached": reached, "why": why,
        }}));
        let mut r = self.report.lock().unwrap_or_else(|p| p.into_inner());
        r.moves.push(MoveReport {
            site,
            manipulations,
            reached,
            why: why.into(),
        });
        if reached {
            r.manipulations_per_move.push(manipulations);
        }
        r.manipulations = r.moves.iter().map(|m| u64::from(m.manipulations)).sum();
    }

    /// Takes the reference out of the detections and follows it (drift).
    fn follow_reference(&mut self, pos: &mut Vec<(Point, usize)>, notes: &mut Vec<String>) {
        let Some(r) = self.reference else { return };
        let d = |p: &(Point, usize)| (p.0.0 - r.0).hypot(p.0.1 - r.1);
        match (0..pos.len())
            .filter(|&i| d(&pos[i]) < REFERENCE_REACH_NM)
            .min_by(|&a, &b| d(&pos[a]).total_cmp(&d(&pos[b])))
        {
            Some(i) => self.reference = Some(pos.remove(i).0),
            None => notes.push(format!(
                "build: reference adsorbate not found near ({:.2}, {:.2}) nm; sites not corrected",
                r.0, r.1
            )),
        }
    }

    /// Books the last move: reached resets the block's failures, a failure counts one more.
    fn book(&mut self, last: &MoveResult, notes: &mut Vec<String>) {
        let Some((site, from)) = self.current.take() else { return };
        let near = |p: (f64, f64), q: (f64, f64)| (p.0 - q.0).hypot(p.1 - q.1) < SAME_BLOCK_NM;
        let k = self.fails.iter().position(|f| near(f.0, from));
        self.end_move(site, last.manipulations, last.reached, &last.why);
        let report = self.report.clone();
        let mut r = report.lock().unwrap_or_else(|p| p.into_inner());
        if last.reached {
            notes.push(format!("build: site {site} reached in {} manipulations", last.manipulations));
            if let Some(k) = k {
                self.fails.remove(k);
            }
            return;
        }
        let at = last.last_nm.unwrap_or(from);
        let n = match k {
            Some(k) => {
                self.fails[k] = (at, self.fails[k].1 + 1);
                self.fails[k].1
            }
            None => {
                self.fails.push((at, 1));
                1
            }
        };
        notes.push(format!("build: move to site {site} failed ({}), {n} in a row for this block", last.why));
        if n >= self.p.max_fails {
            self.skipped.push(at);
            r.skipped_nm.push([at.0, at.1]);
            notes.push(format!(
                "build: block at ({:.2}, {:.2}) nm skipped after {n} failed moves in a row",
                at.0, at.1
            ));
        }
    }

    /// Splits detections into movable blocks and skipped ones (which become fixed obstacles),
    /// each with its species.
    fn split(&mut self, pos: Vec<(Point, usize)>) -> (Labelled, Labelled) {
        let mut blocks = Labelled::default();
        let mut fixed = Labelled::default();
        for (p, k) in pos {
            match self.skipped.iter_mut().find(|s| (s.0 - p.0).hypot(s.1 - p.1) < SAME_BLOCK_NM) {
                Some(s) => {
                    *s = p;
                    fixed.push(p, k);
                }
                None => blocks.push(p, k),
            }
        }
        (blocks, fixed)
    }

    /// A species' name for progress lines (empty for one species).
    fn species_word(&self, k: usize) -> String {
        match self.structure.species_names.get(k) {
            Some(n) if self.structure.species_names.len() > 1 => format!("{n} "),
            _ => String::new(),
        }
    }

    /// What changed since the last overview, in words.
    fn changes(&mut self, plan: &Plan, n_blocks: usize, notes: &mut Vec<String>) {
        let filled: Vec<usize> = plan.filled.iter().map(|f| f.0).collect();
        for s in self.last_filled.iter().filter(|s| !filled.contains(s)) {
            notes.push(format!("build: site {s} is no longer filled (block knocked off): re-planning"));
        }
        match self.last_count {
            Some(n) if n_blocks > n => notes.push(format!("build: {} new adsorbate(s) in the overview: re-planning", n_blocks - n)),
            Some(n) if n_blocks < n => notes.push(format!(
                "build: {} block(s) gone from the overview (lost or picked up): re-planning",
                n - n_blocks
            )),
            _ => {}
        }
        self.last_filled = filled;
        self.last_count = Some(n_blocks);
    }

    /// Why the plan cannot go on, in words.
    fn describe_blocked(&self, b: &Blocked, blocks: &[(f64, f64)], fixed: &[(f64, f64)]) -> String {
        let what = match b.obstacle {
            Obstacle::Site(s) => format!("the block on filled site {s}"),
            Obstacle::Block(j) => format!("the block at ({:.2}, {:.2}) nm", blocks[j].0, blocks[j].1),
            Obstacle::Fixed(j) if j == 0 && self.reference.is_some() => "the reference adsorbate".into(),
            Obstacle::Fixed(j) => format!("the skipped block at ({:.2}, {:.2}) nm", fixed[j].0, fixed[j].1),
        };
        format!(
            "no safe plan: site {} cannot be reached within clearance {} nm; obstacle: {what}",
            b.site, self.structure.clearance_nm
        )
    }
}

impl Director for BuildDirector {
    fn overview(&self) -> ScanFrame {
        self.p.overview
    }

    fn budget(&self) -> u32 {
        self.p.move_budget
    }

    fn track_radius(&self) -> f64 {
        // Below the clearance: a neighbour is at least a clearance from where the block was.
        0.9 * self.structure.clearance_nm
    }

    fn strayed(&self, at: (f64, f64)) -> Option<String> {
        stray(&self.keep_out, at)
    }

    fn view(&self) -> Option<BuildView> {
        self.view.clone()
    }

    fn flush_journal(&mut self) -> Result<(), String> {
        self.log.as_mut().map_or(Ok(()), BuildLog::flush)
    }

    fn stopped(&mut self, last: &MoveResult) {
        let Some((site, from)) = self.current.take() else { return };
        // The move ends here; a resume starts the next from a new plan.
        self.end_move(site, last.manipulations, false, &last.why);
        let Some(at) = last.last_nm else { return };
        let mut r = self.report.lock().unwrap_or_else(|p| p.into_inner());
        let mut blocks: Vec<Point> = r.blocks_nm.iter().map(|b| (b[0], b[1])).collect();
        let d = |b: &Point| (b.0 - from.0).hypot(b.1 - from.1);
        let Some(j) = (0..blocks.len()).min_by(|&a, &b| d(&blocks[a]).total_cmp(&d(&blocks[b]))) else {
            return;
        };
        blocks[j] = at;
        let sites: Vec<Point> = r.sites.iter().map(|s| (s.site_nm[0], s.site_nm[1])).collect();
        let (site_species, block_species) = (r.site_species.clone(), r.block_species.clone());
        let labels = Labels {
            names: &self.structure.species_names,
            sites: &site_species,
            blocks: &block_species,
        };
        r.measure(&sites, &blocks, labels, self.p.radius_nm);
    }

    fn interrupt(&mut self, what: Interrupt, last: &MoveResult) -> String {
        let Some((site, from)) = self.current.take() else {
            return format!("build: {}", what.why());
        };
        let at = last.last_nm.unwrap_or(from);
        self.interrupted = Some(MoveResult {
            why: what.why().into(),
            ..last.clone()
        });
        self.end_move(site, last.manipulations, false, what.why());
        let report = self.report.clone();
        let mut r = report.lock().unwrap_or_else(|p| p.into_inner());
        match what {
            Interrupt::Skip => {
                // Left where it is, avoided from now on, like a block that failed too often.
                self.fails.retain(|f| (f.0.0 - from.0).hypot(f.0.1 - from.1) >= SAME_BLOCK_NM);
                self.skipped.push(at);
                r.skipped_nm.push([at.0, at.1]);
                format!(
                    "build: skipped by the user: the block at ({:.2}, {:.2}) nm (for site {site}); re-planning",
                    at.0, at.1
                )
            }
            Interrupt::Replan => format!(
                "build: re-plan asked by the user: the move to site {site} stopped after {} manipulations",
                last.manipulations
            ),
        }
    }

    fn next(&mut self, seen: &[(Detection, usize)], last: Option<&MoveResult>) -> Directive {
        let mut notes = Vec::new();
        let mut pos: Vec<(Point, usize)> = seen.iter().map(|(d, k)| ((d.x_nm, d.y_nm), *k)).collect();
        self.follow_reference(&mut pos, &mut notes);
        let sites = self.structure.lab_sites(self.reference);
        if let Some(l) = last {
            self.book(l, &mut notes);
        }
        let (blocks, skipped) = self.split(pos);
        let fixed: Vec<(f64, f64)> = self.reference.iter().copied().chain(skipped.at.iter().copied()).collect();
        let input = PlanInput {
            sites: &sites,
            blocks: &blocks.at,
            site_species: &self.structure.site_species,
            block_species: &blocks.species,
            fixed: &fixed,
            radius_nm: self.p.radius_nm,
            clearance_nm: self.structure.clearance_nm,
            order: self.structure.order.as_deref(),
            bounds: self.p.bounds,
        };
        let plan = plan(&input);
        self.changes(&plan, blocks.at.len() + skipped.at.len(), &mut notes);
        let filled: Vec<usize> = plan.filled.iter().map(|f| f.0).collect();
        let need = self.structure.clearance_nm + self.p.radius_nm;
        notes.extend(self.walls.check(&skipped.at, &sites, &filled, need));
        let all: Vec<Point> = blocks.at.iter().chain(&skipped.at).copied().collect();
        let all_species: Vec<usize> = blocks.species.iter().chain(&skipped.species).copied().collect();
        let n_plan = {
            let mut r = self.report.lock().unwrap_or_else(|p| p.into_inner());
            r.plans += 1;
            let labels = Labels {
                names: &self.structure.species_names,
                sites: &self.structure.site_species,
                blocks: &all_species,
            };
            r.measure(&sites, &all, labels, self.p.radius_nm);
            r.manipulations = r.moves.iter().map(|m| m.manipulations as u64).sum();
            r.time_s = self.time_before_s + self.started.elapsed().as_secs_f64();
            r.plans
        };
        let interrupted = self.interrupted.take();
        let mixed = self.structure.species_names.len() > 1;
        let (time_s, at_s) = (self.time_before_s + self.started.elapsed().as_secs_f64(), crate::utc::now_s());
        self.journal(serde_json::json!({"plan": {
            "n": n_plan, "time_s": time_s, "at_s": at_s, "reference_nm": self.reference, "sites_nm": sites, "blocks_nm": blocks.at,
            "block_species": mixed.then_some(&blocks.species), "skipped_species": mixed.then_some(&skipped.species),
            "fixed_nm": fixed, "filled": plan.filled, "moves": plan.moves, "unassigned": plan.unassigned,
            "blocked": plan.blocked, "last_move": last.or(interrupted.as_ref()).map(|l| serde_json::json!({
                "reached": l.reached, "why": l.why, "manipulations": l.manipulations})),
        }}));
        let first_species = plan.moves.first().map(|m| blocks.species.get(m.block).copied().unwrap_or(0));
        let mut view = view_of(&plan, &sites, &self.skipped, n_plan);
        label_species(&mut view, &self.structure, first_species);
        self.view = Some(view);
        let Some(m) = plan.moves.first() else {
            let (why, complete) = self.finish(&plan, &blocks.at, &fixed);
            return Directive::Done { why, notes, complete };
        };
        let species = first_species.unwrap_or(0);
        let (k, n) = (plan.filled.len(), sites.len());
        notes.push(format!(
            "build: plan {n_plan}: {k} of {n} sites filled, {} moves left; next: {}block at ({:.2}, {:.2}) → site {} ({:.2}, {:.2}) nm via {} waypoint(s)",
            plan.moves.len(),
            self.species_word(species),
            m.from_nm.0,
            m.from_nm.1,
            m.site,
            sites[m.site].0,
            sites[m.site].1,
            m.path_nm.len() - 1
        ));
        self.current = Some((m.site, m.from_nm));
        self.journal(serde_json::json!({"move_start": {"plan": n_plan, "site": m.site, "from_nm": m.from_nm}}));
        self.keep_out = keep_out(m, &blocks.at, &fixed, self.structure.clearance_nm);
        Directive::Move {
            plan: MoietyPlan {
                position_nm: m.from_nm,
                goals: m.path_nm.clone(),
            },
            species,
            notes,
        }
    }
}

impl BuildDirector {
    /// The end of the build: complete, or why it stopped short.
    fn finish(&mut self, plan: &Plan, blocks: &[(f64, f64)], fixed: &[(f64, f64)]) -> (String, bool) {
        let mut r = self.report.lock().unwrap_or_else(|p| p.into_inner());
        let (k, n) = (r.filled, r.sites.len());
        if r.complete {
            return (format!("build complete: {k} of {n} sites filled within {} nm", self.p.radius_nm), true);
        }
        let why = match (&plan.blocked, plan.unassigned.is_empty()) {
            (Some(b), _) => self.describe_blocked(b, blocks, fixed),
            (None, false) if self.skipped.is_empty() => format!("no block left for site(s) {:?}", plan.unassigned),
            (None, false) => format!(
                "no block left for site(s) {:?}: {} block(s) skipped (failed --max-fails moves in a row, or skipped by the user)",
                plan.unassigned,
                self.skipped.len()
            ),
            (None, true) => "the blocks on the open sites are not within the goal radius".into(),
        };
        r.stopped = Some(why.clone());
        (format!("build stopped short: {k} of {n} sites filled; {why}"), false)
    }
}

/// The structure as build.jsonl's first line records it (and a resume compares its copy with).
pub fn journalled(s: &Structure) -> serde_json::Value {
    serde_json::json!({
        "sites_nm": s.sites_nm, "reference_nm": s.reference_nm, "species": s.species,
        "clearance_nm": s.clearance_nm, "order": s.order,
    })
}

/// Every other moiety of the overview with the least distance the moving block may come to it:
/// half of what its route keeps (at most half the clearance). Closer, a pulse meant for the block
/// may move the neighbour (the simulator's pulse reaches 3 nm) and the two end up touching, where
/// detection and tracking can no longer tell them apart.
fn keep_out(m: &Move, blocks: &[Point], fixed: &[Point], clearance: f64) -> Vec<(Point, f64)> {
    blocks
        .iter()
        .enumerate()
        .filter(|&(j, _)| j != m.block)
        .map(|(_, &c)| c)
        .chain(fixed.iter().copied())
        .map(|c| (c, STRAY_FRACTION * clearance.min(min_clearance(m.from_nm, &m.path_nm, c))))
        .collect()
}

/// Why a block at `at` has strayed: the first moiety it is closer to than allowed.
fn stray(keep_out: &[(Point, f64)], at: Point) -> Option<String> {
    let (c, lim) = keep_out.iter().find(|(c, lim)| (c.0 - at.0).hypot(c.1 - at.1) < *lim)?;
    Some(format!(
        "strayed to ({:.2}, {:.2}) nm, {:.2} nm from the moiety at ({:.2}, {:.2}) nm (kept: ≥ {lim:.2} nm)",
        at.0,
        at.1,
        (c.0 - at.0).hypot(c.1 - at.1),
        c.0,
        c.1
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_move_strays_within_half_of_what_its_route_keeps() {
        let m = Move {
            block: 0,
            site: 0,
            from_nm: (0.0, 0.0),
            path_nm: vec![(10.0, 0.0)],
        };
        // Block 1 is passed at 3 nm (limit: half the 2.5 nm clearance), block 2 starts 1.2 nm
        // off (limit 0.6 nm), the fixed adsorbate is 5.4 nm from the route's end.
        let blocks = [(0.0, 0.0), (5.0, 3.0), (0.0, -1.2)];
        let k = keep_out(&m, &blocks, &[(12.0, 5.0)], 2.5);
        let lims: Vec<f64> = k.iter().map(|c| c.1).collect();
        assert_eq!(lims.len(), 3, "the moving block is not its own obstacle");
        assert!(
            (lims[0] - 1.25).abs() < 1e-9 && (lims[1] - 0.6).abs() < 1e-9 && (lims[2] - 1.25).abs() < 1e-9,
            "{lims:?}"
        );
        assert_eq!(stray(&k, (0.0, 0.0)), None, "where it starts");
        assert_eq!(stray(&k, (5.0, 1.5)), None, "inside the clearance, but not half way");
        let why = stray(&k, (5.0, 2.0)).expect("1 nm from block 1");
        assert!(why.contains("(5.00, 3.00)"), "{why}");
        assert!(stray(&k, (0.3, -0.8)).expect("0.5 nm from block 2").contains("(0.00, -1.20)"));
    }
}
