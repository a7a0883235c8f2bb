//! Planner tests: blocks in place stay, routes keep the clearance, an impossible plan names the
//! obstacle site.

use super::*;
use crate::assembly::route::min_clearance;
use proptest::prelude::*;

const B: [f64; 4] = [-20.0, -20.0, 20.0, 20.0];

fn input<'a>(sites: &'a [(f64, f64)], blocks: &'a [(f64, f64)], fixed: &'a [(f64, f64)]) -> PlanInput<'a> {
    PlanInput {
        sites,
        blocks,
        site_species: &[],
        block_species: &[],
        fixed,
        radius_nm: 0.3,
        clearance_nm: 2.0,
        order: None,
        bounds: B,
    }
}

fn ring(n: usize, r: f64) -> Vec<(f64, f64)> {
    (0..n)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            (r * a.cos(), r * a.sin())
        })
        .collect()
}

/// The least distance from `o` to the legs `from` → path, by sampling every leg each 0.005 nm
/// (independent of the planner's own segment distance).
fn sampled_clearance(from: (f64, f64), path: &[(f64, f64)], o: (f64, f64)) -> f64 {
    let mut a = from;
    let mut best = f64::INFINITY;
    for &b in path {
        let steps = ((b.0 - a.0).hypot(b.1 - a.1) / 0.005).ceil().max(1.0) as usize;
        for k in 0..=steps {
            let t = k as f64 / steps as f64;
            let p = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            best = best.min((o.0 - p.0).hypot(o.1 - p.1));
        }
        a = b;
    }
    best
}

/// Replays a plan and checks docs/build.md's rules on every leg against every other moiety
/// where it is at that time: the move ends on its site; it passes no moiety closer than
/// `clearance_nm`, but for one that is closer already where the block starts or at the site
/// (then no closer than that); no moiety stands closer to the site than the clearance less a
/// goal radius of slack.
fn check_plan(p: &PlanInput, plan: &Plan) -> Result<(), TestCaseError> {
    let mut at = p.blocks.to_vec();
    for m in &plan.moves {
        prop_assert_eq!(*m.path_nm.last().unwrap(), p.sites[m.site]);
        prop_assert_eq!(m.from_nm, at[m.block]);
        let others = at.iter().enumerate().filter(|(j, _)| *j != m.block).map(|(_, o)| *o);
        for o in others.chain(p.fixed.iter().copied()) {
            let start = (o.0 - m.from_nm.0).hypot(o.1 - m.from_nm.1);
            let site = p.sites[m.site];
            let end = (o.0 - site.0).hypot(o.1 - site.1);
            prop_assert!(end >= p.clearance_nm - p.radius_nm, "{:?} too near site {}", o, m.site);
            let least = p.clearance_nm.min(start).min(end);
            let c = sampled_clearance(m.from_nm, &m.path_nm, o);
            // The sampling's own error is below 0.0025 nm.
            prop_assert!(c >= least - 0.003, "move {:?} passes {:?} at {} nm (allowed {} nm)", m, o, c, least);
        }
        at[m.block] = p.sites[m.site];
    }
    Ok(())
}

#[test]
fn blocks_on_their_sites_stay() {
    let sites = ring(6, 5.0);
    let mut blocks = sites.clone();
    blocks[2].0 += 0.1; // within the goal radius
    blocks[4] = (0.0, 0.0); // off its site
    let p = input(&sites, &blocks, &[]);
    let plan = plan(&p);
    assert_eq!(plan.filled.len(), 5);
    assert!(plan.filled.contains(&(2, 2)));
    assert_eq!(plan.moves.len(), 1);
    assert_eq!((plan.moves[0].block, plan.moves[0].site), (4, 4));
    assert!(plan.blocked.is_none());
}

#[test]
fn a_block_inside_a_closed_ring_of_fixed_adsorbates_is_blocked_by_a_named_one() {
    // A ring of 8 skipped blocks at 4 nm (gaps 3.1 nm < 2 × clearance) and a block at its centre
    // whose site is outside: no way out.
    let sites = [(15.0, 0.0)];
    let fixed = ring(8, 4.0);
    let blocks = [(0.0, 0.0)];
    let p = input(&sites, &blocks, &fixed);
    let plan = plan(&p);
    assert!(plan.moves.is_empty());
    let b = plan.blocked.expect("reported, not looped on");
    assert_eq!((b.site, b.block), (0, 0));
    assert_eq!(b.obstacle, Obstacle::Fixed(0), "the adsorbate on the way out is named");
}

#[test]
fn a_block_inside_a_filled_ring_leaves_by_a_neighbour_moving_out() {
    // A filled ring of 8 at 4 nm and a block at its centre whose site is outside: the block on
    // the filled site in its way moves out to the far site, and the inner block takes its place.
    let mut sites = ring(8, 4.0);
    sites.push((15.0, 0.0));
    let mut blocks = ring(8, 4.0);
    blocks.push((0.0, 0.0));
    let p = input(&sites, &blocks, &[]);
    let plan = plan(&p);
    assert!(plan.blocked.is_none(), "{:?}", plan.blocked);
    let order: Vec<(usize, usize)> = plan.moves.iter().map(|m| (m.block, m.site)).collect();
    assert_eq!(order, [(0, 8), (8, 0)]);
    check_plan(&p, &plan).unwrap();
}

#[test]
fn two_blocks_that_wall_in_each_others_site_are_both_placed() {
    // Sites 0 and 1 2.5 nm apart; block 0 lies 1.2 nm from site 1 and block 1 1.2 nm from
    // site 0, both within the clearance of the other's site: neither move can go first unless
    // a block still to be moved may stand near a site.
    let sites = [(0.0, 0.0), (2.5, 0.0)];
    let blocks = [(1.3, 0.9), (1.2, -0.9)];
    let p = input(&sites, &blocks, &[]);
    let plan = plan(&p);
    assert!(plan.blocked.is_none(), "{:?}", plan.blocked);
    assert_eq!(plan.moves.len(), 2);
}

#[test]
fn reordering_lets_an_inner_block_out_before_the_ring_closes() {
    // The block at the centre goes to a far site; the ring blocks come from outside. Filled
    // in a bad order the ring would trap it; the planner moves it first.
    let mut sites = ring(8, 4.0);
    sites.push((15.0, 0.0));
    let mut blocks: Vec<(f64, f64)> = ring(8, 9.0);
    blocks.push((0.0, 0.0));
    let p = input(&sites, &blocks, &[]);
    let plan = plan(&p);
    assert!(plan.blocked.is_none(), "{:?}", plan.blocked);
    assert_eq!(plan.moves.len(), 9);
    check_plan(&p, &plan).unwrap();
}

#[test]
fn a_fixed_order_is_kept() {
    let mut sites = ring(8, 4.0);
    sites.push((15.0, 0.0));
    let mut blocks: Vec<(f64, f64)> = ring(8, 9.0);
    blocks.push((0.0, 0.0));
    for order in [(0..9).collect::<Vec<usize>>(), (0..9).rev().collect()] {
        let mut p = input(&sites, &blocks, &[]);
        p.order = Some(&order);
        let plan = plan(&p);
        assert_eq!(plan.moves.iter().map(|m| m.site).collect::<Vec<_>>(), order);
        check_plan(&p, &plan).unwrap();
    }
}

#[test]
fn a_fixed_order_stops_at_its_first_impossible_move() {
    // Site 1 is filled first; site 0 behind it is then out of reach (a wall of fixed adsorbates).
    let sites = [(0.0, 0.0), (3.0, 0.0)];
    let blocks = [(6.0, 0.5), (9.0, -0.5)];
    let fixed = [(0.0, 3.0), (0.0, -3.0), (-3.0, 0.0), (-2.2, 2.2), (-2.2, -2.2), (2.5, 3.0), (2.5, -3.0)];
    let order = [1, 0];
    let mut p = input(&sites, &blocks, &fixed);
    p.order = Some(&order);
    let plan = plan(&p);
    assert_eq!(plan.moves.len(), 1, "{plan:?}");
    assert_eq!(plan.moves[0].site, 1);
    let b = plan.blocked.expect("site 0 is walled in by site 1");
    assert_eq!((b.site, b.obstacle), (0, Obstacle::Site(1)));
    p.order = None;
    let free = super::plan(&p);
    assert!(free.blocked.is_none(), "without the order, site 0 first: {free:?}");
}

#[test]
fn a_fixed_order_is_not_walled_in_by_a_block_still_to_move() {
    // docs/structures/line.toml, seed 1: a stray move left block 1 within the clearance of site 0
    // (next in the order) and block 0 within the clearance of site 1. Each walls in the other's
    // site, so the order could not go on although both blocks move away from each other.
    let sites = [(-4.5, 0.0), (-1.5, 0.0)];
    let blocks = [(-4.15, 0.09), (-3.12, -0.11)];
    let order: [usize; 2] = [0, 1];
    let mut p = input(&sites, &blocks, &[]);
    (p.clearance_nm, p.order) = (3.0, Some(&order[..]));
    let plan = plan(&p);
    assert!(plan.blocked.is_none(), "{plan:?}");
    assert_eq!(plan.moves.iter().map(|m| (m.site, m.block)).collect::<Vec<_>>(), [(0, 0), (1, 1)]);
    // Neither move passes the other block closer than it starts.
    let c = min_clearance(plan.moves[0].from_nm, &plan.moves[0].path_nm, blocks[1]);
    assert!(c >= 1.0 - 1e-9, "{c}");
    let c = min_clearance(plan.moves[1].from_nm, &plan.moves[1].path_nm, sites[0]);
    assert!(c >= (blocks[1].0 - sites[0].0).hypot(blocks[1].1) - 1e-9, "{c}");
    // A fixed adsorbate there still walls the site in.
    let fixed = [(-3.12, -0.11)];
    let blocks = [(-4.15, 0.09), (8.0, 0.0)];
    let mut p = input(&sites, &blocks, &fixed);
    (p.clearance_nm, p.order) = (3.0, Some(&order[..]));
    let b = super::plan(&p).blocked.expect("the fixed adsorbate walls in site 0");
    assert_eq!((b.site, b.obstacle), (0, Obstacle::Fixed(0)));
}

#[test]
fn fewer_blocks_than_sites_leaves_sites_unassigned() {
    let sites = ring(6, 5.0);
    let blocks = [(12.0, 0.0), (-12.0, 0.0)];
    let plan = plan(&input(&sites, &blocks, &[]));
    assert_eq!(plan.moves.len(), 2);
    assert_eq!(plan.unassigned.len(), 4);
}

#[test]
fn a_block_of_another_species_on_a_site_does_not_fill_it() {
    // Block 0 (species 1) sits on site 0 (species 0); block 1 (species 0) is beyond site 1, so
    // that ignoring species would also assign block 0 to site 0 (6.05 nm in all, not 17.95).
    let sites = [(0.0, 0.0), (6.0, 0.0)];
    let blocks = [(0.05, 0.0), (12.0, 0.0)];
    let mut p = input(&sites, &blocks, &[]);
    let one = plan(&p);
    assert_eq!(one.filled, [(0, 0)], "one species: block 0 fills site 0");
    (p.site_species, p.block_species) = (&[0, 1], &[1, 0]);
    let mixed = plan(&p);
    assert!(mixed.filled.is_empty(), "{mixed:?}");
    assert!(mixed.blocked.is_none(), "{mixed:?}");
    let pairs: Vec<(usize, usize)> = mixed.moves.iter().map(|m| (m.block, m.site)).collect();
    assert_eq!(pairs, [(0, 1), (1, 0)], "block 0 leaves site 0 for its own site first");
    check_plan(&p, &mixed).unwrap();
}

#[test]
fn a_block_of_a_species_without_open_sites_stays_in_the_way() {
    // Site 0 (species 0) is open; the only block of species 0 is far off, and a block of
    // species 1 (which has no site) stands on the straight route: it stays and is passed.
    let sites = [(0.0, 0.0)];
    let blocks = [(10.0, 0.0), (5.0, 0.0)];
    let mut p = input(&sites, &blocks, &[]);
    (p.site_species, p.block_species) = (&[0], &[0, 1]);
    let plan = plan(&p);
    assert_eq!(plan.moves.len(), 1);
    assert_eq!((plan.moves[0].block, plan.moves[0].site), (0, 0));
    assert!(plan.moves[0].path_nm.len() > 1, "a waypoint around the block of species 1");
    check_plan(&p, &plan).unwrap();
    // With only species 1 on the surface the site is reported unassigned.
    let blocks = [(5.0, 0.0)];
    let mut p = input(&sites, &blocks, &[]);
    (p.site_species, p.block_species) = (&[0], &[1]);
    let plan = super::plan(&p);
    assert!(plan.moves.is_empty());
    assert_eq!(plan.unassigned, [0]);
    // On the site itself, it walls the site in, and the plan says so.
    let blocks = [(10.0, 0.0), (0.1, 0.0)];
    let mut p = input(&sites, &blocks, &[]);
    (p.site_species, p.block_species) = (&[0], &[0, 1]);
    let plan = super::plan(&p);
    assert!(plan.filled.is_empty() && plan.moves.is_empty(), "{plan:?}");
    let b = plan.blocked.expect("named, not looped on");
    assert_eq!((b.site, b.block, b.obstacle), (0, 0, Obstacle::Block(1)));
}

#[test]
fn one_species_labelled_zero_plans_as_unlabelled() {
    let sites = ring(8, 4.0);
    let blocks = ring(9, 9.0);
    let p = input(&sites, &blocks, &[]);
    let zeros = (vec![0; sites.len()], vec![0; blocks.len()]);
    let labelled = PlanInput {
        site_species: &zeros.0,
        block_species: &zeros.1,
        ..p.clone()
    };
    assert_eq!(plan(&labelled), plan(&p));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(60))]
    /// Two species in a ring (alternating) and a random mixed scatter: every move takes a block
    /// to a site of its species, every filled pair is of one species, and the legs keep the
    /// clearance from every moiety whatever its species.
    #[test]
    fn mixed_plans_match_species_and_keep_clearance(
        raw in prop::collection::vec(((-16.0..16.0f64, -16.0..16.0f64), 0..2usize), 4..14),
    ) {
        let sites = ring(8, 5.0);
        let site_species: Vec<usize> = (0..8).map(|k| k % 2).collect();
        let mut blocks: Vec<(f64, f64)> = Vec::new();
        let mut block_species = Vec::new();
        for (b, k) in raw {
            if blocks.iter().chain(&sites).all(|o| (o.0 - b.0).hypot(o.1 - b.1) >= 2.5) {
                blocks.push(b);
                block_species.push(k);
            }
        }
        let mut p = input(&sites, &blocks, &[]);
        (p.site_species, p.block_species) = (&site_species, &block_species);
        let plan = plan(&p);
        check_plan(&p, &plan)?;
        for m in &plan.moves {
            prop_assert_eq!(block_species[m.block], site_species[m.site]);
        }
        let per = |k: usize, v: &[usize]| v.iter().filter(|&&x| x == k).count();
        let most: usize = (0..2).map(|k| per(k, &block_species).min(per(k, &site_species))).sum();
        if plan.blocked.is_none() {
            prop_assert_eq!(plan.moves.len(), most);
            prop_assert_eq!(plan.unassigned.len(), 8 - most);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(60))]
    /// Random scatters into a ring: every planned leg keeps the clearance from every moiety.
    #[test]
    fn plans_keep_clearance(raw in prop::collection::vec((-16.0..16.0f64, -16.0..16.0f64), 4..14)) {
        let sites = ring(8, 5.0);
        // Scattered blocks at least a clearance apart and off the sites (as the scatter does).
        let mut blocks: Vec<(f64, f64)> = Vec::new();
        for b in raw {
            if blocks.iter().chain(&sites).all(|o| (o.0 - b.0).hypot(o.1 - b.1) >= 2.5) {
                blocks.push(b);
            }
        }
        let fixed = [(-14.0, 14.0)];
        let p = input(&sites, &blocks, &fixed);
        let plan = plan(&p);
        check_plan(&p, &plan)?;
        // Blocks 2.5 nm apart and off the sites, one fixed adsorbate far out: a safe order
        // exists, and the plan fills every site it has a block for.
        prop_assert!(plan.blocked.is_none(), "blocked: {:?}", plan.blocked);
        prop_assert_eq!(plan.filled.len() + plan.moves.len(), sites.len().min(blocks.len()));
    }
}
