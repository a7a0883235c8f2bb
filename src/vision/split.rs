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
    /// The two halves of one region cut by [`cut_pairs`] share a number: they are fitted together.
    pub pair: Option<usize>,
}

/// The regions of one thresholded component given the seeds inside it.
pub fn split(comp: Vec<usize>, seeds: &[Seed], s: &[f64], nx: usize, ny: usize, pix: (f64, f64), e: &Expected) -> Vec<Region> {
    if seeds.len() < 2 {
        return vec![Region {
            pixels: comp,
            split: false,
            pair: None,
        }];
    }
    let basins = watershed(&comp, seeds, s, nx, ny);
    let groups = if e.isotropic {
        (0..seeds.len()).map(|i| vec![i]).collect()
    } else {
        lobes(seeds, &basins, s, nx, pix, e)
    };
    if groups.len() == 1 {
        return vec![Region {
            pixels: comp,
            split: false,
            pair: None,
        }];
    }
    // Two molecules of one component are fitted together (two-lobe models: not atoms); the
    // smallest pixel names the pair.
    let pair = (groups.len() == 2 && !e.isotropic).then(|| comp.iter().copied().min().unwrap_or(0));
    groups
        .into_iter()
        .map(|g| Region {
            pixels: g.iter().flat_map(|&k| basins[k].iter().copied()).collect(),
            split: true,
            pair,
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
            out.extend(pair_lobes(&members, seeds, basins, s, nx, pix, e));
        }
    }
    out
}

/// The lobes of a chain too large for one molecule (the lobes of neighbours within reach of
/// each other), paired closest first where the two fit one molecule; the rest stay single.
fn pair_lobes(members: &[usize], seeds: &[Seed], basins: &[Vec<usize>], s: &[f64], nx: usize, pix: (f64, f64), e: &Expected) -> Vec<Vec<usize>> {
    let at = |i: usize| (((i % nx) as f64 + 0.5) * pix.0, ((i / nx) as f64 + 0.5) * pix.1);
    let dist = |a: usize, b: usize| {
        let (p, q) = (at(seeds[a].index), at(seeds[b].index));
        (p.0 - q.0).hypot(p.1 - q.1)
    };
    let mut pairs: Vec<(f64, usize, usize)> = members
        .iter()
        .enumerate()
        .flat_map(|(k, &a)| members[k + 1..].iter().map(move |&b| (a, b)))
        .map(|(a, b)| (dist(a, b), a, b))
        .filter(|p| p.0 <= 0.75 * e.length_nm)
        .collect();
    pairs.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut taken = vec![false; seeds.len()];
    let mut out = Vec::new();
    for (_, a, b) in pairs {
        if taken[a] || taken[b] {
            continue;
        }
        let union: Vec<usize> = basins[a].iter().chain(&basins[b]).copied().collect();
        if fits(&union, s, nx, pix, e) {
            (taken[a], taken[b]) = (true, true);
            out.push(vec![a, b]);
        }
    }
    out.extend(members.iter().filter(|&&m| !taken[m]).map(|&m| vec![m]));
    out
}

/// The region's extent (4 × its height-weighted spread along and across its axis, so not
/// the threshold's reach into the tails) is within 1.6 × the expected length and 1.8 × its
/// width: two molecules one size apart, end to end or side by side, span about 2.2 ×.
fn fits(pixels: &[usize], s: &[f64], nx: usize, pix: (f64, f64), e: &Expected) -> bool {
    let (major, minor, _) = extent(pixels, s, nx, pix);
    major <= 1.6 * e.length_nm && minor <= 1.8 * e.width_nm
}

/// 4 × the height-weighted spread of a region along and across its major axis (nm), and the
/// centroid and major-axis direction (frame nm, radians).
fn extent(pixels: &[usize], s: &[f64], nx: usize, pix: (f64, f64)) -> (f64, f64, Axis) {
    let pts = || pixels.iter().map(|&i| (at(i, nx, pix), s[i].max(0.0)));
    let w = pts().map(|p| p.1).sum::<f64>().max(1e-300);
    let (mx, my) = (pts().map(|p| p.1 * p.0.0).sum::<f64>() / w, pts().map(|p| p.1 * p.0.1).sum::<f64>() / w);
    let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
    for ((x, y), v) in pts() {
        a += v * (x - mx).powi(2) / w;
        b += v * (x - mx) * (y - my) / w;
        c += v * (y - my).powi(2) / w;
    }
    let (mean, r) = (0.5 * (a + c), (0.25 * (a - c).powi(2) + b * b).sqrt());
    let axis = Axis {
        centre: (mx, my),
        angle: 0.5 * (2.0 * b).atan2(a - c),
    };
    (4.0 * (mean + r).sqrt(), 4.0 * (mean - r).max(0.0).sqrt(), axis)
}

/// A region's centroid and major-axis direction.
struct Axis {
    centre: (f64, f64),
    angle: f64,
}

/// A pixel's position, frame nm (its corner, as the extent test has always taken it).
fn at(i: usize, nx: usize, pix: (f64, f64)) -> (f64, f64) {
    ((i % nx) as f64 * pix.0, (i / nx) as f64 * pix.1)
}

/// An extent (major × minor, nm²) this many times the image's single moiety is two moieties
/// touching: one molecule of the simulator's render spans 1.35 L·W (at most 1.36 over noise),
/// two touching ones 1.8–2.7 (vision::tests, `touching_molecules_are_two_detections`).
const TWO_AREAS: f64 = 1.3;
/// The extent of one anisotropic moiety when the image has too few features to measure it, in
/// units of L·W: the two-lobe render's.
const ONE_AREA: f64 = 1.35;
/// Features needed to take the image's own median extent as one moiety's.
const MEDIAN_OF: usize = 3;
/// Regions larger than this many molecules' extent are left whole: an island or a cluster, not
/// two or three molecules in contact (three side by side span 3.0 ×).
const MOST_AREAS: f64 = 4.5;
/// The working pixel must be this fine against the moiety's width for a cut: on coarser pixels
/// a molecule is a blob of a few pixels and its halves are noise.
const PIXELS_PER_WIDTH: f64 = 4.0;

/// For an anisotropic moiety, cuts every region too large for one molecule in two (weighted
/// 2-means along its axis, up to twice): two molecules touching are one thresholded region
/// with one seed, as the blob scale spans both. "Too large" is [`TWO_AREAS`] × one molecule's
/// extent, taken as the median of the image's features when it has [`MEDIAN_OF`] (so a
/// moiety imaged larger than input.json says is not cut), else as [`ONE_AREA`] × L·W. Regions
/// over [`MOST_AREAS`] × are left whole, and nothing is cut on pixels coarser than
/// W / [`PIXELS_PER_WIDTH`].
pub fn cut_pairs(regions: Vec<Region>, s: &[f64], nx: usize, pix: (f64, f64), e: &Expected) -> Vec<Region> {
    if e.isotropic || pix.0.max(pix.1) * PIXELS_PER_WIDTH > e.width_nm {
        return regions;
    }
    let expected = ONE_AREA * e.length_nm * e.width_nm;
    let areas: Vec<f64> = regions.iter().map(|r| area(&r.pixels, s, nx, pix)).collect();
    let mut real: Vec<f64> = areas.iter().copied().filter(|&a| a >= 0.5 * expected).collect();
    real.sort_by(f64::total_cmp);
    let one = if real.len() >= MEDIAN_OF {
        real[real.len() / 2].max(expected)
    } else {
        expected
    };
    // The watershed's pairs renumbered 0, 1, …; the cuts' pairs follow.
    let mut names = std::collections::HashMap::new();
    let regions: Vec<Region> = regions
        .into_iter()
        .map(|r| {
            let n = names.len();
            let pair = r.pair.map(|p| *names.entry(p).or_insert(n));
            Region { pair, ..r }
        })
        .collect();
    let limit = TWO_AREAS * one;
    let mut cut = Cut {
        s,
        nx,
        pix,
        limit,
        most: MOST_AREAS * one,
        pairs: names.len(),
        out: Vec::with_capacity(regions.len()),
    };
    let mut regions: Vec<Option<Region>> = regions.into_iter().map(Some).collect();
    for k in 0..regions.len() {
        let Some(r) = regions[k].take() else { continue };
        // A watershed pair with a half too large for one molecule was cut in the wrong place
        // (a lobe of one with the other): the two are cut again as one.
        let twin = r
            .pair
            .and_then(|p| (k + 1..regions.len()).find(|&j| regions[j].as_ref().is_some_and(|o| o.pair == Some(p))));
        let large = |h: &Region| area(&h.pixels, s, nx, pix) > limit;
        match twin {
            Some(j) if large(&r) || regions[j].as_ref().is_some_and(large) => {
                let other = regions[j].take().expect("found");
                let union: Vec<usize> = r.pixels.iter().chain(&other.pixels).copied().collect();
                match cut.halves(&union) {
                    Some(halves) => cut.push_halves(halves, 2),
                    // Not cut as one: the watershed's two stay as they were.
                    None => cut.out.extend([r, other]),
                }
            }
            _ => cut.push(r, 2),
        }
    }
    cut.out
}

/// The cutting of [`cut_pairs`]: the image, the largest extent kept whole, the regions so far.
struct Cut<'a> {
    s: &'a [f64],
    nx: usize,
    pix: (f64, f64),
    /// Major × minor extent above which a region is cut, nm².
    limit: f64,
    /// … and above which it is left whole, nm².
    most: f64,
    /// Pairs numbered so far.
    pairs: usize,
    out: Vec<Region>,
}

impl Cut<'_> {
    /// Pushes `r`, cut in two while larger than the limit, `depth` cuts deep.
    fn push(&mut self, r: Region, depth: usize) {
        match (depth > 0).then(|| self.halves(&r.pixels)).flatten() {
            Some(halves) => self.push_halves(halves, depth),
            None => self.out.push(r),
        }
    }

    /// Pushes the two halves of one cut as a pair, each cut further while `depth` allows.
    fn push_halves(&mut self, (a, b): (Vec<usize>, Vec<usize>), depth: usize) {
        let pair = Some(self.pairs);
        self.pairs += 1;
        for pixels in [a, b] {
            self.push(Region { pixels, split: true, pair }, depth - 1);
        }
    }

    /// The two halves of a region to cut: larger than the limit, not over the most, and
    /// dipping between the halves; else `None`.
    fn halves(&self, pixels: &[usize]) -> Option<(Vec<usize>, Vec<usize>)> {
        let a = area(pixels, self.s, self.nx, self.pix);
        if a <= self.limit || a > self.most {
            return None;
        }
        bisect(pixels, self.s, self.nx, self.pix).filter(|(a, b)| self.dips(a, b))
    }
}

impl Cut<'_> {
    /// Whether the image dips, on the line between the two halves' weighted centres, to [`DIP`]
    /// of the lower half's peak or below: two molecules in contact do; one large round feature
    /// does not, and is not cut.
    fn dips(&self, a: &[usize], b: &[usize]) -> bool {
        let top = |h: &[usize]| h.iter().copied().max_by(|&x, &y| self.s[x].total_cmp(&self.s[y]));
        let (Some(pa), Some(pb)) = (top(a), top(b)) else { return false };
        let centre = |h: &[usize]| {
            let w: f64 = h.iter().map(|&i| self.s[i].max(0.0)).sum::<f64>().max(1e-300);
            let x = h.iter().map(|&i| self.s[i].max(0.0) * at(i, self.nx, self.pix).0).sum::<f64>() / w;
            let y = h.iter().map(|&i| self.s[i].max(0.0) * at(i, self.nx, self.pix).1).sum::<f64>() / w;
            (x, y)
        };
        let (p, q) = (centre(a), centre(b));
        let lowest = (1..20)
            .map(|k| {
                let t = k as f64 / 20.0;
                let (x, y) = (p.0 + t * (q.0 - p.0), p.1 + t * (q.1 - p.1));
                let i = (y / self.pix.1).round() as usize * self.nx + (x / self.pix.0).round() as usize;
                self.s.get(i).copied().unwrap_or(f64::MAX)
            })
            .fold(f64::MAX, f64::min);
        lowest <= DIP * self.s[pa].min(self.s[pb])
    }
}

/// A cut needs the image between the halves' centres to fall to this fraction of the lower peak.
const DIP: f64 = 0.8;

/// Major × minor extent of a region, nm².
fn area(pixels: &[usize], s: &[f64], nx: usize, pix: (f64, f64)) -> f64 {
    let (major, minor, _) = extent(pixels, s, nx, pix);
    major * minor
}

/// Weighted 2-means of a region's pixels, started a quarter of its extent either side of the
/// centroid along its axis; `None` when one side ends empty.
pub fn bisect(pixels: &[usize], s: &[f64], nx: usize, pix: (f64, f64)) -> Option<(Vec<usize>, Vec<usize>)> {
    let (major, _, axis) = extent(pixels, s, nx, pix);
    let (dx, dy) = (axis.angle.cos() * major / 4.0, axis.angle.sin() * major / 4.0);
    let mut c = [(axis.centre.0 + dx, axis.centre.1 + dy), (axis.centre.0 - dx, axis.centre.1 - dy)];
    let mut side = vec![false; pixels.len()];
    for _ in 0..10 {
        for (k, &i) in pixels.iter().enumerate() {
            let p = at(i, nx, pix);
            side[k] = (p.0 - c[1].0).hypot(p.1 - c[1].1) < (p.0 - c[0].0).hypot(p.1 - c[0].1);
        }
        for (j, cj) in c.iter_mut().enumerate() {
            let mut sum = (0.0, 0.0, 0.0);
            for (&i, _) in pixels.iter().zip(&side).filter(|(_, s)| **s == (j == 1)) {
                let (p, v) = (at(i, nx, pix), s[i].max(0.0));
                sum = (sum.0 + v * p.0, sum.1 + v * p.1, sum.2 + v);
            }
            if sum.2 <= 0.0 {
                return None;
            }
            *cj = (sum.0 / sum.2, sum.1 / sum.2);
        }
    }
    let pick = |want: bool| pixels.iter().zip(&side).filter(|(_, s)| **s == want).map(|(&i, _)| i).collect();
    Some((pick(false), pick(true)))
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
