//! The Q-table: f32 values for |S| × |A| with exact row maxima kept up to date.
//!
//! Layout: action-major, `q[action][state]` (action = pair · 121 + position). Why: the
//! virtual-goal sweep writes one action for every state (vertical mode), which is then one
//! contiguous run of 9360 floats (37 KB, ~590 cache lines) instead of 9360 lines strided over
//! the table — the sweep is limited by how many distinct cache lines it touches. In lateral mode
//! the sweep writes one pair's actions (a 4.5 MB sub-table) with neighbouring states mostly
//! hitting neighbouring positions. A block — one row's 121 values for one pair — is strided, so
//! its rescans are made rare (below).
//!
//! Maxima: two levels of [`Top`] trackers, one per block (over its 121 values, stored pair-major
//! so the sweep streams through them) and one per row (over its 35 block maxima). Each keeps the
//! maximum, how many values tie for it, and an upper bound on the largest value below it. With
//! α = 0.001 an update moves a value by a tiny amount, so a falling unique maximum almost always
//! stays above that bound and stays the maximum: a rescan (121 or 35 values) is rare.

use super::memory::{huge_zeroed, prefetch_line};
#[cfg(target_arch = "x86_64")]
use super::tracker::sweep_column_avx2;
use super::tracker::{Column, RESCAN_BLOCK, Top, Tops, sweep_column};

/// Q(s, a) with row maxima.
#[derive(Debug, Clone)]
pub struct QTable {
    n_states: usize,
    n_pairs: usize,
    n_pos: usize,
    q: Vec<f32>,
    /// Per block, `[pair][state]`.
    blocks: Tops,
    /// Per row, `[state]`; `rows.max` are the row maxima the sweep gathers.
    rows: Tops,
    /// Scratch of [`QTable::update_column`]: per state, the rescans left for after its loop.
    later: Vec<u8>,
}

impl QTable {
    /// An all-zero table.
    pub fn zeros(n_states: usize, n_pairs: usize, n_pos: usize) -> Self {
        Self::try_zeros(n_states, n_pairs, n_pos).unwrap_or_else(|e| panic!("{e}"))
    }

    /// An all-zero table, or an error naming its size when the memory cannot be had.
    pub fn try_zeros(n_states: usize, n_pairs: usize, n_pos: usize) -> Result<Self, String> {
        let n = n_states
            .checked_mul(n_pairs)
            .and_then(|b| b.checked_mul(n_pos))
            .ok_or_else(|| format!("Q-table of {n_states} × {n_pairs} × {n_pos} entries: size overflows"))?;
        Ok(Self {
            n_states,
            n_pairs,
            n_pos,
            q: huge_zeroed(n)?,
            blocks: Tops::filled(Top::uniform(0.0, n_pos), n_states * n_pairs)?,
            rows: Tops::filled(Top::uniform(0.0, n_pairs), n_states)?,
            later: Vec::new(),
        })
    }

    /// No table at all for a space of this size (the model agent's): `values` is empty and
    /// nothing may be read from or written to it.
    pub fn absent(n_states: usize, n_pairs: usize, n_pos: usize) -> Self {
        Self {
            n_states,
            n_pairs,
            n_pos,
            q: Vec::new(),
            blocks: Tops::filled(Top::uniform(0.0, n_pos), 0).expect("an empty tracker"),
            rows: Tops::filled(Top::uniform(0.0, n_pairs), 0).expect("an empty tracker"),
            later: Vec::new(),
        }
    }

    /// Touches every page so that the first updates do not pay the kernel's zero-fill faults;
    /// benchmarks call it to measure the steady state.
    pub fn prefault(&mut self) {
        for chunk in self.q.chunks_mut(1024) {
            // A volatile write the optimiser cannot drop.
            unsafe { std::ptr::write_volatile(&mut chunk[0], 0.0) };
        }
    }

    /// Number of actions.
    pub fn n_actions(&self) -> usize {
        self.n_pairs * self.n_pos
    }

    #[inline(always)]
    fn offset(&self, s: usize, a: usize) -> usize {
        a * self.n_states + s
    }

    /// Q(s, a).
    #[inline(always)]
    pub fn get(&self, s: usize, a: usize) -> f32 {
        self.q[self.offset(s, a)]
    }

    /// max_a Q(s, a), exact.
    #[inline(always)]
    pub fn row_max(&self, s: usize) -> f32 {
        self.rows.max[s]
    }

    /// All row maxima, indexed by state.
    pub fn row_maxima(&self) -> &[f32] {
        &self.rows.max
    }

    /// Hints the CPU to fetch the cache line of Q(s, a) (the sweep's writes stride the table).
    #[inline(always)]
    pub fn prefetch(&self, s: usize, a: usize) {
        #[cfg(target_arch = "x86_64")]
        {
            let i = self.offset(s, a).min(self.q.len() - 1);
            // SAFETY: the pointer is inside the table; prefetching never faults.
            unsafe { std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(self.q.as_ptr().add(i).cast()) };
        }
        let _ = (s, a);
    }

    /// Replaces Q(s, a) by f(Q(s, a)), keeping maxima exact.
    #[inline(always)]
    pub fn update(&mut self, s: usize, a: usize, f: impl FnOnce(f32) -> f32) {
        let i = self.offset(s, a);
        let old = self.q[i];
        self.store(s, a, i, old, f(old));
    }

    /// Sets Q(s, a), keeping block and row maxima exact.
    #[inline]
    pub fn set(&mut self, s: usize, a: usize, value: f32) {
        let i = self.offset(s, a);
        let old = self.q[i];
        self.store(s, a, i, old, value);
    }

    /// Q(s, a) += α (target_k − Q(s, a)) for one action and the consecutive states
    /// `first_state + k`: the vertical sweep. One vectorised pass over the column and the
    /// trackers of its blocks and rows (see [`sweep_column`]); the rare rescans follow.
    pub fn update_column(&mut self, a: usize, first_state: usize, targets: &[f32], alpha: f32) {
        let (n, p, len) = (self.n_states, a / self.n_pos, targets.len());
        let mut later = std::mem::take(&mut self.later);
        later.clear();
        later.resize(len, 0);
        let column = Column {
            q: &mut self.q[a * n + first_state..][..len],
            targets,
            alpha,
            blocks: self.blocks.slices(p * n + first_state, len),
            rows: self.rows.slices(first_state, len),
            later: &mut later,
        };
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { sweep_column_avx2(column) };
        } else {
            sweep_column(column);
        }
        #[cfg(not(target_arch = "x86_64"))]
        sweep_column(column);
        self.rescan_later(p, first_state, &later);
        self.later = later;
    }

    /// The rescans [`QTable::update_column`] left for pair p, their lines fetched first: they
    /// lie far apart, and asked for together they arrive together.
    fn rescan_later(&mut self, p: usize, first_state: usize, later: &[u8]) {
        let n = self.n_states;
        let marked = || later.iter().enumerate().filter(|(_, m)| **m != 0).map(|(k, &m)| (first_state + k, m));
        for (s, m) in marked() {
            match m {
                RESCAN_BLOCK => (p * self.n_pos..(p + 1) * self.n_pos).for_each(|a| prefetch_line(&self.q[a * n + s])),
                _ => (0..self.n_pairs).for_each(|p| prefetch_line(&self.blocks.max[p * n + s])),
            }
        }
        for (s, m) in marked() {
            if m == RESCAN_BLOCK {
                let was = self.blocks.max[p * n + s];
                let top = self.block_top(s, p);
                self.blocks.set(p * n + s, top);
                self.row_changed(s, was, top.max);
            } else {
                self.rescan_row(s);
            }
        }
    }

    #[inline(always)]
    fn store(&mut self, s: usize, a: usize, i: usize, old: f32, value: f32) {
        self.q[i] = value;
        self.track(s, a, old, value);
    }

    /// Updates the block and row trackers after Q(s, a) changed from `old` to `value`.
    #[inline(always)]
    fn track(&mut self, s: usize, a: usize, old: f32, value: f32) {
        let p = a / self.n_pos;
        let bi = p * self.n_states + s;
        let mut b = self.blocks.get(bi);
        let before = b.max;
        if !b.change(old, value) {
            b = self.block_top(s, p);
        }
        self.blocks.set(bi, b);
        self.row_changed(s, before, b.max);
    }

    /// Row s after one of its block maxima changed from `before` to `after`.
    #[inline(always)]
    fn row_changed(&mut self, s: usize, before: f32, after: f32) {
        if after != before {
            let mut r = self.rows.get(s);
            if r.change(before, after) {
                self.rows.set(s, r);
            } else {
                self.rescan_row(s);
            }
        }
    }

    /// The exact tracker of block (s, p).
    #[inline(never)]
    fn block_top(&self, s: usize, p: usize) -> Top {
        let (q, n) = (&self.q, self.n_states);
        Top::of((p * self.n_pos..(p + 1) * self.n_pos).map(move |a| q[a * n + s]))
    }

    /// Recomputes a row's tracker from its block maxima.
    #[inline(never)]
    fn rescan_row(&mut self, s: usize) {
        let (block_max, n) = (&self.blocks.max, self.n_states);
        let top = Top::of((0..self.n_pairs).map(|p| block_max[p * n + s]));
        self.rows.set(s, top);
    }

    /// Every action of row s whose value equals the row maximum (for random tie-breaking).
    pub fn argmax_all(&self, s: usize, out: &mut Vec<usize>) {
        out.clear();
        let m = self.rows.max[s];
        for p in 0..self.n_pairs {
            if self.blocks.max[p * self.n_states + s] != m {
                continue;
            }
            for a in p * self.n_pos..(p + 1) * self.n_pos {
                if self.q[a * self.n_states + s] == m {
                    out.push(a);
                }
            }
        }
    }

    /// Rebuilds block and row maxima from the values (after loading).
    fn rebuild_maxima(&mut self) {
        for p in 0..self.n_pairs {
            for s in 0..self.n_states {
                let top = self.block_top(s, p);
                self.blocks.set(p * self.n_states + s, top);
            }
        }
        for s in 0..self.n_states {
            self.rescan_row(s);
        }
    }

    /// The values in the table's own layout, action-major `q[a][s]` (for checkpoint copies).
    pub fn values(&self) -> &[f32] {
        &self.q
    }

    /// A table filled by `fill(values)` (action-major `q[a][s]`, zeros before), maxima rebuilt.
    pub(super) fn filled(n_states: usize, n_pairs: usize, n_pos: usize, fill: impl FnOnce(&mut [f32])) -> Result<Self, String> {
        let mut t = Self::try_zeros(n_states, n_pairs, n_pos)?;
        fill(&mut t.q);
        t.rebuild_maxima();
        Ok(t)
    }

    /// The values in state-major order `Q[s][a]`, for equality checks.
    pub fn to_state_major(&self) -> Vec<f32> {
        let mut v = Vec::with_capacity(self.q.len());
        for s in 0..self.n_states {
            for a in 0..self.n_actions() {
                v.push(self.get(s, a));
            }
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn brute_max(t: &QTable, s: usize) -> f32 {
        (0..t.n_actions()).map(|a| t.get(s, a)).fold(f32::NEG_INFINITY, f32::max)
    }

    /// The tracker's change as first written, with branches (the reference for `changed`).
    fn change_by_cases(t: &mut Top, old: f32, new: f32) -> bool {
        let lower_value = |t: &mut Top, new: f32| {
            if new > t.second {
                (t.second, t.second_n) = (new, 1);
            } else if new == t.second && t.second_n > 0 {
                t.second_n += 1;
            }
        };
        if old != t.max {
            if old == t.second && t.second_n > 0 {
                t.second_n -= 1;
            }
            if new > t.max {
                (t.second, t.second_n) = (t.max, t.ties);
                (t.max, t.ties) = (new, 1);
            } else if new == t.max {
                t.ties += 1;
            } else {
                lower_value(t, new);
            }
        } else if new > t.max {
            if t.ties > 1 {
                (t.second, t.second_n) = (t.max, t.ties - 1);
                t.ties = 1;
            }
            t.max = new;
        } else if new < t.max {
            if t.ties > 1 {
                t.ties -= 1;
                lower_value(t, new);
            } else if new > t.second {
                t.max = new;
            } else if t.second_n > 0 {
                t.max = t.second;
                t.ties = t.second_n + (new == t.second) as u32;
                t.second_n = 0;
            } else {
                return false;
            }
        }
        true
    }

    /// Every value equal to Q(s, ·)'s maximum, and the maximum, for all states.
    fn maxima(t: &QTable) -> Vec<(f32, Vec<usize>)> {
        let mut out = Vec::new();
        (0..t.n_states)
            .map(|s| {
                t.argmax_all(s, &mut out);
                (t.row_max(s), out.clone())
            })
            .collect()
    }

    proptest! {
        #[test]
        fn top_tracks_the_maximum(init in proptest::collection::vec(-3i32..3, 1..12), ops in proptest::collection::vec((0usize..12, -4i32..4), 1..200)) {
            let mut vals: Vec<f32> = init.iter().map(|&v| v as f32).collect();
            let mut top = Top::of(vals.iter().copied());
            for (i, v) in ops {
                let i = i % vals.len();
                let old = vals[i];
                vals[i] = v as f32 * 0.25;
                if !top.change(old, vals[i]) {
                    top = Top::of(vals.iter().copied());
                }
                let exact = Top::of(vals.iter().copied());
                prop_assert_eq!(top.max, exact.max);
                prop_assert_eq!(top.ties, exact.ties);
                prop_assert!(top.second >= exact.second);
                prop_assert!(top.second <= top.max);
                if top.second_n > 0 {
                    prop_assert_eq!(top.second, exact.second);
                    prop_assert_eq!(top.second_n, exact.second_n);
                }
            }
        }

        #[test]
        fn branch_free_change_equals_the_cases(init in proptest::collection::vec(-3i32..3, 1..12), ops in proptest::collection::vec((0usize..12, -4i32..4), 1..200)) {
            // Trackers reached by changes (bounds, not only exact ones), each change made both ways.
            let mut vals: Vec<f32> = init.iter().map(|&v| v as f32).collect();
            let mut top = Top::of(vals.iter().copied());
            for (i, v) in ops {
                let i = i % vals.len();
                let (old, new) = (vals[i], v as f32 * 0.5);
                vals[i] = new;
                let (got, ok) = top.changed(old, new);
                if old == new {
                    prop_assert_eq!((got, ok), (top, true)); // nothing changed
                    continue;
                }
                let mut want = top;
                let want_ok = change_by_cases(&mut want, old, new);
                prop_assert_eq!(ok, want_ok);
                prop_assert_eq!(got, if ok { want } else { top });
                top = if ok { got } else { Top::of(vals.iter().copied()) };
            }
        }

        #[test]
        fn a_column_sweep_equals_entry_by_entry_updates(ops in proptest::collection::vec((0usize..12, 0usize..20, proptest::collection::vec(-2i32..3, 30)), 1..60)) {
            // 50 states × 3 pairs × 4 positions; α = 0.5 on values k/2: exact arithmetic, many ties.
            let (mut sweep, mut plain) = (QTable::zeros(50, 3, 4), QTable::zeros(50, 3, 4));
            for (a, first, t) in ops {
                let t: Vec<f32> = t.iter().map(|&v| v as f32 * 0.5).collect();
                sweep.update_column(a, first, &t, 0.5);
                for (k, &t) in t.iter().enumerate() {
                    let q = plain.get(first + k, a);
                    plain.set(first + k, a, q + 0.5 * (t - q));
                }
                prop_assert_eq!(sweep.values(), plain.values());
                for s in 0..50 {
                    prop_assert_eq!(sweep.row_max(s), brute_max(&sweep, s));
                }
            }
            prop_assert_eq!(maxima(&sweep), maxima(&plain));
        }

        #[test]
        fn maxima_stay_exact(ops in proptest::collection::vec((0usize..6, 0usize..12, -3i32..3), 1..300)) {
            let mut t = QTable::zeros(6, 3, 4);
            for (s, a, v) in ops {
                t.set(s, a, v as f32 * 0.5);
                for s in 0..6 {
                    prop_assert_eq!(t.row_max(s), brute_max(&t, s));
                }
            }
            let mut out = Vec::new();
            for s in 0..6 {
                t.argmax_all(s, &mut out);
                let m = brute_max(&t, s);
                let want: Vec<usize> = (0..12).filter(|&a| t.get(s, a) == m).collect();
                prop_assert_eq!(&out, &want);
            }
        }
    }
}
