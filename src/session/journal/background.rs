//! Checkpoints off the session's path. The journal copies the agent's values into a buffer that
//! is reused from one checkpoint to the next (one memcpy, its pages already mapped), and a thread
//! writes the table and checkpoint.json; the session goes on at once, so an abort during a
//! paper-size checkpoint (~1 s of writing) reaches the safe state without waiting for it. One
//! write at a time: a checkpoint that falls due while one is in flight starts with a later record
//! (every record is in the fsync'd journal already, so nothing is lost, resume replays more).

use super::checkpoint::{self, Checkpoint};
use super::layout::RunDir;
use crate::learn::Agent;
use std::sync::Arc;
use std::thread::JoinHandle;

/// Called on the writer thread before each background write (tests hold a write here).
pub type Gate = Arc<dyn Fn() + Send + Sync>;

/// A finished background checkpoint.
#[derive(Debug)]
pub struct Written {
    /// checkpoint.json as written (or why not).
    pub result: Result<Checkpoint, String>,
    /// The agent slot of the table (species × 2 + mode).
    pub slot: usize,
    /// The last record the table covers.
    pub through_n: u64,
}

/// The one background checkpoint writer of a journal.
#[derive(Default)]
pub struct Writer {
    job: Option<JoinHandle<(Written, Vec<f32>)>>,
    /// The copy buffer, back from the last write.
    spare: Vec<f32>,
    gate: Option<Gate>,
}

impl Writer {
    /// Whether a write is in flight.
    pub fn busy(&self) -> bool {
        self.job.is_some()
    }

    /// Installs a hook run on the writer thread before each write.
    pub fn set_gate(&mut self, gate: Gate) {
        self.gate = Some(gate);
    }

    /// Copies `agent`'s table and starts writing it as covering records up to `through_n`;
    /// `cp` is checkpoint.json as it is now. The caller checks `busy()` first.
    pub fn start(&mut self, dir: &RunDir, cp: &Checkpoint, agent: &Agent, through_n: u64) -> std::io::Result<()> {
        let mut buf = std::mem::take(&mut self.spare);
        buf.clear();
        // The model agent's statistics are small (~1.6 MB at paper size): encoded here, in step;
        // it keeps no Q-table.
        let effects = agent.effects_bytes();
        if effects.is_none() {
            buf.extend_from_slice(agent.q.values());
        }
        let (dir, mut cp, header, gate) = (dir.clone(), cp.clone(), agent.table_header(), self.gate.clone());
        let (slot, species) = (agent.slot(), agent.species);
        let job = std::thread::Builder::new().name("checkpoint".into()).spawn(move || {
            if let Some(g) = gate {
                g();
            }
            let result = checkpoint::save_values(
                &dir,
                &mut cp,
                &header,
                species,
                effects.is_none().then_some(&buf[..]),
                effects.as_deref(),
                through_n,
            )
            .map(|()| cp)
            .map_err(|e| format!("checkpoint: {e}"));
            (Written { result, slot, through_n }, buf)
        })?;
        self.job = Some(job);
        Ok(())
    }

    /// The finished write, if one finished since the last call (never blocks).
    pub fn poll(&mut self) -> Option<Written> {
        if self.job.as_ref().is_some_and(|j| j.is_finished()) {
            self.wait()
        } else {
            None
        }
    }

    /// Waits for the write in flight, if any.
    pub fn wait(&mut self) -> Option<Written> {
        let (written, buf) = match self.job.take()?.join() {
            Ok(done) => done,
            Err(_) => {
                let result = Err("checkpoint: the writer thread panicked".into());
                return Some(Written {
                    result,
                    slot: 0,
                    through_n: 0,
                });
            }
        };
        self.spare = buf;
        Some(written)
    }
}
