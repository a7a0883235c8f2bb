//! Maximum trackers of the Q-table ([`Top`]), stored field by field for many sets ([`Tops`]),
//! and the branch-free sweep of one column with the trackers of its blocks and rows.

use super::memory::filled_vec;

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
        let (t, ok) = self.changed(old, new);
        *self = t;
        ok
    }

    /// The tracker after one member changed from `old` to `new`, and false when it cannot tell
    /// the new maximum (then `self` unchanged). Branch-free — selects only — so that a sweep over
    /// many trackers vectorises: remove `old`, then insert `new`.
    #[inline(always)]
    pub fn changed(self, old: f32, new: f32) -> (Self, bool) {
        let Self { max, ties, second, second_n } = self;
        // Remove old: one tie fewer, or one second fewer (at 0 the second stays a valid bound).
        let at_max = old == max;
        let n1 = second_n - (!at_max & (old == second) & (second_n > 0)) as u32;
        let t1 = ties - at_max as u32;
        // The unique maximum left: an exact second takes over (below it only a bound is known);
        // without one the maximum is unknown, and only a new value above the bound can tell it.
        let promote = (t1 == 0) & (n1 > 0);
        let unknown = (t1 == 0) & (n1 == 0);
        let (m2, t2, n2) = if promote { (second, n1, 0) } else { (max, t1, n1) };
        // Insert new.
        let fail = unknown & (new <= second);
        let above = !unknown & (new > m2);
        let level = !unknown & (new == m2);
        let below = !unknown & (new < m2);
        let new_max = above | unknown;
        let new_second = below & (new > second);
        let one_more = below & (new == second) & (n2 > 0);
        let out = Self {
            max: if new_max { new } else { m2 },
            ties: if new_max { 1 } else { t2 + level as u32 },
            second: if above {
                m2
            } else if new_second {
                new
            } else {
                second
            },
            second_n: if above {
                t2
            } else if new_second {
                1
            } else {
                n2 + one_more as u32
            },
        };
        (if fail | (old == new) { self } else { out }, !fail | (old == new))
    }
}

/// Trackers of many sets, field by field (`[set]` each), so that a sweep over consecutive sets
/// loads and stores whole vectors of each field.
#[derive(Debug, Clone)]
pub(super) struct Tops {
    pub(super) max: Vec<f32>,
    pub(super) ties: Vec<u32>,
    pub(super) second: Vec<f32>,
    pub(super) second_n: Vec<u32>,
}

impl Tops {
    /// `n` copies of `t`.
    pub(super) fn filled(t: Top, n: usize) -> Result<Self, String> {
        Ok(Self {
            max: filled_vec(t.max, n)?,
            ties: filled_vec(t.ties, n)?,
            second: filled_vec(t.second, n)?,
            second_n: filled_vec(t.second_n, n)?,
        })
    }

    /// Tracker i.
    #[inline(always)]
    pub(super) fn get(&self, i: usize) -> Top {
        Top {
            max: self.max[i],
            ties: self.ties[i],
            second: self.second[i],
            second_n: self.second_n[i],
        }
    }

    /// Replaces tracker i.
    #[inline(always)]
    pub(super) fn set(&mut self, i: usize, t: Top) {
        (self.max[i], self.ties[i], self.second[i], self.second_n[i]) = (t.max, t.ties, t.second, t.second_n);
    }

    /// The fields of trackers `first .. first + len`.
    pub(super) fn slices(&mut self, first: usize, len: usize) -> TopSlices<'_> {
        TopSlices {
            max: &mut self.max[first..][..len],
            ties: &mut self.ties[first..][..len],
            second: &mut self.second[first..][..len],
            second_n: &mut self.second_n[first..][..len],
        }
    }
}

/// The fields of consecutive trackers.
pub(super) struct TopSlices<'a> {
    max: &'a mut [f32],
    ties: &'a mut [u32],
    second: &'a mut [f32],
    second_n: &'a mut [u32],
}

/// One column of the vertical sweep: its values, targets, and the trackers of its blocks and
/// rows (state k of each slice is the same state).
pub(super) struct Column<'a> {
    pub(super) q: &'a mut [f32],
    pub(super) targets: &'a [f32],
    pub(super) alpha: f32,
    pub(super) blocks: TopSlices<'a>,
    pub(super) rows: TopSlices<'a>,
    /// Out: [`RESCAN_BLOCK`] or [`RESCAN_ROW`] where the trackers cannot tell (else 0).
    pub(super) later: &'a mut [u8],
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn sweep_column_avx2(c: Column<'_>) {
    sweep_column(c)
}

/// Q(s, a) += α (target − Q(s, a)), then the block tracker, then — where the block maximum moved —
/// the row tracker, all branch-free so that it vectorises; where a tracker cannot tell, it is left
/// as it was and the state marked. (Before: one branchy loop, ~18 cycles a state.)
#[inline(always)]
pub(super) fn sweep_column(c: Column<'_>) {
    let (b, r) = (c.blocks, c.rows);
    let values = c.q.iter_mut().zip(c.targets).zip(c.later.iter_mut());
    let blocks = b
        .max
        .iter_mut()
        .zip(b.ties.iter_mut())
        .zip(b.second.iter_mut().zip(b.second_n.iter_mut()));
    let rows = r
        .max
        .iter_mut()
        .zip(r.ties.iter_mut())
        .zip(r.second.iter_mut().zip(r.second_n.iter_mut()));
    for (((q, &t), later), (((bm, bt), (bs, bn)), ((rm, rt), (rs, rn)))) in values.zip(blocks.zip(rows)) {
        let before = *q;
        *q += c.alpha * (t - before);
        let block = Top {
            max: *bm,
            ties: *bt,
            second: *bs,
            second_n: *bn,
        };
        let (block2, block_ok) = block.changed(before, *q);
        (*bm, *bt, *bs, *bn) = (block2.max, block2.ties, block2.second, block2.second_n);
        let moved = block_ok & (block2.max != block.max);
        let row = Top {
            max: *rm,
            ties: *rt,
            second: *rs,
            second_n: *rn,
        };
        let (row2, row_ok) = row.changed(block.max, block2.max);
        let row3 = if moved & row_ok { row2 } else { row };
        (*rm, *rt, *rs, *rn) = (row3.max, row3.ties, row3.second, row3.second_n);
        *later = if !block_ok {
            RESCAN_BLOCK
        } else if moved & !row_ok {
            RESCAN_ROW
        } else {
            0
        };
    }
}

/// [`QTable::update_column`]'s marks: the block needs a rescan (and then its row).
pub(super) const RESCAN_BLOCK: u8 = 1;
/// [`QTable::update_column`]'s marks: the row needs a rescan.
pub(super) const RESCAN_ROW: u8 = 2;
