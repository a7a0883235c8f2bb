//! `--scatter N` on the simulator: building blocks at seeded random positions, off the sites
//! and apart from each other, as deposition leaves them (the paper's Fig 1, before).

use crate::sim::rng::{Purpose, stream};
use rand::Rng;

/// Tries per block before the surface counts as too crowded.
const TRIES: usize = 20_000;

/// `n` positions inside `bounds` [x0, y0, x1, y1], each at least `apart` nm from the others and
/// from every point of `avoid` (sites, the reference), drawn from the seed's scatter stream.
pub fn scatter(n: usize, bounds: [f64; 4], avoid: &[(f64, f64)], apart: f64, seed: u64) -> Result<Vec<(f64, f64)>, String> {
    let most = most_that_fit(bounds, apart);
    if n > most {
        return Err(format!(
            "{n} blocks: at most {most} fit {apart:.1} nm apart (clearance_nm + goal radius) in [{:.1}, {:.1}] × [{:.1}, {:.1}] nm; allowed: at most {most} blocks (--scatter)",
            bounds[0], bounds[2], bounds[1], bounds[3]
        ));
    }
    let mut rng = stream(seed, Purpose::Scatter);
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(n);
    for k in 0..n {
        let mut placed = false;
        for _ in 0..TRIES {
            let p = (rng.random_range(bounds[0]..bounds[2]), rng.random_range(bounds[1]..bounds[3]));
            if out.iter().chain(avoid).all(|q| (q.0 - p.0).hypot(q.1 - p.1) >= apart) {
                out.push(p);
                placed = true;
                break;
            }
        }
        if !placed && k == 0 {
            return Err(format!(
                "{n} blocks: none fits {apart:.1} nm (clearance_nm + goal radius) from the sites in [{:.1}, {:.1}] × [{:.1}, {:.1}] nm; allowed: a smaller clearance_nm in the structure file",
                bounds[0], bounds[2], bounds[1], bounds[3]
            ));
        }
        if !placed {
            return Err(format!(
                "{n} blocks: only {k} fit {apart:.1} nm apart (clearance_nm + goal radius) in [{:.1}, {:.1}] × [{:.1}, {:.1}] nm off the sites; allowed: at most {k} blocks (--scatter), or a smaller clearance_nm",
                bounds[0], bounds[2], bounds[1], bounds[3]
            ));
        }
    }
    Ok(out)
}

/// Refuses more simulated blocks than `--scatter` could have placed in `bounds` (a tampered
/// build.jsonl brought 1000 back where 48 fit).
pub fn check_count(n: usize, bounds: [f64; 4], apart: f64) -> Result<(), String> {
    let most = most_that_fit(bounds, apart);
    match n > most {
        true => Err(format!(
            "{n} simulated blocks: allowed: at most {most}, as many as --scatter can place {apart:.1} nm apart"
        )),
        false => Ok(()),
    }
}

/// An upper bound of how many points fit `apart` nm from each other in `bounds`: discs of
/// diameter `apart` about them lie in the bounds grown by apart/2 and cover at most the densest
/// packing's share of it, π/(2√3). So `--scatter` is refused before anything is allocated.
fn most_that_fit(bounds: [f64; 4], apart: f64) -> usize {
    let a = apart.max(1e-3);
    let area = (bounds[2] - bounds[0] + a).max(0.0) * (bounds[3] - bounds[1] + a).max(0.0);
    let densest = std::f64::consts::PI / (2.0 * 3f64.sqrt());
    (densest * area / (std::f64::consts::PI * a * a / 4.0)).floor().min(1e6) as usize
}

/// Blocks per species for `sites_per_species` (the number of sites of each species): one more
/// than its sites by default; with `total` (`--scatter N`), N shared out in proportion to the
/// sites, at least one each, by largest remainder (ties to the earlier species).
pub fn share(sites_per_species: &[usize], total: Option<usize>) -> Result<Vec<usize>, String> {
    let Some(n) = total else {
        return Ok(sites_per_species.iter().map(|s| s + 1).collect());
    };
    let k = sites_per_species.len();
    if k == 0 {
        return Err(format!("--scatter {n}: no sites to scatter blocks for"));
    }
    if n < k {
        return Err(format!("--scatter {n}: each of the {k} species needs at least one block; allowed: ≥ {k}"));
    }
    let all: usize = sites_per_species.iter().sum::<usize>().max(1);
    let quota: Vec<f64> = sites_per_species.iter().map(|&s| n as f64 * s as f64 / all as f64).collect();
    let mut out: Vec<usize> = quota.iter().map(|q| (q.floor() as usize).max(1)).collect();
    // Floors and the minimum of one leave the sum within k of n: move one block at a time.
    while out.iter().sum::<usize>() > n {
        let over = |i: usize| out[i] as f64 - quota[i];
        let i = (0..k).filter(|&i| out[i] > 1).fold(None, |b: Option<usize>, i| match b {
            Some(j) if over(j) > over(i) => Some(j), // a tie takes from the later species
            _ => Some(i),
        });
        out[i.expect("a species above one block while the sum exceeds n ≥ k")] -= 1;
    }
    while out.iter().sum::<usize>() < n {
        let under = |i: usize| quota[i] - out[i] as f64;
        let i = (0..k).fold(0, |j, i| if under(i) > under(j) { i } else { j });
        out[i] += 1;
    }
    Ok(out)
}

/// A scattered block: its position (nm) and its species (index into the structure's species).
pub type Placed = ((f64, f64), usize);

/// Blocks of mixed species: `counts[k]` of species k, placed as `scatter` places
/// `counts.iter().sum()` blocks (same spacing, same stream: one species gives exactly
/// `scatter`'s positions), species 0's first, then species 1's, …
pub fn scatter_species(counts: &[usize], bounds: [f64; 4], avoid: &[(f64, f64)], apart: f64, seed: u64) -> Result<Vec<Placed>, String> {
    let pos = scatter(counts.iter().sum(), bounds, avoid, apart, seed)?;
    let kinds = counts.iter().enumerate().flat_map(|(k, &c)| std::iter::repeat_n(k, c));
    Ok(pos.into_iter().zip(kinds).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_species_scatters_exactly_as_before() {
        let b = [-10.0, -10.0, 10.0, 10.0];
        let avoid = [(0.0, 0.0), (4.0, 0.0)];
        let counts = share(&[2], None).unwrap();
        assert_eq!(counts, [3]);
        let mixed = scatter_species(&counts, b, &avoid, 3.0, 5).unwrap();
        let plain = scatter(3, b, &avoid, 3.0, 5).unwrap();
        assert_eq!(mixed.iter().map(|m| m.0).collect::<Vec<_>>(), plain);
        assert!(mixed.iter().all(|m| m.1 == 0));
        assert_eq!(share(&[8], Some(5)).unwrap(), [5]);
    }

    #[test]
    fn blocks_are_shared_in_proportion_to_sites() {
        assert_eq!(share(&[6, 4], None).unwrap(), [7, 5], "one more than its sites each");
        assert_eq!(share(&[6, 4], Some(10)).unwrap(), [6, 4]);
        assert_eq!(share(&[6, 4], Some(13)).unwrap(), [8, 5], "7.8 and 5.2");
        assert_eq!(share(&[10, 1], Some(4)).unwrap(), [3, 1], "at least one each");
        assert_eq!(share(&[1, 1, 1], Some(3)).unwrap(), [1, 1, 1]);
        assert_eq!(share(&[9, 1, 1], Some(3)).unwrap(), [1, 1, 1]);
        assert_eq!(share(&[1, 1], Some(3)).unwrap(), [2, 1], "a tie goes to the earlier species");
        assert_eq!(share(&[3, 3, 1], Some(4)).unwrap(), [2, 1, 1], "1.71, 1.71, 0.57");
        assert_eq!(
            share(&[4, 4, 1, 1], Some(5)).unwrap(),
            [2, 1, 1, 1],
            "2, 2, 0.5, 0.5: the later one gives"
        );
        assert!(share(&[], Some(2)).is_err());
        assert!(share(&[3, 3, 3], Some(2)).unwrap_err().contains("--scatter 2: each of the 3 species"));
        for n in 3..40 {
            let c = share(&[5, 2, 7], Some(n)).unwrap();
            assert_eq!(c.iter().sum::<usize>(), n, "{c:?}");
            assert!(c.iter().all(|&x| x >= 1), "{c:?}");
        }
    }

    #[test]
    fn mixed_blocks_keep_the_spacing() {
        let b = [-12.0, -12.0, 12.0, 12.0];
        let avoid = [(0.0, 0.0), (5.0, 0.0), (-5.0, 0.0)];
        let m = scatter_species(&[4, 3], b, &avoid, 3.3, 2).unwrap();
        assert_eq!(m.iter().filter(|x| x.1 == 0).count(), 4);
        assert_eq!(m.iter().filter(|x| x.1 == 1).count(), 3);
        for (i, (p, _)) in m.iter().enumerate() {
            assert!(avoid.iter().all(|q| (q.0 - p.0).hypot(q.1 - p.1) >= 3.3));
            assert!(m[i + 1..].iter().all(|(q, _)| (q.0 - p.0).hypot(q.1 - p.1) >= 3.3));
        }
        assert_eq!(m, scatter_species(&[4, 3], b, &avoid, 3.3, 2).unwrap());
    }

    #[test]
    fn seeded_apart_and_inside() {
        let b = [-10.0, -10.0, 10.0, 10.0];
        let avoid = [(0.0, 0.0)];
        let a = scatter(9, b, &avoid, 3.0, 7).unwrap();
        assert_eq!(a, scatter(9, b, &avoid, 3.0, 7).unwrap());
        assert_ne!(a, scatter(9, b, &avoid, 3.0, 8).unwrap());
        for (i, p) in a.iter().enumerate() {
            assert!(p.0 >= b[0] && p.0 <= b[2] && p.1 >= b[1] && p.1 <= b[3]);
            assert!(p.0.hypot(p.1) >= 3.0);
            for q in &a[i + 1..] {
                assert!((q.0 - p.0).hypot(q.1 - p.1) >= 3.0);
            }
        }
        let e = scatter(60, b, &avoid, 3.0, 7).unwrap_err();
        assert!(e.starts_with("60 blocks: only") && e.contains("allowed: at most"), "{e}");
        // Beyond what any packing fits: refused before a try (or an allocation) is made.
        for n in [500, usize::MAX] {
            let e = scatter(n, b, &avoid, 3.0, 7).unwrap_err();
            assert!(e.starts_with(&format!("{n} blocks: at most 67 fit")), "{e}");
        }
    }
}
