//! Mixed species (a build of adatoms and molecules, the paper's Fig 1): one input (geometry,
//! spaces, mask, mode), one detection setting, one agent per mode and one ε per species. The
//! loop works on one species at a time with the fields it always had; the other species wait
//! here, and the director's next move swaps its species in.

use super::*;

impl<I: Instrument, O: Observer> Session<I, O> {
    /// Makes species `k` the one the loop works on (a no-op when it is already).
    pub(super) fn switch_species(&mut self, k: usize) {
        if k == self.species || k >= self.parked.len() {
            return;
        }
        let Some(mut next) = self.parked[k].take() else { return };
        std::mem::swap(&mut self.cfg.input, &mut next.input);
        std::mem::swap(&mut self.detect, &mut next.detect);
        std::mem::swap(&mut self.agents, &mut next.agents);
        std::mem::swap(&mut self.mode, &mut next.mode);
        std::mem::swap(&mut self.epsilon, &mut next.epsilon);
        // `next` now holds what the old species had.
        self.parked[self.species] = Some(next);
        self.species = k;
    }

    /// Puts a restored agent where its species keeps it.
    pub(super) fn restore_agent(&mut self, a: Agent) {
        let (s, m) = (a.species, a.mode as usize);
        if s == self.species {
            self.agents[m] = Some(a);
        } else if let Some(Some(p)) = self.parked.get_mut(s) {
            p.agents[m] = Some(a);
        }
    }

    /// Sets the mode and ε a species goes on with after a resume.
    pub(super) fn restore_mode(&mut self, s: usize, mode: Mode, epsilon: f64) {
        if s == self.species {
            (self.mode, self.epsilon) = (mode, epsilon);
        } else if let Some(Some(p)) = self.parked.get_mut(s) {
            (p.mode, p.epsilon) = (mode, epsilon);
        }
    }

    /// Every species' input, in species order (the overview tells them apart by their moieties).
    pub(super) fn all_inputs(&self) -> Vec<(usize, &Input)> {
        let mut v: Vec<(usize, &Input)> = self
            .parked
            .iter()
            .enumerate()
            .filter_map(|(k, p)| p.as_ref().map(|p| (k, &p.input)))
            .collect();
        v.push((self.species, &self.cfg.input));
        v.sort_by_key(|e| e.0);
        v
    }
}
