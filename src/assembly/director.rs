//! The build on the session: after every move, the overview's detections are re-planned from
//! scratch (blocks knocked off, lost, picked up or newly arrived are simply what the overview
//! shows), the first move of the plan becomes the session's next goal list, and a block that
//! fails too often in a row is skipped. Every plan is journalled in `build.jsonl`.

use super::build_log::BuildLog;
use super::disturb::disturbed;
use super::labelled::Labelled;
use super::plan::{Blocked, Obstacle, Plan, PlanInput, plan};
use super::plan_view::{initial_view, label_species, view_of};
use super::report::{BuildReport, Labels, MoveReport};
use super::stray::{STRAYED, stray, stray_limits};
use super::structure::Structure;
use crate::geom::keep_out::KeepOut;
use crate::image::ScanFrame;
use crate::session::build_view::{BuildView, Interrupt};
use crate::session::director::{Directive, Director, MoveResult};
use crate::session::run::MoietyPlan;
use crate::vision::Detection;
use std::sync::{Arc, Mutex};
use std::time::Instant;

mod moving;

/// A lab position, nm.
type Point = (f64, f64);

/// A detection within this distance of a remembered block is that block, nm.
const SAME_BLOCK_NM: f64 = 1.0;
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
    /// The keep-out radius of each species (input.json `moiety.keep_out_nm`), nm.
    pub keep_out_nm: Vec<f64>,
    /// Failed moves in a row before a block is skipped.
    pub max_fails: u32,
}

/// The director of a build.
pub struct BuildDirector {
    structure: Structure,
    p: BuildParams,
    reference: Option<(f64, f64)>,
    /// Failed moves in a row per block, by where the block was last seen, and their weight
    /// (3 a failure, 1 a stray).
    fails: Vec<((f64, f64), u32, u32)>,
    skipped: Vec<(f64, f64)>,
    /// Skipped blocks near open sites, said once each.
    walls: super::walls::WallWatch,
    current: Option<(usize, (f64, f64))>,
    /// The other moieties of the move under way, each with the least distance the block may
    /// come to it.
    stray_limits: Vec<(Point, f64)>,
    /// What the tip keeps away from during the move under way.
    tip_keep_out: Vec<KeepOut>,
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
    /// The site of the last move started (its own site is no disturbance when it empties).
    last_site: Option<usize>,
    /// The move under way parks a block that walls in its site (`park.rs`).
    parking: bool,
    /// Blocks parked so far (at most two a site: parking never loops).
    parks: usize,
    /// Where the blocks the user skipped were left (never parked).
    user_skips: Vec<Point>,
}

/// How a parking move that got there ends (the report's `why`).
pub const PARKED: &str = "parked";

impl BuildDirector {
    /// A director; `journal` is the run directory's `build.jsonl`, which gets the structure now
    /// and every plan later.
    pub fn new(structure: Structure, p: BuildParams, journal: Option<std::path::PathBuf>) -> Result<(Self, Arc<Mutex<BuildReport>>), String> {
        let (mut d, report) = Self::open(structure, p, journal.map(|j| (j, None)))?;
        let mut line = d.structure.journalled();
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
            r.disturbances = prev.disturbances;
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
            stray_limits: Vec::new(),
            tip_keep_out: Vec::new(),
            last_filled: vec![],
            last_count: None,
            log,
            report: report.clone(),
            started: Instant::now(),
            time_before_s: 0.0,
            interrupted: None,
            last_site: None,
            parking: false,
            parks: 0,
            user_skips: vec![],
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
        self.end_move_disturbing(site, manipulations, reached, why, 0);
    }

    /// [`Self::end_move`] for a move whose next overview showed `disturbed` blocks knocked off.
    fn end_move_disturbing(&mut self, site: usize, manipulations: u32, reached: bool, why: &str, disturbed: u32) {
        self.journal(serde_json::json!({"move_end": {
            "site": site, "manipulations": manipulations, "reached": reached, "why": why, "disturbed": disturbed,
        }}));
        let mut r = self.report.lock().unwrap_or_else(|p| p.into_inner());
        r.moves.push(MoveReport {
            site,
            manipulations,
            reached,
            why: why.into(),
            disturbed,
        });
        if reached && why != PARKED {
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
    fn book(&mut self, last: &MoveResult, disturbed: u32, notes: &mut Vec<String>) {
        let Some((site, from)) = self.current.take() else { return };
        let near = |p: (f64, f64), q: (f64, f64)| (p.0 - q.0).hypot(p.1 - q.1) < SAME_BLOCK_NM;
        let k = self.fails.iter().position(|f| near(f.0, from));
        let why = if last.reached && self.parking { PARKED } else { last.why.as_str() };
        self.end_move_disturbing(site, last.manipulations, last.reached, why, disturbed);
        let report = self.report.clone();
        let mut r = report.lock().unwrap_or_else(|p| p.into_inner());
        if last.reached {
            let what = if std::mem::take(&mut self.parking) {
                format!("block parked off site {site}")
            } else {
                format!("site {site} reached")
            };
            notes.push(format!("build: {what} in {} manipulations", last.manipulations));
            if let Some(k) = k {
                self.fails.remove(k);
            }
            return;
        }
        let at = last.last_nm.unwrap_or(from);
        // A stray counts a third: a block that wandered near a neighbour is not immovable.
        let w = if last.why.starts_with(STRAYED) { 1 } else { 3 };
        let (n, weight) = match k {
            Some(k) => {
                let (_, n, weight) = self.fails[k];
                self.fails[k] = (at, n + 1, weight + w);
                (n + 1, weight + w)
            }
            None => {
                self.fails.push((at, 1, w));
                (1, w)
            }
        };
        notes.push(format!("build: move to site {site} failed ({}), {n} in a row for this block", last.why));
        if weight >= 3 * self.p.max_fails {
            self.skipped.push(at);
            r.skipped_nm.push([at.0, at.1]);
            notes.push(format!(
                "build: block at ({:.2}, {:.2}) nm skipped after {n} failed moves in a row",
                at.0, at.1
            ));
        }
    }

    /// The sites the last overview showed filled that this one shows open, other than the last
    /// move's own: counted in the report (on the move when `booked`, the move's end line is
    /// still to be written; otherwise on the last move that ended).
    fn count_disturbed(&mut self, sites: &[Point], seen: &[(Point, usize)], booked: bool) -> Vec<usize> {
        let d = disturbed(
            &self.last_filled,
            self.last_site,
            sites,
            &self.structure.site_species,
            seen,
            self.p.radius_nm,
        );
        if !d.is_empty() {
            let mut r = self.report.lock().unwrap_or_else(|p| p.into_inner());
            r.disturbances += d.len() as u32;
            if let (false, Some(m)) = (booked, r.moves.last_mut()) {
                m.disturbed += d.len() as u32;
            }
        }
        d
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
    fn changes(&mut self, plan: &Plan, n_blocks: usize, disturbed: &[usize], notes: &mut Vec<String>) {
        let filled: Vec<usize> = plan.filled.iter().map(|f| f.0).collect();
        for s in self.last_filled.iter().filter(|s| !filled.contains(s)) {
            let by = match self.last_site {
                Some(m) if disturbed.contains(s) => format!("; a disturbance by the move to site {m}"),
                _ => String::new(),
            };
            notes.push(format!("build: site {s} is no longer filled (block knocked off): re-planning{by}"));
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

    fn keep_out(&self) -> Vec<KeepOut> {
        self.tip_keep_out.clone()
    }

    fn strayed(&self, at: (f64, f64)) -> Option<String> {
        stray(&self.stray_limits, at)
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
                self.user_skips.push(at);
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
        let disturbed = self.count_disturbed(&sites, &pos, last.is_some());
        if let Some(l) = last {
            self.book(l, disturbed.len() as u32, &mut notes);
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
        self.changes(&plan, blocks.at.len() + skipped.at.len(), &disturbed, &mut notes);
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
            "blocked": plan.blocked, "disturbed": disturbed, "last_move": last.or(interrupted.as_ref()).map(|l| serde_json::json!({
                "reached": l.reached, "why": l.why, "manipulations": l.manipulations})),
        }}));
        let first_species = plan.moves.first().map(|m| blocks.species.get(m.block).copied().unwrap_or(0));
        let mut view = view_of(&plan, &sites, &self.skipped, n_plan);
        label_species(&mut view, &self.structure, first_species);
        self.view = Some(view);
        let parked = plan.moves.is_empty().then(|| self.park(&plan, &blocks.at, &fixed, &sites)).flatten();
        self.parking = parked.is_some();
        let Some(m) = plan.moves.first().or(parked.as_ref()) else {
            let (why, complete) = self.finish(&plan, &blocks.at, &fixed);
            return Directive::Done { why, notes, complete };
        };
        let k = m.block.checked_sub(blocks.at.len() + usize::from(self.reference.is_some()));
        let species = match k {
            Some(k) => skipped.species.get(k).copied().unwrap_or(0),
            None => blocks.species.get(m.block).copied().unwrap_or(0),
        };
        let (k, n) = (plan.filled.len(), sites.len());
        let to = m.path_nm.last().copied().unwrap_or(m.from_nm);
        if self.parking {
            notes.push(format!(
                "build: plan {n_plan}: {k} of {n} sites filled; the block at ({:.2}, {:.2}) nm walls in site {} and no site is left for it: parking it at ({:.2}, {:.2}) nm",
                m.from_nm.0, m.from_nm.1, m.site, to.0, to.1
            ));
        } else {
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
        }
        (self.current, self.last_site) = (Some((m.site, m.from_nm)), Some(m.site));
        self.journal(serde_json::json!({"move_start": {"plan": n_plan, "site": m.site, "from_nm": m.from_nm}}));
        self.stray_limits = stray_limits(m, &blocks.at, &fixed, self.structure.clearance_nm);
        self.tip_keep_out = self.tip_keep_out(m, &blocks, &skipped, &plan, &sites);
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
