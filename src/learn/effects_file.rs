//! The model agent's statistics file `e-<mode>-<n>.bin`, laid out like the Q-table file
//! (qfile.rs): `MAMSTMEF`, version u32, header length u32, the JSON header of the space it was
//! made for (the Q-table's header, schema `mamstm.effects/1`), the window u32, then per action
//! `total u32, held u16, next u16, fresh u16` and `window` effects `(Δx, Δy, Δθ)` as f32, all
//! little-endian, then a CRC-32 of everything after the header. `fresh`: how many of the newest
//! held effects came after the last tip change (version 2; version 1 files have no `fresh`, and
//! every effect counts as fresh).

use super::effects::Effects;
use super::qfile::TableHeader;
use std::path::Path;

/// Magic bytes of a statistics file.
pub const MAGIC: &[u8; 8] = b"MAMSTMEF";
/// Format version written and read.
pub const VERSION: u32 = 2;
/// Schema tag in the header.
pub const SCHEMA: &str = "mamstm.effects/1";

/// The file's bytes for `header`'s space.
pub fn encode(effects: &Effects, header: &TableHeader) -> Vec<u8> {
    let mut header = header.clone();
    header.schema = SCHEMA.into();
    let json = serde_json::to_vec(&header).expect("a header serialises");
    let (window, samples, held, next, total) = (effects.window, &effects.samples, &effects.held, &effects.next, &effects.total);
    let mut buf = Vec::with_capacity(json.len() + 32 + samples.len() * 12 + held.len() * 8);
    buf.extend_from_slice(MAGIC);
    buf.extend_from_slice(&VERSION.to_le_bytes());
    buf.extend_from_slice(&(json.len() as u32).to_le_bytes());
    buf.extend_from_slice(&json);
    let body = buf.len();
    buf.extend_from_slice(&(window as u32).to_le_bytes());
    for a in 0..held.len() {
        buf.extend_from_slice(&total[a].to_le_bytes());
        buf.extend_from_slice(&held[a].to_le_bytes());
        buf.extend_from_slice(&next[a].to_le_bytes());
        buf.extend_from_slice(&effects.fresh(a).to_le_bytes());
        for e in &samples[a * window..(a + 1) * window] {
            for v in e {
                buf.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    let sum = crc32fast::hash(&buf[body..]);
    buf.extend_from_slice(&sum.to_le_bytes());
    buf
}

/// Writes the statistics atomically.
pub fn save(path: &Path, effects: &Effects, header: &TableHeader) -> std::io::Result<()> {
    crate::util::atomic_write(path, &encode(effects, header))
}

/// Reads a statistics file, refusing one made for another space (naming what differs), a damaged
/// one (checksum) or one whose values are not finite: one line naming the file.
pub fn load(path: &Path, expect: &TableHeader) -> Result<Effects, String> {
    let bytes = crate::util::read_member(path, u64::MAX - 1).map_err(|e| format!("{}: cannot open: {e}", path.display()))?;
    decode(&bytes, expect).map_err(|m| format!("{}: not a valid model-agent statistics file: {m}", path.display()))
}

/// Little-endian reader over a byte slice.
struct Cursor<'a>(&'a [u8]);

impl Cursor<'_> {
    fn take<const N: usize>(&mut self) -> Result<[u8; N], String> {
        if self.0.len() < N {
            return Err("truncated".into());
        }
        let (head, rest) = self.0.split_at(N);
        self.0 = rest;
        Ok(head.try_into().expect("N bytes"))
    }
    fn u32(&mut self) -> Result<u32, String> {
        self.take::<4>().map(u32::from_le_bytes)
    }
    fn u16(&mut self) -> Result<u16, String> {
        self.take::<2>().map(u16::from_le_bytes)
    }
    fn f32(&mut self) -> Result<f32, String> {
        self.take::<4>().map(f32::from_le_bytes)
    }
}

/// Parses the bytes of a statistics file (see [`load`]).
pub fn decode(bytes: &[u8], expect: &TableHeader) -> Result<Effects, String> {
    let mut c = Cursor(bytes);
    if c.take::<8>().ok().as_ref() != Some(MAGIC) {
        return Err("wrong magic (expected MAMSTMEF)".into());
    }
    let version = c.u32()?;
    if !(1..=VERSION).contains(&version) {
        return Err(format!("format version {version}, this build reads 1 … {VERSION}"));
    }
    let hlen = c.u32()? as usize;
    if hlen > c.0.len() {
        return Err("truncated header".into());
    }
    let (json, rest) = c.0.split_at(hlen);
    let header: TableHeader = serde_json::from_slice(json).map_err(|e| format!("header: {e}"))?;
    if header.schema != SCHEMA {
        return Err(format!("schema {:?}, expected {SCHEMA:?}", header.schema));
    }
    if let Some(diff) = header.differs_from(expect) {
        return Err(format!("made for another space: {diff}"));
    }
    if rest.len() < 8 {
        return Err("truncated".into());
    }
    let (body, trailer) = rest.split_at(rest.len() - 4);
    if u32::from_le_bytes(trailer.try_into().expect("4 bytes")) != crc32fast::hash(body) {
        return Err("checksum mismatch (damaged file)".into());
    }
    let mut c = Cursor(body);
    let window = c.u32()? as usize;
    let n = header.n_actions;
    let per_action = if version >= 2 { 10 } else { 8 };
    let need = 4 + n * (per_action + window * 12);
    if window == 0 || body.len() != need {
        return Err(format!("size {} bytes of statistics, expected {need} (window {window})", body.len()));
    }
    let (mut held, mut next, mut total) = (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
    let mut fresh = Vec::with_capacity(n);
    let mut samples = Vec::with_capacity(n * window);
    for a in 0..n {
        total.push(c.u32()?);
        held.push(c.u16()?);
        next.push(c.u16()?);
        let f = if version >= 2 { c.u16()? } else { u16::MAX };
        fresh.push(f.min(held[a]));
        for _ in 0..window {
            let e = [c.f32()?, c.f32()?, c.f32()?];
            if e.iter().any(|v| !v.is_finite()) {
                return Err(format!("action {a}: effect {e:?}: every value must be finite"));
            }
            samples.push(e);
        }
    }
    let mut fx = Effects::from_parts(window, samples, held, next, total)?;
    fx.set_fresh(&fresh);
    Ok(fx)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::input::{Input, Mode};

    fn header(mode: Mode) -> TableHeader {
        let input = Input::paper();
        crate::learn::agent::table_header(&input.states, input.actions_for(mode), mode)
    }

    #[test]
    fn round_trip_and_every_damage_is_refused() {
        let h = header(Mode::Vertical);
        let mut e = Effects::new(h.n_actions, 4);
        for k in 0..10 {
            e.observe(k % 3, 0.1 * k as f32, -0.2, 60.0);
        }
        let bytes = encode(&e, &h);
        assert_eq!(decode(&bytes, &h).unwrap(), e);
        // After a tip change only the effects since count in the move rate; the file keeps that.
        e.tip_changed_at(e.clock());
        e.observe(1, 0.3, 0.0, 0.0);
        let back = decode(&encode(&e, &h), &h).unwrap();
        assert_eq!((back.fresh(0), back.fresh(1), back.fresh(2)), (0, 1, 0));
        assert_eq!((e.fresh(0), e.fresh(1)), (0, 1));
        assert_eq!(back.predict(1, 1.0, 0.0), e.predict(1, 1.0, 0.0));
        let mut bad = bytes.clone();
        let n = bad.len();
        bad[n - 10] ^= 1;
        assert!(decode(&bad, &h).unwrap_err().contains("checksum mismatch"));
        assert!(decode(&bytes[..n - 3], &h).is_err());
        assert!(decode(b"MAMSTMQT\x02\0\0\0", &h).unwrap_err().contains("wrong magic"));
        let e = decode(&bytes, &header(Mode::Lateral)).unwrap_err();
        assert!(e.contains("made for another space"), "{e}");
    }
}
