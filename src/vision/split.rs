//! Splitting a thresholded region that holds several seeds: a marker watershed (flooding from
//! the seeds down the smoothed image) gives each seed its basin. For an anisotropic moiety,
//! seeds closer than 0.75 × its length (the lobes of one molecule) are joined again, but only
//! when the joined region fits one expected molecule, not two; atoms are never joined.

use super::blobs::Seed;
use super::params::Expected;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// One region to measure: working-pixel indices and whether it was split off a larger one.
#[derive(Debug, Clone, PartialEq)]
pub struct Region {
    /// Working-pixel indices.
    pub pixels: Vec<usize>,
    /// Cut out of a region shared with neighbours (then positions are deblended).
    pub split: bool,
}

/// The regions of one thresholded component given the seeds inside it.
pub fn split(comp: Vec<usize>, seeds: &[Seed], s: &[f64], nx: usize, ny: usize, pix: (f64, f64), e: &Expected) -> Vec<Region> {
    if seeds.len() < 2 {
        return vec![Region { pixels: comp, split: false }];
    }
    let basins = watershed(&comp, seeds, s, nx, ny);
    let groups = if e.isotropic {
        (0..seeds.len()).map(|i| vec![i]).collect()
    } else {
        lobes(seeds, &basins, s, nx, pix, e)
    };
    if groups.len() == 1 {
        return vec![Region { pixels: comp, split: false }];
    }
    groups
        .into_iter()
        .map(|g| Region {
            pixels: g.iter().flat_map(|&k| basins[k].iter().copied()).collect(),
            split: true,
        })
        .collect()
}

/// For an anisotropic moiety, joins thresholded components whose seeds are closer than 0.75 ×
/// its length when together they fit one molecule (lobes that the threshold separated).
pub fn join_lobes(comps: &mut Vec<Vec<usize>>, seeds: &mut Vec<Vec<Seed>>, s: &[f64], nx: usize, pix: (f64, f64), e: &Expected) {
    if e.isotropic {
        return;
    }
    let at = |i: usize| (((i % nx) as f64 + 0.5) * pix.0, ((i / nx) as f64 + 0.5) * pix.1);
    let close = |a: &[Seed], b: &[Seed]| {
        a.iter().any(|x| {
            b.iter().any(|y| {
                let (p, q) = (at(x.index), at(y.index));
                (p.0 - q.0).hypot(p.1 - q.1) <= 0.75 * e.length_nm
            })
        })
    };
    let mut a = 0;
    while a < comps.len() {
        let mut b = a + 1;
        while b < comps.len() {
            let union: Vec<usize> = comps[a].iter().chain(&comps[b]).copied().collect();
            if close(&seeds[a], &seeds[b]) && fits(&union, s, nx, pix, e) {
                comps[a] = union;
                let moved = seeds.remove(b);
                seeds[a].extend(moved);
                comps.remove(b);
                b = a + 1;
            } else {
                b += 1;
            }
        }
        a += 1;
    }
}

/// Groups of seeds that are the lobes of one expected molecule.
fn lobes(seeds: &[Seed], basins: &[Vec<usize>], s: &[f64], nx: usize, pix: (f64, f64), e: &Expected) -> Vec<Vec<usize>> {
    let at = |i: usize| (((i % nx) as f64 + 0.5) * pix.0, ((i / nx) as f64 + 0.5) * pix.1);
    let n = seeds.len();
    let mut group: Vec<usize> = (0..n).collect();
    let root = |g: &Vec<usize>, mut i: usize| {
        while g[i] != i {
            i = g[i];
        }
        i
    };
    for a in 0..n {
        for b in a + 1..n {
            let (pa, pb) = (at(seeds[a].index), at(seeds[b].index));
            if (pa.0 - pb.0).hypot(pa.1 - pb.1) <= 0.75 * e.length_nm {
                let (ra, rb) = (root(&group, a), root(&group, b));
                group[ra.max(rb)] = ra.min(rb);
            }
        }
    }
    let mut out: Vec<Vec<usize>> = Vec::new();
    for r in (0..n).filter(|&i| root(&group, i) == i) {
        let members: Vec<usize> = (0..n).filter(|&i| root(&group, i) == r).collect();
        let pixels: Vec<usize> = members.iter().flat_map(|&k| basins[k].iter().copied()).collect();
        if members.len() == 1 || fits(&pixels, s, nx, pix, e) {
            out.push(members);
        } else {
            out.extend(members.into_iter().map(|m| vec![m]));
        }
    }
    out
}

/// The region's extent (4 × its height-weighted spread along and across its axis, so not
/// the threshold's reach into the tails) is within 1.6 × the expected length and 1.8 × its
/// width: two molecules one size apart, end to end or side by side, span about 2.2 ×.
fn fits(pixels: &[usize], s: &[f64], nx: usize, pix: (f64, f64), e: &Expected) -> bool {
    let pts: Vec<(f64, f64, f64)> = pixels
        .iter()
        .map(|&i| ((i % nx) as f64 * pix.0, (i / nx) as f64 * pix.1, s[i].max(0.0)))
        .collect();
    let w = pts.iter().map(|p| p.2).sum::<f64>().max(1e-300);
    let (mx, my) = (
        pts.iter().map(|p| p.2 * p.0).sum::<f64>() / w,
        pts.iter().map(|p| p.2 * p.1).sum::<f64>() / w,
    );
    let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
    for (x, y, v) in &pts {
        a += v * (x - mx).powi(2) / w;
        b += v * (x - mx) * (y - my) / w;
        c += v * (y - my).powi(2) / w;
    }
    let (mean, r) = (0.5 * (a + c), (0.25 * (a - c).powi(2) + b * b).sqrt());
    let (major, minor) = (4.0 * (mean + r).sqrt(), 4.0 * (mean - r).max(0.0).sqrt());
    major <= 1.6 * e.length_nm && minor <= 1.8 * e.width_nm
}

/// Flood from the seeds, highest pixels first, within the component.
fn watershed(comp: &[usize], seeds: &[Seed], s: &[f64], nx: usize, ny: usize) -> Vec<Vec<usize>> {
    let mut label = std::collections::HashMap::with_capacity(comp.len());
    comp.iter().for_each(|&i| {
        label.insert(i, usize::MAX);
    });
    let mut heap = BinaryHeap::new();
    for (k, sd) in seeds.iter().enumerate() {
        label.insert(sd.index, k);
        heap.push(Flood(s[sd.index], sd.index));
    }
    while let Some(Flood(_, i)) = heap.pop() {
        let k = label[&i];
        for j in super::segment::neighbours(i, nx, ny, 1) {
            if let Some(l) = label.get_mut(&j)
                && *l == usize::MAX
            {
                *l = k;
                heap.push(Flood(s[j], j));
            }
        }
    }
    let mut basins = vec![Vec::new(); seeds.len()];
    for &i in comp {
        if let Some(&k) = label.get(&i).filter(|&&k| k != usize::MAX) {
            basins[k].push(i);
        }
    }
    basins
}

/// A heap entry: pixel value, pixel index (highest value first).
struct Flood(f64, usize);

impl PartialEq for Flood {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Flood {}
impl PartialOrd for Flood {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Flood {
    fn cmp(&self, o: &Self) -> Ordering {
        self.0.total_cmp(&o.0).then(o.1.cmp(&self.1))
    }
}
