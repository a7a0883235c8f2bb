//! Blocks to sites with the least total travel: Kuhn–Munkres (Hungarian) on integer costs in pm.

use pathfinding::kuhn_munkres::kuhn_munkres_min;
use pathfinding::matrix::Matrix;

/// A distance in whole picometres: Kuhn–Munkres needs an exactly ordered cost type (floats are
/// not `Ord`), and 1 pm is far below what detection resolves.
pub fn cost_pm(a: (f64, f64), b: (f64, f64)) -> i64 {
    ((a.0 - b.0).hypot(a.1 - b.1) * 1000.0).round() as i64
}

/// For each site, the block assigned to it (`None` when there are fewer blocks than sites),
/// minimising the total straight-line travel.
pub fn assign(blocks: &[(f64, f64)], sites: &[(f64, f64)]) -> Vec<Option<usize>> {
    let mut out = vec![None; sites.len()];
    if blocks.is_empty() || sites.is_empty() {
        return out;
    }
    // kuhn_munkres_min needs rows ≤ columns: rows are whichever side is smaller.
    if sites.len() <= blocks.len() {
        let m = Matrix::from_fn(sites.len(), blocks.len(), |(s, b)| cost_pm(blocks[b], sites[s]));
        let (_, cols) = kuhn_munkres_min(&m);
        for (s, b) in cols.into_iter().enumerate() {
            out[s] = Some(b);
        }
    } else {
        let m = Matrix::from_fn(blocks.len(), sites.len(), |(b, s)| cost_pm(blocks[b], sites[s]));
        let (_, cols) = kuhn_munkres_min(&m);
        for (b, s) in cols.into_iter().enumerate() {
            out[s] = Some(b);
        }
    }
    out
}

/// Per site, the block assigned to it when blocks only go to sites of their own species
/// (Kuhn–Munkres on each species' sites and blocks apart), minimising each species' total travel
/// and so the sum. Species are indices; a missing label counts as species 0.
pub fn assign_by_species(blocks: &[(f64, f64)], block_species: &[usize], sites: &[(f64, f64)], site_species: &[usize]) -> Vec<Option<usize>> {
    let of = |labels: &[usize], i: usize| labels.get(i).copied().unwrap_or(0);
    let mut out = vec![None; sites.len()];
    let mut kinds: Vec<usize> = (0..sites.len()).map(|s| of(site_species, s)).collect();
    kinds.sort_unstable();
    kinds.dedup();
    for k in kinds {
        let ss: Vec<usize> = (0..sites.len()).filter(|&s| of(site_species, s) == k).collect();
        let bs: Vec<usize> = (0..blocks.len()).filter(|&b| of(block_species, b) == k).collect();
        let pos = |idx: &[usize], pts: &[(f64, f64)]| idx.iter().map(|&i| pts[i]).collect::<Vec<_>>();
        let a = assign(&pos(&bs, blocks), &pos(&ss, sites));
        for (j, b) in a.into_iter().enumerate() {
            out[ss[j]] = b.map(|b| bs[b]);
        }
    }
    out
}

/// Total travel of an assignment, pm.
pub fn total_pm(blocks: &[(f64, f64)], sites: &[(f64, f64)], a: &[Option<usize>]) -> i64 {
    a.iter().enumerate().filter_map(|(s, b)| b.map(|b| cost_pm(blocks[b], sites[s]))).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The least total over every injective map of the smaller side into the larger.
    fn brute(blocks: &[(f64, f64)], sites: &[(f64, f64)]) -> i64 {
        fn go(i: usize, rows: usize, cols: usize, used: &mut Vec<bool>, cost: &dyn Fn(usize, usize) -> i64) -> i64 {
            if i == rows {
                return 0;
            }
            let mut best = i64::MAX;
            for c in 0..cols {
                if !used[c] {
                    used[c] = true;
                    best = best.min(cost(i, c) + go(i + 1, rows, cols, used, cost));
                    used[c] = false;
                }
            }
            best
        }
        if sites.len() <= blocks.len() {
            go(0, sites.len(), blocks.len(), &mut vec![false; blocks.len()], &|s, b| {
                cost_pm(blocks[b], sites[s])
            })
        } else {
            go(0, blocks.len(), sites.len(), &mut vec![false; sites.len()], &|b, s| {
                cost_pm(blocks[b], sites[s])
            })
        }
    }

    fn pts(max: usize) -> impl Strategy<Value = Vec<(f64, f64)>> {
        prop::collection::vec((-15.0..15.0f64, -15.0..15.0f64), 1..=max)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]
        /// Optimal total distance, equal to brute force, with each block used at most once.
        #[test]
        fn assignment_is_optimal(blocks in pts(6), sites in pts(6)) {
            let a = assign(&blocks, &sites);
            let mut used: Vec<usize> = a.iter().flatten().copied().collect();
            prop_assert_eq!(used.len(), blocks.len().min(sites.len()));
            used.sort_unstable();
            used.dedup();
            prop_assert_eq!(used.len(), blocks.len().min(sites.len()));
            prop_assert_eq!(total_pm(&blocks, &sites, &a), brute(&blocks, &sites));
        }
    }

    /// The least total over every species-respecting map with the most pairs possible,
    /// searched site by site over all blocks at once (not species by species).
    fn brute_mixed(blocks: &[(f64, f64)], bk: &[usize], sites: &[(f64, f64)], sk: &[usize]) -> i64 {
        fn go(s: usize, a: &Args, used: &mut Vec<bool>, pairs: usize) -> Option<(usize, i64)> {
            if s == a.sites.len() {
                return Some((pairs, 0));
            }
            let mut best = go(s + 1, a, used, pairs); // site s left open
            for b in 0..a.blocks.len() {
                if !used[b] && a.bk[b] == a.sk[s] {
                    used[b] = true;
                    if let Some((n, c)) = go(s + 1, a, used, pairs + 1) {
                        let c = c + cost_pm(a.blocks[b], a.sites[s]);
                        if best.is_none_or(|(bn, bc)| n > bn || (n == bn && c < bc)) {
                            best = Some((n, c));
                        }
                    }
                    used[b] = false;
                }
            }
            best
        }
        struct Args<'a> {
            blocks: &'a [(f64, f64)],
            bk: &'a [usize],
            sites: &'a [(f64, f64)],
            sk: &'a [usize],
        }
        let a = Args { blocks, bk, sites, sk };
        go(0, &a, &mut vec![false; blocks.len()], 0).map_or(0, |(_, c)| c)
    }

    fn labelled(max: usize) -> impl Strategy<Value = Vec<((f64, f64), usize)>> {
        prop::collection::vec(((-15.0..15.0f64, -15.0..15.0f64), 0..3usize), 1..=max)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]
        /// Mixed species: only same-species pairs, as many as each species allows, and the least
        /// total, equal to a brute force over all species-respecting maps.
        #[test]
        fn species_assignment_is_optimal(b in labelled(6), s in labelled(6)) {
            let (blocks, bk): (Vec<_>, Vec<_>) = b.into_iter().unzip();
            let (sites, sk): (Vec<_>, Vec<_>) = s.into_iter().unzip();
            let a = assign_by_species(&blocks, &bk, &sites, &sk);
            let mut used: Vec<usize> = a.iter().flatten().copied().collect();
            let most: usize = (0..3).map(|k| bk.iter().filter(|&&x| x == k).count().min(sk.iter().filter(|&&x| x == k).count())).sum();
            prop_assert_eq!(used.len(), most);
            used.sort_unstable();
            used.dedup();
            prop_assert_eq!(used.len(), most);
            for (site, blk) in a.iter().enumerate() {
                if let Some(blk) = blk {
                    prop_assert_eq!(bk[*blk], sk[site], "block {} of species {} on site {} of species {}", blk, bk[*blk], site, sk[site]);
                }
            }
            prop_assert_eq!(total_pm(&blocks, &sites, &a), brute_mixed(&blocks, &bk, &sites, &sk));
        }

        /// One species (all labels 0, or none given) is exactly the plain assignment.
        #[test]
        fn one_species_is_the_plain_assignment(blocks in pts(6), sites in pts(6)) {
            let plain = assign(&blocks, &sites);
            prop_assert_eq!(&assign_by_species(&blocks, &vec![0; blocks.len()], &sites, &vec![0; sites.len()]), &plain);
            prop_assert_eq!(&assign_by_species(&blocks, &[], &sites, &[]), &plain);
        }
    }

    #[test]
    fn a_nearer_block_of_another_species_is_not_taken() {
        let blocks = [(0.1, 0.0), (4.0, 0.0)];
        let a = assign_by_species(&blocks, &[1, 0], &[(0.0, 0.0)], &[0]);
        assert_eq!(a, [Some(1)]);
        assert_eq!(assign_by_species(&blocks, &[1, 1], &[(0.0, 0.0)], &[0]), [None]);
    }

    #[test]
    fn not_greedy() {
        // Greedy (site 0 takes its nearest block) would cost 0.5 + 3.5; the optimum is 1.5 + 1.5.
        let blocks = [(0.5, 0.0), (-1.5, 0.0)];
        let sites = [(0.0, 0.0), (2.0, 0.0)];
        let a = assign(&blocks, &sites);
        assert_eq!(total_pm(&blocks, &sites, &a), 3000);
    }
}
