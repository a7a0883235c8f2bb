//! A route for one block that keeps the clearance from every other moiety: straight when clear,
//! else the shortest path through waypoints on octagons around the obstacles (a visibility
//! graph searched with Dijkstra).

use super::assign::cost_pm;
use crate::geom::segment_distance;
use pathfinding::prelude::dijkstra;

/// Waypoints sit this much beyond the clearance, so a moiety that strays a little stays clear.
pub const MARGIN: f64 = 1.15;
/// Waypoints per obstacle (an octagon around it).
const SIDES: usize = 8;
/// Approach points per ring around the target.
const APPROACHES: usize = 16;

/// Whether the segment a–b keeps `clearance` from every obstacle. An obstacle already closer
/// than the clearance to `a` (blocks scattered close together), or to `b` (a neighbour placed
/// within the goal radius of its site), only must not be passed closer than that.
pub fn clear(a: (f64, f64), b: (f64, f64), obstacles: &[(f64, f64)], clearance: f64) -> bool {
    obstacles.iter().all(|&c| {
        let ends = (c.0 - a.0).hypot(c.1 - a.1).min((c.0 - b.0).hypot(c.1 - b.1));
        segment_distance(c, a, b) >= clearance.min(ends) - 1e-9
    })
}

/// Why no route exists: the obstacle (an index into the list given) in the way.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NoRoute {
    /// Index of the obstacle.
    pub obstacle: usize,
}

/// The points to visit from `from` to `to` (waypoints, then `to`), every leg keeping
/// `clearance` from the obstacles and inside `bounds` [x0, y0, x1, y1]. An obstacle may sit up
/// to `slack` nm inside the clearance of the target (a neighbour placed within the goal radius
/// of its site).
pub fn route(
    from: (f64, f64),
    to: (f64, f64),
    obstacles: &[(f64, f64)],
    clearance: f64,
    slack: f64,
    bounds: [f64; 4],
) -> Result<Vec<(f64, f64)>, NoRoute> {
    // An obstacle too near the target can never be passed: it must move first.
    if let Some(i) = too_near(to, obstacles, clearance, slack) {
        return Err(NoRoute { obstacle: i });
    }
    path(from, to, obstacles, clearance, bounds)
}

/// The first obstacle closer than `clearance - slack` to `to`, which walls it in.
pub fn too_near(to: (f64, f64), obstacles: &[(f64, f64)], clearance: f64, slack: f64) -> Option<usize> {
    (0..obstacles.len()).find(|&i| (obstacles[i].0 - to.0).hypot(obstacles[i].1 - to.1) < clearance - slack)
}

/// As [`route`], with no obstacle walling in the target: one within its clearance is passed no
/// closer than it is to the target.
pub fn path(from: (f64, f64), to: (f64, f64), obstacles: &[(f64, f64)], clearance: f64, bounds: [f64; 4]) -> Result<Vec<(f64, f64)>, NoRoute> {
    if clear(from, to, obstacles, clearance) {
        return Ok(vec![to]);
    }
    // Corners around the obstacles, plus approach points around the target: near a filled
    // neighbour the last leg must come in from the side away from it.
    let mut nodes = waypoints(obstacles, clearance, bounds);
    nodes.extend(approaches(to, obstacles, clearance, bounds));
    nodes.extend(escapes(from, obstacles, clearance, bounds));
    // Node 0 is the start, 1 the target, then the waypoints.
    let at = |k: usize| match k {
        0 => from,
        1 => to,
        k => nodes[k - 2],
    };
    let n = nodes.len() + 2;
    let found = dijkstra(
        &0usize,
        |&k| {
            let a = at(k);
            (1..n)
                .filter(move |&j| j != k && clear(a, at(j), obstacles, clearance))
                .map(move |j| (j, cost_pm(a, at(j))))
                .collect::<Vec<_>>()
        },
        |&k| k == 1,
    );
    match found {
        Some((path, _)) => Ok(path.into_iter().skip(1).map(at).collect()),
        None => Err(NoRoute {
            obstacle: nearest_in_way(from, to, obstacles),
        }),
    }
}

/// Octagon corners around each obstacle, each edge beyond the clearance, dropped when inside
/// another obstacle's clearance or outside the bounds.
fn waypoints(obstacles: &[(f64, f64)], clearance: f64, bounds: [f64; 4]) -> Vec<(f64, f64)> {
    let r = clearance * MARGIN / (std::f64::consts::PI / SIDES as f64).cos();
    let inside = |p: (f64, f64)| p.0 >= bounds[0] && p.0 <= bounds[2] && p.1 >= bounds[1] && p.1 <= bounds[3];
    obstacles
        .iter()
        .flat_map(|&c| {
            (0..SIDES).map(move |k| {
                let a = std::f64::consts::TAU * (k as f64 + 0.5) / SIDES as f64;
                (c.0 + r * a.cos(), c.1 + r * a.sin())
            })
        })
        .filter(|&p| inside(p) && obstacles.iter().all(|o| (o.0 - p.0).hypot(o.1 - p.1) >= clearance))
        .collect()
}

/// Points around the target, one and two clearances out, outside every obstacle's clearance.
fn approaches(to: (f64, f64), obstacles: &[(f64, f64)], clearance: f64, bounds: [f64; 4]) -> Vec<(f64, f64)> {
    let inside = |p: (f64, f64)| p.0 >= bounds[0] && p.0 <= bounds[2] && p.1 >= bounds[1] && p.1 <= bounds[3];
    [1.0, 2.0]
        .into_iter()
        .flat_map(|k| {
            (0..APPROACHES).map(move |j| {
                let a = std::f64::consts::TAU * j as f64 / APPROACHES as f64;
                (to.0 + k * clearance * a.cos(), to.1 + k * clearance * a.sin())
            })
        })
        .filter(|&p| inside(p) && obstacles.iter().all(|o| (o.0 - p.0).hypot(o.1 - p.1) >= clearance))
        .collect()
}

/// Points a block that starts within the clearance of an obstacle (wedged in among placed
/// blocks) can leave by: around it out to one clearance, each no nearer to any obstacle than the
/// start is (or the clearance), so a route through them never passes one closer than it began.
fn escapes(from: (f64, f64), obstacles: &[(f64, f64)], clearance: f64, bounds: [f64; 4]) -> Vec<(f64, f64)> {
    let d = |o: &(f64, f64), p: (f64, f64)| (o.0 - p.0).hypot(o.1 - p.1);
    if obstacles.iter().all(|o| d(o, from) >= clearance) {
        return Vec::new();
    }
    let inside = |p: (f64, f64)| p.0 >= bounds[0] && p.0 <= bounds[2] && p.1 >= bounds[1] && p.1 <= bounds[3];
    let keeps = |p: (f64, f64)| obstacles.iter().all(|o| d(o, p) >= clearance.min(d(o, from)));
    [0.25, 0.5, 0.75, 1.0]
        .into_iter()
        .flat_map(|k| {
            (0..APPROACHES).map(move |j| {
                let a = std::f64::consts::TAU * j as f64 / APPROACHES as f64;
                (from.0 + k * clearance * a.cos(), from.1 + k * clearance * a.sin())
            })
        })
        .filter(|&p| inside(p) && keeps(p))
        .collect()
}

/// The obstacle nearest the straight line from `from` to `to` (what a user should look at).
fn nearest_in_way(from: (f64, f64), to: (f64, f64), obstacles: &[(f64, f64)]) -> usize {
    (0..obstacles.len())
        .min_by(|&a, &b| segment_distance(obstacles[a], from, to).total_cmp(&segment_distance(obstacles[b], from, to)))
        .unwrap_or(0)
}

/// The shortest distance between a polyline starting at `from` and an obstacle.
pub fn min_clearance(from: (f64, f64), path: &[(f64, f64)], obstacle: (f64, f64)) -> f64 {
    let mut a = from;
    let mut best = f64::INFINITY;
    for &b in path {
        best = best.min(segment_distance(obstacle, a, b));
        a = b;
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const B: [f64; 4] = [-20.0, -20.0, 20.0, 20.0];

    #[test]
    fn straight_when_clear() {
        assert_eq!(route((0.0, 0.0), (5.0, 0.0), &[(2.5, 4.0)], 2.0, 0.0, B), Ok(vec![(5.0, 0.0)]));
    }

    #[test]
    fn around_an_obstacle_in_the_way() {
        let p = route((0.0, 0.0), (10.0, 0.0), &[(5.0, 0.0)], 2.0, 0.0, B).unwrap();
        assert!(p.len() >= 2, "{p:?}");
        assert!(min_clearance((0.0, 0.0), &p, (5.0, 0.0)) >= 2.0);
        assert_eq!(*p.last().unwrap(), (10.0, 0.0));
    }

    #[test]
    fn an_enclosed_target_names_the_obstacle() {
        // Target at the origin inside a tight ring of six obstacles 3 nm out; clearance 2 nm.
        let ring: Vec<(f64, f64)> = (0..6)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / 6.0;
                (3.0 * a.cos(), 3.0 * a.sin())
            })
            .collect();
        let r = route((10.0, 0.0), (0.0, 0.0), &ring, 2.0, 0.3, B);
        assert_eq!(r, Err(NoRoute { obstacle: 0 }), "the obstacle on the way in is named");
        let r = route((10.0, 0.0), (1.5, 0.0), &ring, 2.0, 0.3, B);
        assert_eq!(r, Err(NoRoute { obstacle: 0 }), "too near the target");
    }

    /// Whether a path from `from` to `to` keeps `room` from every obstacle, by breadth-first
    /// search over a 0.1 nm grid of [`B`] (cells whose centre keeps `room`, 8-neighbours; a step
    /// of 0.14 nm cannot cut past an obstacle by more than 0.07 nm).
    fn grid_path(from: (f64, f64), to: (f64, f64), obs: &[(f64, f64)], room: f64) -> bool {
        const H: f64 = 0.1;
        let n = ((B[2] - B[0]) / H) as i64;
        let cell = |p: (f64, f64)| (((p.0 - B[0]) / H).round() as i64, ((p.1 - B[1]) / H).round() as i64);
        let free = |(i, j): (i64, i64)| {
            let p = (B[0] + i as f64 * H, B[1] + j as f64 * H);
            (0..=n).contains(&i) && (0..=n).contains(&j) && obs.iter().all(|o| (o.0 - p.0).hypot(o.1 - p.1) >= room)
        };
        let (start, goal) = (cell(from), cell(to));
        if !free(start) || !free(goal) {
            return false;
        }
        let mut seen = vec![false; ((n + 1) * (n + 1)) as usize];
        let mut queue = std::collections::VecDeque::from([start]);
        seen[(start.0 * (n + 1) + start.1) as usize] = true;
        while let Some((i, j)) = queue.pop_front() {
            if (i, j) == goal {
                return true;
            }
            for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
                let c = (i + di, j + dj);
                if free(c) && !std::mem::replace(&mut seen[(c.0 * (n + 1) + c.1) as usize], true) {
                    queue.push_back(c);
                }
            }
        }
        false
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]
        /// Every planned path keeps the clearance from every obstacle and ends on the target.
        #[test]
        fn routes_keep_clearance(obs in prop::collection::vec((-12.0..12.0f64, -12.0..12.0f64), 0..10), c in 1.0..3.0f64) {
            let (from, to) = ((-15.0, -15.0), (15.0, 15.0));
            let obs: Vec<_> = obs.into_iter().filter(|o| (o.0 - from.0).hypot(o.1 - from.1) >= c).collect();
            match route(from, to, &obs, c, 0.3, B) {
                Ok(p) => {
                    prop_assert_eq!(*p.last().unwrap(), to);
                    for o in &obs {
                        let end = (o.0 - to.0).hypot(o.1 - to.1);
                        prop_assert!(end >= c - 0.3);
                        prop_assert!(min_clearance(from, &p, *o) >= c.min(end) - 1e-9);
                    }
                }
                // No route is claimed: a search of its own on a grid must find none with room to
                // spare, else routing gave up on a clear way. The waypoints lie on octagons at
                // 1.15 × the clearance (docs/build.md: corridors barely wider than the clearance
                // can be missed), so the room asked is 1.25 × the clearance + 0.2 nm.
                Err(NoRoute { obstacle }) => {
                    prop_assert!(obstacle < obs.len());
                    let room = 1.25 * c + 0.2;
                    prop_assert!(!grid_path(from, to, &obs, room), "no route claimed, but a way keeping {room:.2} nm exists");
                }
            }
        }
    }
}
