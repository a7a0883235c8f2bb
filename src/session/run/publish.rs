//! The snapshot front-ends read, rebuilt from the loop's state.

use super::*;

impl<I: Instrument, O: Observer> Session<I, O> {
    /// Publishes the current state.
    pub(super) fn publish(&mut self) {
        let mode = self.mode;
        // The counters and the ASM page are the current mode's: each mode has its own mask and |A|.
        let n_actions = self.cfg.input.actions_for(mode).len();
        if self.snap.mask.cells.is_empty() || self.snap.mask.mode != mode {
            let old = std::mem::take(&mut self.snap.mask);
            let old_mode = old.mode as usize;
            if !old.cells.is_empty() {
                // Kept, with what a sweep measured into it, for a switch back.
                self.mask_views[old_mode] = Some(old);
            }
            self.snap.mask = self.mask_views[mode as usize].take().unwrap_or_else(|| mask_view(&self.cfg.input, mode));
        }
        let distinct = self.agents[mode as usize].as_ref().map_or(0, |a| a.distinct_actions());
        let s = &mut self.snap;
        s.status = self.status.clone();
        s.mode = mode;
        s.epsilon = self.epsilon;
        s.radius_nm = self.cfg.input.raw.goal.radius_nm;
        s.active = self.active;
        s.adsorbates = self.cfg.adsorbates.iter().copied().chain(self.reference).collect();
        s.counters.distinct_actions = distinct;
        s.counters.n_actions = n_actions;
        s.elapsed_s = self.started.elapsed().as_secs_f64();
        s.run_dir = self.cfg.run_dir.as_ref().map(|d| d.display().to_string());
        s.moieties = self
            .moieties
            .iter()
            .map(|m| MoietyView {
                pose: m.pose,
                path: m.path.iter().copied().collect(),
                goals: m.goals.clone(),
                goal_index: m.goal_index,
                reached: m.reached,
            })
            .collect();
        s.build = self.director.as_ref().and_then(|d| d.view());
        s.agent = self.cfg.input.raw.agent;
        s.moiety = Some(self.cfg.input.raw.moiety.clone());
        s.instrument_time = self.inst.instrument_time();
        let _ = self.snapshots.send(Arc::new(s.clone()));
    }
}
