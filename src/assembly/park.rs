//! Parking: a block no site is left for (an extra block, or one of a species whose sites are
//! all filled) that walls in an open site is moved out of the way before the build would stop
//! short: to the nearest spot that keeps clear of every site and every other moiety, by a route
//! that keeps the clearance.

use super::plan::{Move, Obstacle, Plan};
use super::route::path;

/// A lab position, nm.
type Point = (f64, f64);

/// Directions tried on each ring around the block.
const DIRECTIONS: usize = 24;
/// Rings tried, every half nanometre out from one clearance.
const RINGS: usize = 30;
/// Most route searches for one parking spot.
const ROUTE_SEARCHES: usize = 40;

/// The route (waypoints, then the spot) from `from` to the nearest spot at least a clearance
/// plus a goal radius from every site and every moiety of `others`, inside `bounds`; None when
/// no spot within 15 nm has a route.
pub fn parking(from: Point, sites: &[Point], others: &[Point], clearance: f64, radius: f64, bounds: [f64; 4]) -> Option<Vec<Point>> {
    let room = clearance + radius;
    let d = |a: Point, b: Point| (a.0 - b.0).hypot(a.1 - b.1);
    let inside = |p: Point| p.0 >= bounds[0] && p.0 <= bounds[2] && p.1 >= bounds[1] && p.1 <= bounds[3];
    let free = |p: Point| sites.iter().chain(others).all(|&o| d(o, p) >= room);
    let spots = (0..RINGS).flat_map(|k| {
        let r = clearance + 0.5 * k as f64;
        (0..DIRECTIONS).map(move |j| {
            let a = std::f64::consts::TAU * j as f64 / DIRECTIONS as f64;
            (from.0 + r * a.cos(), from.1 + r * a.sin())
        })
    });
    spots
        .filter(|&p| inside(p) && free(p))
        .take(ROUTE_SEARCHES)
        .find_map(|p| path(from, p, others, clearance, bounds).ok())
}

/// The parking move of a blocked plan whose obstacle moves in it not at all: a block no site is
/// left for, or a skipped block (`fixed` from index `skipped_from` on; the reference before it
/// never moves). That moiety goes to its parking spot, its site the one it walls in; a skipped
/// block's `Move::block` is `blocks.len()` + its index in `fixed`. None when the obstacle is
/// something else or no spot has a route. `room` is (clearance, goal radius), nm.
pub fn park_move(
    plan: &Plan,
    blocks: &[Point],
    fixed: &[Point],
    skipped_from: usize,
    sites: &[Point],
    room: (f64, f64),
    bounds: [f64; 4],
) -> Option<Move> {
    let b = plan.blocked?;
    let (index, from) = match b.obstacle {
        Obstacle::Block(j) if plan.moves.iter().all(|m| m.block != j) => (j, blocks[j]),
        Obstacle::Fixed(j) if j >= skipped_from => (blocks.len() + j, fixed[j]),
        _ => return None,
    };
    let all = blocks.iter().chain(fixed).enumerate();
    let others: Vec<Point> = all.filter(|&(k, _)| k != index).map(|(_, &p)| p).collect();
    let path_nm = parking(from, sites, &others, room.0, room.1, bounds)?;
    Some(Move {
        block: index,
        site: b.site,
        from_nm: from,
        path_nm,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const B: [f64; 4] = [-20.0, -20.0, 20.0, 20.0];

    #[test]
    fn a_block_beside_a_site_is_parked_clear_of_every_site_and_moiety() {
        // The block lies 1 nm from site 0, between it and a neighbour at (-3, 0).
        let sites = [(0.0, 0.0), (2.5, 0.0)];
        let others = [(-3.0, 0.0), (2.5, 0.1)];
        let route = parking((-1.0, 0.0), &sites, &others, 2.0, 0.3, B).expect("room to park");
        let spot = *route.last().unwrap();
        for &o in sites.iter().chain(&others) {
            assert!((o.0 - spot.0).hypot(o.1 - spot.1) >= 2.3 - 1e-9, "{spot:?} too near {o:?}");
        }
        assert!((spot.0 + 1.0).hypot(spot.1) <= 4.0, "near where it was: {spot:?}");
        let kept = others.iter().map(|&o| super::super::route::min_clearance((-1.0, 0.0), &route, o));
        assert!(kept.zip(others).all(|(k, o)| k >= 2.0f64.min((o.0 + 1.0).hypot(o.1)) - 1e-9));
    }

    #[test]
    fn no_room_gives_none() {
        // Bounds just around the block, a site in the middle: nowhere 2.3 nm from it.
        let b = [-1.5, -1.5, 1.5, 1.5];
        assert_eq!(parking((1.0, 0.0), &[(0.0, 0.0)], &[], 2.0, 0.3, b), None);
    }
}
