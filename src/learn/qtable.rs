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

/// The maximum of a set of values, its tie count, and the value below it: exact with its count
/// when known (`second_n > 0`), otherwise an upper bound (≤ max) on the largest value below max.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Top {
    /// The exact maximum.
    pub max: f32,
    /// How many values equal `max`.
    pub ties: u32,
    /// The largest value below `max` (exact when `second_n > 0`, else an upper bound).
    pub second: f32,
    /// How many values equal `second` when it is exact; 0 when it is only a bound.
    pub second_n: u32,
}

impl Top {
    /// The tracker of `n` equal values.
    pub fn uniform(v: f32, n: usize) -> Self {
        Self {
            max: v,
            ties: n as u32,
            second: f32::NEG_INFINITY,
            second_n: 0,
        }
    }

    /// The exact tracker of a set of values.
    pub fn of(values: impl Iterator<Item = f32> + Clone) -> Self {
        let max = values.clone().fold(f32::NEG_INFINITY, f32::max);
        let (mut ties, mut second, mut second_n) = (0, f32::NEG_INFINITY, 0);
        for v in values {
            if v == max {
                ties += 1;
            } else if v > second {
                (second, second_n) = (v, 1);
            } else if v == second {
                second_n += 1;
            }
        }
        Self { max, ties, second, second_n }
    }

    /// One member changed from `old` to `new`. Returns false when the tracker cannot tell the new
    /// maximum (the unique maximum fell and the value below it is not known): rescan.
    #[inline(always)]
    pub fn change(&mut self, old: f32, new: f32) -> bool {
        if old == self.max {
            self.max_changed(new)
        } else {
            self.other_changed(old, new);
            true
        }
    }

    /// A value below the maximum changed.
    #[inline(always)]
    fn other_changed(&mut self, old: f32, new: f32) {
        if old == self.second && self.second_n > 0 {
            self.second_n -= 1; // at 0 the old value stays a valid bound
        }
        if new > self.max {
            (self.second, self.second_n) = (self.max, self.ties);
            (self.max, self.ties) = (new, 1);
        } else if new == self.max {
            self.ties += 1;
        } else {
            self.lower_value(new);
        }
    }

    /// A value equal to the maximum changed.
    #[inline(always)]
    fn max_changed(&mut self, new: f32) -> bool {
        if new > self.max {
            if self.ties > 1 {
                (self.second, self.second_n) = (self.max, self.ties - 1);
                self.ties = 1;
            }
            self.max = new;
        } else if new < self.max {
            if self.ties > 1 {
                self.ties -= 1;
                self.lower_value(new);
            } else if new > self.second {
                self.max = new;
            } else if self.second_n > 0 {
                // The second becomes the maximum; what lies below it is only bounded by it.
                self.max = self.second;
                self.ties = self.second_n + (new == self.second) as u32;
                self.second_n = 0;
            } else {
                return false;
            }
        }
        true
    }

    /// A value below the maximum arrived.
    #[inline(always)]
    fn lower_value(&mut self, new: f32) {
        if new > self.second {
            (self.second, self.second_n) = (new, 1);
        } else if new == self.second && self.second_n > 0 {
            self.second_n += 1;
        }
    }
}

/// Q(s, a) with row maxima.
#[derive(Debug, Clone)]
pub struct QTable {
    n_states: usize,
    n_pairs: usize,
    n_pos: usize,
    q: Vec<f32>,
    /// Per block, `[pair][state]`.
    blocks: Vec<Top>,
    /// Per row, `[state]`.
    rows: Vec<Top>,
    /// The row maxima alone, `[state]`, for the sweep's gather.
    row_max: Vec<f32>,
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
            blocks: filled_vec(Top::uniform(0.0, n_pos), n_states * n_pairs)?,
            rows: filled_vec(Top::uniform(0.0, n_pairs), n_states)?,
            row_max: filled_vec(0.0, n_states)?,
        })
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
        self.row_max[s]
    }

    /// All row maxima, indexed by state.
    pub fn row_maxima(&self) -> &[f32] {
        &self.row_max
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
    /// `first_state + k`: the vertical sweep. The values update as one vectorised run; the maxima
    /// follow, with the common case (neither old nor new value is the block's maximum) cheap.
    pub fn update_column(&mut self, a: usize, first_state: usize, targets: &[f32], alpha: f32, old: &mut Vec<f32>) {
        let n = self.n_states;
        let start = a * n + first_state;
        let col = &mut self.q[start..start + targets.len()];
        old.clear();
        old.extend_from_slice(col);
        for (q, &t) in col.iter_mut().zip(targets) {
            *q += alpha * (t - *q);
        }
        let p = a / self.n_pos;
        for (k, &before) in old.iter().enumerate() {
            let (s, new) = (first_state + k, self.q[start + k]);
            let b = &mut self.blocks[p * n + s];
            if new < b.max && before != b.max {
                b.other_changed(before, new); // the block maximum stays: the row is untouched
            } else {
                self.track(s, a, before, new);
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
        let before = self.blocks[bi].max;
        if !self.blocks[bi].change(old, value) {
            self.blocks[bi] = self.block_top(s, p);
        }
        let after = self.blocks[bi].max;
        if after != before {
            if !self.rows[s].change(before, after) {
                self.rescan_row(s);
            }
            self.row_max[s] = self.rows[s].max;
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
        let (blocks, n) = (&self.blocks, self.n_states);
        self.rows[s] = Top::of((0..self.n_pairs).map(|p| blocks[p * n + s].max));
    }

    /// Every action of row s whose value equals the row maximum (for random tie-breaking).
    pub fn argmax_all(&self, s: usize, out: &mut Vec<usize>) {
        out.clear();
        let m = self.row_max[s];
        for p in 0..self.n_pairs {
            if self.blocks[p * self.n_states + s].max != m {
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
                self.blocks[p * self.n_states + s] = self.block_top(s, p);
            }
        }
        for s in 0..self.n_states {
            self.rescan_row(s);
            self.row_max[s] = self.rows[s].max;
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

/// A zeroed vector whose pages the kernel may back with 2 MiB huge pages: the sweep touches
/// ~1100 distinct 4 KiB pages per update, and TLB misses were a large part of its cost.
fn huge_zeroed(n: usize) -> Result<Vec<f32>, String> {
    if n == 0 {
        return Ok(Vec::new());
    }
    let layout = std::alloc::Layout::array::<f32>(n).map_err(|e| format!("Q-table of {n} values: {e}"))?;
    // Zeroed by the allocator (for large sizes: untouched zero pages, faulted in on first use),
    // and fallible: a null pointer is an error, not an abort.
    // SAFETY: the layout has a non-zero size (n > 0).
    let ptr = unsafe { std::alloc::alloc_zeroed(layout) }.cast::<f32>();
    if ptr.is_null() {
        return Err(format!("Q-table: cannot allocate {:.1} MiB", layout.size() as f64 / (1024.0 * 1024.0)));
    }
    // SAFETY: allocated by the global allocator with the layout of n f32 (Vec's own layout for
    // capacity n); all-zero bytes are the valid f32 0.0.
    let v = unsafe { Vec::from_raw_parts(ptr, n, n) };
    #[cfg(target_os = "linux")]
    {
        const HUGE: usize = 2 << 20;
        let start = v.as_ptr() as usize;
        let (lo, hi) = (start.next_multiple_of(HUGE), (start + n * 4) & !(HUGE - 1));
        if hi > lo {
            // SAFETY: the range lies inside the allocation; MADV_HUGEPAGE only changes paging.
            unsafe { libc::madvise(lo as *mut libc::c_void, hi - lo, libc::MADV_HUGEPAGE) };
        }
    }
    Ok(v)
}

/// A vector of `n` copies of `x`, allocated fallibly.
fn filled_vec<T: Clone>(x: T, n: usize) -> Result<Vec<T>, String> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|e| {
        format!(
            "Q-table: cannot allocate {:.1} MiB: {e}",
            (n * std::mem::size_of::<T>()) as f64 / (1024.0 * 1024.0)
        )
    })?;
    v.resize(n, x);
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn brute_max(t: &QTable, s: usize) -> f32 {
        (0..t.n_actions()).map(|a| t.get(s, a)).fold(f32::NEG_INFINITY, f32::max)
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
