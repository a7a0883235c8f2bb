//! What the loop hands to an observer (the journal, a front-end's forwarder) as it goes.

use super::event::Event;
use super::plan::MoietyPlan;
use super::record::StepRecord;
use super::setup::Outcome;
use crate::image::{ScanImage, ScanPurpose};
use crate::instrument::ledger::Tally;
use crate::learn::Agent;

/// What the loop hands to an observer (the journal) after each step and event.
pub trait Observer: Send {
    /// A manipulation was done and learnt from. Default: keep nothing.
    fn step(&mut self, _record: &StepRecord, _agent: &Agent) -> Result<(), String> {
        Ok(())
    }
    /// An event happened. Default: keep nothing.
    fn event(&mut self, _event: &Event) -> Result<(), String> {
        Ok(())
    }
    /// The session ends: final checkpoints. Default: keep nothing.
    fn finish(&mut self, _agents: &[&Agent], _outcome: &Outcome) -> Result<(), String> {
        Ok(())
    }
    /// The goals changed (a goal added, moved or deleted, a moiety added): the moieties with
    /// their current position and whole goal lists. Default: keep nothing.
    fn goals(&mut self, _moieties: &[MoietyPlan], _cyclic: bool) -> Result<(), String> {
        Ok(())
    }
    /// A scan was taken for `purpose`; `n` manipulations are done so far (one whose outcome the
    /// scan images counts, though not yet recorded). `Ok(Some(note))`: a note for the run's
    /// events (e.g. the images' disk budget ran out). Default: keep nothing.
    fn scan(&mut self, _image: &ScanImage, _n: u64, _purpose: ScanPurpose) -> Result<Option<String>, String> {
        Ok(None)
    }
    /// The work ended short of complete (a build with sites left open), for why: the run's
    /// state says so, not "finished". Default: keep nothing.
    fn stopped_short(&mut self, _why: &str) {}
    /// The session ends: the instrument time after its last record, in no record. Default: keep
    /// nothing.
    fn unrecorded(&mut self, _tail: &Tally) {}
}

/// An observer that keeps nothing.
#[derive(Debug, Default)]
pub struct NoObserver;

impl Observer for NoObserver {}

/// A boxed observer is one: every method forwards (none falls back to a default), so the session
/// can run on `Box<dyn Observer>` and be compiled once.
impl<O: Observer + ?Sized> Observer for Box<O> {
    fn step(&mut self, record: &StepRecord, agent: &Agent) -> Result<(), String> {
        (**self).step(record, agent)
    }
    fn event(&mut self, event: &Event) -> Result<(), String> {
        (**self).event(event)
    }
    fn finish(&mut self, agents: &[&Agent], outcome: &Outcome) -> Result<(), String> {
        (**self).finish(agents, outcome)
    }
    fn goals(&mut self, moieties: &[MoietyPlan], cyclic: bool) -> Result<(), String> {
        (**self).goals(moieties, cyclic)
    }
    fn scan(&mut self, image: &ScanImage, n: u64, purpose: ScanPurpose) -> Result<Option<String>, String> {
        (**self).scan(image, n, purpose)
    }
    fn stopped_short(&mut self, why: &str) {
        (**self).stopped_short(why)
    }
    fn unrecorded(&mut self, tail: &Tally) {
        (**self).unrecorded(tail)
    }
}
