//! Zero-run encoding of a table's values (Q-table file version 4). Most of a table is exactly
//! zero — the actions never tried — and in the agent's action-major order those zeros lie in long
//! runs, so the file holds only the runs' lengths and the other values: writing and reading cost
//! what was learnt, not the table's size (a paper-size table is 151 MiB of values).
//!
//! Layout: runs until every value is covered, each `zeros: u32 LE`, `literals: u32 LE`, then
//! `literals` values as f32 LE. Only +0.0 counts as zero (bit for bit), so −0.0 comes back as it
//! went in.

/// Values of a block tested for zero at once (the compiler turns the test into vector compares).
const BLOCK: usize = 16;

/// Appends the runs of `values` to `out`.
pub fn encode(values: &[f32], out: &mut Vec<u8>) {
    let zero = |v: &f32| v.to_bits() == 0;
    let mut i = 0;
    while i < values.len() {
        let start = i;
        while i + BLOCK <= values.len() && values[i..i + BLOCK].iter().all(zero) {
            i += BLOCK;
        }
        i += values[i..].iter().take_while(|v| zero(v)).count();
        let zeros = i - start;
        let literals = values[i..].iter().take_while(|v| !zero(v)).count();
        push_run(out, zeros, &values[i..i + literals]);
        i += literals;
    }
}

/// One run; lengths beyond u32 are split into several runs.
fn push_run(out: &mut Vec<u8>, mut zeros: usize, mut literals: &[f32]) {
    let max = u32::MAX as usize;
    while zeros > max {
        out.extend_from_slice(&u32::MAX.to_le_bytes());
        out.extend_from_slice(&0u32.to_le_bytes());
        zeros -= max;
    }
    loop {
        let (now, rest) = literals.split_at(literals.len().min(max));
        out.extend_from_slice(&(zeros as u32).to_le_bytes());
        out.extend_from_slice(&(now.len() as u32).to_le_bytes());
        out.reserve(4 * now.len());
        for v in now {
            out.extend_from_slice(&v.to_le_bytes());
        }
        if rest.is_empty() {
            return;
        }
        (zeros, literals) = (0, rest);
    }
}

/// Decodes runs from the start of `bytes` into `out` (zeroed by the caller: zeros are skipped)
/// until it is covered; returns the bytes the runs took. Err says what is wrong.
pub fn decode(bytes: &[u8], out: &mut [f32]) -> Result<usize, String> {
    let (mut at, mut filled) = (0usize, 0usize);
    let word = |at: usize| -> Result<usize, String> {
        let b = bytes.get(at..at + 4).ok_or("truncated values")?;
        Ok(u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize)
    };
    while filled < out.len() {
        let (zeros, literals) = (word(at)?, word(at + 4)?);
        at += 8;
        let left = out.len() - filled;
        if zeros > left || literals > left - zeros {
            return Err(format!(
                "a run of {zeros} zeros and {literals} values where {left} of the table's values are left"
            ));
        }
        filled += zeros;
        let raw = bytes.get(at..at + 4 * literals).ok_or("truncated values")?;
        for (v, c) in out[filled..filled + literals].iter_mut().zip(raw.chunks_exact(4)) {
            *v = f32::from_le_bytes(c.try_into().expect("4 bytes"));
        }
        (at, filled) = (at + 4 * literals, filled + literals);
    }
    Ok(at)
}

/// The most bytes the runs of `n` values can take: every value a literal, and a run per
/// alternation of zeros and values (at most n / 2 + 1 of them, and the split of long runs).
pub fn longest(n: u64) -> u64 {
    4 * n + 8 * (n / 2 + 2 + n / u64::from(u32::MAX))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn round_trip(values: &[f32]) -> Vec<f32> {
        let mut bytes = Vec::new();
        encode(values, &mut bytes);
        assert!(bytes.len() as u64 <= longest(values.len() as u64), "{} bytes", bytes.len());
        let mut out = vec![0.0f32; values.len()];
        assert_eq!(decode(&bytes, &mut out), Ok(bytes.len()), "every byte used");
        out
    }

    proptest! {
        #[test]
        fn values_come_back_bit_for_bit(raw in proptest::collection::vec(prop_oneof![
            3 => Just(0u32), 1 => Just(0x8000_0000u32), 2 => any::<u32>()], 0..300)) {
            let values: Vec<f32> = raw.iter().map(|&b| f32::from_bits(b)).collect();
            let back: Vec<u32> = round_trip(&values).iter().map(|v| v.to_bits()).collect();
            prop_assert_eq!(back, raw);
        }
    }

    #[test]
    fn a_mostly_zero_table_takes_what_was_learnt() {
        // 1000 actions × 500 states, 20 actions tried: a column of values each.
        let mut v = vec![0.0f32; 500_000];
        for a in (0..1000).step_by(50) {
            v[a * 500..(a + 1) * 500].fill(-0.25);
        }
        let mut bytes = Vec::new();
        encode(&v, &mut bytes);
        assert_eq!(bytes.len(), 20 * (8 + 500 * 4) + 8, "a run per column, one for the zeros after");
        assert_eq!(round_trip(&v), v);
    }

    #[test]
    fn damaged_runs_are_refused() {
        let mut bytes = Vec::new();
        encode(&[0.0, 1.0, 2.0, 0.0], &mut bytes);
        let mut out = [0.0f32; 4];
        assert_eq!(decode(&bytes[..bytes.len() - 1], &mut out), Err("truncated values".into()));
        let mut long = bytes.clone();
        long[0] = 9; // nine zeros in a table of four
        let e = decode(&long, &mut out).unwrap_err();
        assert!(e.contains("a run of 9 zeros") && e.contains("4 of the table's values"), "{e}");
        // A table covered before the runs end: the bytes used say so (the file reader refuses
        // what is left before the checksum).
        let mut out = [0.0f32; 3];
        assert_eq!(decode(&bytes, &mut out), Ok(16));
        assert!(16 < bytes.len());
    }
}
