//! The plan of a build as a pure function of what is on the surface: which sites are filled
//! already, which block goes to which open site of its species (least total travel), in which
//! order, by which route, or why no safe plan exists.

use super::assign::assign_by_species;
use super::route::{NoRoute, path, too_near};
use serde::Serialize;

/// What the planner needs to know.
#[derive(Debug, Clone)]
pub struct PlanInput<'a> {
    /// Target sites, lab nm.
    pub sites: &'a [(f64, f64)],
    /// Building blocks detected, lab nm.
    pub blocks: &'a [(f64, f64)],
    /// Species of each site (index into the structure's species; same length as `sites`; an
    /// empty slice labels everything 0).
    pub site_species: &'a [usize],
    /// Species of each block (same length as `blocks`); a block only fills or goes to a site of
    /// its species.
    pub block_species: &'a [usize],
    /// Adsorbates that stay put and must be avoided (the reference, skipped blocks), lab nm.
    pub fixed: &'a [(f64, f64)],
    /// A block within this distance of a site fills it, nm.
    pub radius_nm: f64,
    /// Least distance between a moving block and any other moiety, nm.
    pub clearance_nm: f64,
    /// A fixed fill order (site indices), if any.
    pub order: Option<&'a [usize]>,
    /// Where moieties may go: [x0, y0, x1, y1], nm.
    pub bounds: [f64; 4],
}

/// One move: a block, its site, the points to visit (waypoints, then the site).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Move {
    /// Block index in the input.
    pub block: usize,
    /// Site index.
    pub site: usize,
    /// Where the block is, nm.
    pub from_nm: (f64, f64),
    /// Waypoints then the site, nm.
    pub path_nm: Vec<(f64, f64)>,
}

/// What stands in the way of a move.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Obstacle {
    /// The block on this (filled) site.
    Site(usize),
    /// A block not on a site.
    Block(usize),
    /// A fixed adsorbate (index in `fixed`).
    Fixed(usize),
}

/// Why no safe plan exists.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Blocked {
    /// The site that cannot be reached.
    pub site: usize,
    /// The block that was to go there.
    pub block: usize,
    /// What is in the way.
    pub obstacle: Obstacle,
}

/// The whole plan.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Plan {
    /// (site, block) pairs already in place: those blocks stay.
    pub filled: Vec<(usize, usize)>,
    /// The moves in order; the first is the next to do.
    pub moves: Vec<Move>,
    /// Open sites no block is left for.
    pub unassigned: Vec<usize>,
    /// Set when the moves stop short of the assignment: no safe order or route exists.
    pub blocked: Option<Blocked>,
}

/// Least route searches when looking for a safe order (each is a Dijkstra over a small graph).
const SEARCH_BUDGET: usize = 3000;

/// Plans the rest of a build; when no safe order exists, re-orders by [`repair`] (a filled
/// neighbour moves into the site it walls in) if that goes further.
pub fn plan(p: &PlanInput) -> Plan {
    let q = plan_unrepaired(p);
    match q.blocked {
        // A fixed order is the user's: it is kept, not repaired.
        Some(_) if p.order.is_none() => repair(p, &q).unwrap_or(q),
        _ => q,
    }
}

/// [`plan`] without the repairs (what a repair plans after its first move).
fn plan_unrepaired(p: &PlanInput) -> Plan {
    let filled = filled_sites(p);
    plan_with_pairs(p, assignment(p, &filled))
}

/// The (site, block) pairs of least total travel: every free block to an open site of its
/// species.
fn assignment(p: &PlanInput, filled: &[(usize, usize)]) -> Vec<(usize, usize)> {
    let taken: Vec<usize> = filled.iter().map(|f| f.1).collect();
    let free: Vec<usize> = (0..p.blocks.len()).filter(|b| !taken.contains(b)).collect();
    let open: Vec<usize> = (0..p.sites.len()).filter(|s| filled.iter().all(|f| f.0 != *s)).collect();
    let fb: Vec<(f64, f64)> = free.iter().map(|&b| p.blocks[b]).collect();
    let os: Vec<(f64, f64)> = open.iter().map(|&s| p.sites[s]).collect();
    let fk: Vec<usize> = free.iter().map(|&b| block_kind(p, b)).collect();
    let ok: Vec<usize> = open.iter().map(|&s| site_kind(p, s)).collect();
    let a = assign_by_species(&fb, &fk, &os, &ok);
    a.iter().enumerate().filter_map(|(k, b)| b.map(|b| (open[k], free[b]))).collect()
}

/// The plan that moves the given (site, block) pairs; open sites without a pair are unassigned.
fn plan_with_pairs(p: &PlanInput, pairs: Vec<(usize, usize)>) -> Plan {
    let filled = filled_sites(p);
    let unassigned = (0..p.sites.len())
        .filter(|s| filled.iter().all(|f| f.0 != *s) && pairs.iter().all(|q| q.0 != *s))
        .collect();
    let (moves, blocked) = order(p, &filled, pairs);
    Plan {
        filled,
        moves,
        unassigned,
        blocked,
    }
}

/// The move of block b to site s with every other moiety where `p` has it.
fn try_move_in(p: &PlanInput, b: usize, s: usize) -> Result<Move, Blocked> {
    let mut w = World {
        at: p.blocks.to_vec(),
        on_site: vec![None; p.blocks.len()],
    };
    for (site, block) in filled_sites(p) {
        w.on_site[block] = Some(site);
    }
    try_move(p, &w, s, b, &[])
}

/// The species of site s (0 when unlabelled).
fn site_kind(p: &PlanInput, s: usize) -> usize {
    p.site_species.get(s).copied().unwrap_or(0)
}

/// The species of block b (0 when unlabelled).
fn block_kind(p: &PlanInput, b: usize) -> usize {
    p.block_species.get(b).copied().unwrap_or(0)
}

/// Sites with a block of their species within the goal radius (each block fills one site at
/// most, the nearest). A block of another species on a site leaves it open (and is in the way).
fn filled_sites(p: &PlanInput) -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = Vec::new();
    for (s, site) in p.sites.iter().enumerate() {
        let d = |b: usize| (p.blocks[b].0 - site.0).hypot(p.blocks[b].1 - site.1);
        let best = (0..p.blocks.len())
            .filter(|&b| block_kind(p, b) == site_kind(p, s))
            .filter(|&b| d(b) < p.radius_nm && out.iter().all(|f| f.1 != b))
            .min_by(|&a, &b| d(a).total_cmp(&d(b)));
        if let Some(b) = best {
            out.push((s, b));
        }
    }
    out
}

/// The search state: where every block is, and which site each sits on.
#[derive(Clone)]
struct World {
    at: Vec<(f64, f64)>,
    on_site: Vec<Option<usize>>,
}

/// Orders the (site, block) pairs so every route is safe; depth-first with a budget, blocks
/// nearest the structure's centre first (they must leave before a ring closes around them).
fn order(p: &PlanInput, filled: &[(usize, usize)], mut pairs: Vec<(usize, usize)>) -> (Vec<Move>, Option<Blocked>) {
    let mut w = World {
        at: p.blocks.to_vec(),
        on_site: vec![None; p.blocks.len()],
    };
    for &(s, b) in filled {
        w.on_site[b] = Some(s);
    }
    if let Some(o) = p.order {
        // A fixed order: no reordering, the first impossible move is the answer.
        pairs.sort_by_key(|&(s, _)| o.iter().position(|&x| x == s));
        return sequence(p, &mut w, &pairs, true);
    }
    let c = centroid(p.sites);
    let dc = |b: usize| (p.blocks[b].0 - c.0).hypot(p.blocks[b].1 - c.1);
    pairs.sort_by(|a, b| dc(a.1).total_cmp(&dc(b.1)));
    let strict = search(p, &w, &pairs, false);
    if strict.1.is_none() {
        return strict;
    }
    // Two blocks that wall in each other's site (both dropped inside a dense patch): a block
    // still to be moved may stand within the clearance of a site, as with a fixed order.
    let relaxed = search(p, &w, &pairs, true);
    if relaxed.1.is_none() { relaxed } else { strict }
}

/// The depth-first search for a safe order from `w`; with `relaxed`, the blocks still to be
/// moved do not wall in a site.
fn search(p: &PlanInput, w: &World, pairs: &[(usize, usize)], relaxed: bool) -> (Vec<Move>, Option<Blocked>) {
    let mut best: (Vec<Move>, Option<Blocked>) = (vec![], None);
    let mut budget = SEARCH_BUDGET;
    let mut moves = Vec::new();
    let mut s = Search { p, pairs, relaxed };
    if s.dfs(&mut w.clone(), &mut vec![false; pairs.len()], &mut moves, &mut best, &mut budget) {
        return (moves, None);
    }
    if best.1.is_none() {
        // The budget ran out before any dead end was seen: the greedy order says how far it gets.
        return sequence(p, &mut w.clone(), pairs, relaxed);
    }
    best
}

/// What the depth-first search works on.
struct Search<'a, 'b> {
    p: &'a PlanInput<'b>,
    pairs: &'a [(usize, usize)],
    relaxed: bool,
}

impl Search<'_, '_> {
    /// Depth-first search for a safe order; keeps the longest partial order and its blocker.
    fn dfs(
        &mut self,
        w: &mut World,
        done: &mut Vec<bool>,
        moves: &mut Vec<Move>,
        best: &mut (Vec<Move>, Option<Blocked>),
        budget: &mut usize,
    ) -> bool {
        let (p, pairs) = (self.p, self.pairs);
        if moves.len() == pairs.len() {
            return true;
        }
        let mut first_block = None;
        for k in 0..pairs.len() {
            if done[k] || *budget == 0 {
                continue;
            }
            *budget -= 1;
            let (s, b) = pairs[k];
            let later: Vec<usize> = if self.relaxed {
                (0..pairs.len()).filter(|&q| !done[q] && q != k).map(|q| pairs[q].1).collect()
            } else {
                vec![]
            };
            match try_move(p, w, s, b, &later) {
                Ok(m) => {
                    let saved = (w.at[b], w.on_site[b]);
                    (w.at[b], w.on_site[b]) = (p.sites[s], Some(s));
                    done[k] = true;
                    moves.push(m);
                    if self.dfs(w, done, moves, best, budget) {
                        return true;
                    }
                    moves.pop();
                    done[k] = false;
                    (w.at[b], w.on_site[b]) = saved;
                }
                Err(blk) => {
                    first_block.get_or_insert(blk);
                }
            }
        }
        if first_block.is_some() && (best.1.is_none() || moves.len() > best.0.len()) {
            *best = (moves.clone(), first_block);
        }
        false
    }
}

/// The pairs in the given order; stops at the first that has no safe route. With `fixed` (the
/// file's order, which cannot put a block in the way first), a block still to be moved does not
/// wall in a site: it leaves later, and the start rule of `route::clear` lets it out.
fn sequence(p: &PlanInput, w: &mut World, pairs: &[(usize, usize)], fixed: bool) -> (Vec<Move>, Option<Blocked>) {
    let mut moves = Vec::new();
    for (k, &(s, b)) in pairs.iter().enumerate() {
        let later: Vec<usize> = if fixed { pairs[k + 1..].iter().map(|q| q.1).collect() } else { vec![] };
        match try_move(p, w, s, b, &later) {
            Ok(m) => {
                (w.at[b], w.on_site[b]) = (p.sites[s], Some(s));
                moves.push(m);
            }
            Err(blk) => return (moves, Some(blk)),
        }
    }
    (moves, None)
}

/// The route of block b to site s among every other moiety as it is at this point of the plan;
/// the blocks in `later` (still to be moved) may stand within the clearance of the site.
fn try_move(p: &PlanInput, w: &World, s: usize, b: usize, later: &[usize]) -> Result<Move, Blocked> {
    let mut obs: Vec<(f64, f64)> = Vec::new();
    let mut what: Vec<Obstacle> = Vec::new();
    for (j, &pos) in w.at.iter().enumerate().filter(|(j, _)| *j != b) {
        obs.push(pos);
        what.push(w.on_site[j].map_or(Obstacle::Block(j), Obstacle::Site));
    }
    for (j, &f) in p.fixed.iter().enumerate() {
        obs.push(f);
        what.push(Obstacle::Fixed(j));
    }
    let walls: Vec<(f64, f64)> = obs
        .iter()
        .zip(&what)
        .map(|(&o, w)| match w {
            Obstacle::Block(j) if later.contains(j) => (f64::INFINITY, f64::INFINITY),
            _ => o,
        })
        .collect();
    let found = match too_near(p.sites[s], &walls, p.clearance_nm, p.radius_nm) {
        Some(obstacle) => Err(NoRoute { obstacle }),
        None => path(w.at[b], p.sites[s], &obs, p.clearance_nm, p.bounds),
    };
    match found {
        Ok(path_nm) => Ok(Move {
            block: b,
            site: s,
            from_nm: w.at[b],
            path_nm,
        }),
        Err(NoRoute { obstacle }) => Err(Blocked {
            site: s,
            block: b,
            obstacle: what[obstacle],
        }),
    }
}

/// The mean of the sites.
fn centroid(sites: &[(f64, f64)]) -> (f64, f64) {
    let n = sites.len().max(1) as f64;
    let (x, y) = sites.iter().fold((0.0, 0.0), |a, s| (a.0 + s.0, a.1 + s.1));
    (x / n, y / n)
}

// The repair: when no safe order exists because a filled neighbour walls in a site (a block
// knocked off an inner site of a dense patch, or a block trapped inside a closed ring), the
// build re-orders instead of stopping: that neighbour's block moves into the walled site first,
// and its own site, now on the edge of what is built, is filled later from outside. It is taken
// only when the plan it leads to goes further than the blocked one.

/// A better plan than `blocked_plan` by the repair, if there is one.
fn repair(p: &PlanInput, blocked_plan: &Plan) -> Option<Plan> {
    let b = blocked_plan.blocked?;
    let Obstacle::Site(s) = b.obstacle else { return None };
    move_neighbour_in(p, blocked_plan, b, s).filter(|q| reach(q) > reach(blocked_plan))
}

/// How far a plan goes: moves it can make, and whether it ends unblocked.
fn reach(q: &Plan) -> (bool, usize) {
    (q.blocked.is_none(), q.moves.len())
}

/// The block on filled site `s` moves into the walled site `b.site` first; then the rest.
fn move_neighbour_in(p: &PlanInput, blocked_plan: &Plan, b: Blocked, s: usize) -> Option<Plan> {
    let &(_, on_s) = blocked_plan.filled.iter().find(|f| f.0 == s)?;
    if block_kind(p, on_s) != site_kind(p, b.site) {
        return None;
    }
    let first = try_move_in(p, on_s, b.site).ok()?;
    let mut blocks = p.blocks.to_vec();
    blocks[on_s] = p.sites[b.site];
    let after = PlanInput {
        blocks: &blocks,
        ..p.clone()
    };
    let rest = plan_unrepaired(&after);
    Some(Plan {
        filled: blocked_plan.filled.clone(),
        moves: std::iter::once(first).chain(rest.moves).collect::<Vec<Move>>(),
        unassigned: rest.unassigned,
        blocked: rest.blocked,
    })
}

#[cfg(test)]
mod tests;
