//! Locating a moiety whose position was only assumed (a real instrument, goals without a start):
//! one scan of the frame the controller already has, where the user left it; the one adsorbate
//! found there is taken, otherwise the user picks one (or a headless run stops with the list).

use super::*;
use crate::instrument::InstrumentError;

impl<I: Instrument, O: Observer> Session<I, O> {
    /// Finds moiety `i` in the controller's frame; None to go on, or how the session ended.
    pub(super) async fn locate_in_frame(&mut self, i: usize) -> Option<Outcome> {
        let Some(frame) = self.inst.controller_frame() else {
            // The simulator has no frame of its own: its surface is the plan.
            return self.locate_initial(i).await;
        };
        let img = match self.scan_in(frame).await {
            Ok(img) => img,
            Err(e @ (InstrumentError::Refused { .. } | InstrumentError::OutOfLimits(_))) => {
                let why = format!("the controller's frame ({}) cannot be scanned: {e}", describe(&frame));
                return self.wait_for_placement(i, why).await;
            }
            Err(e) => return Some(self.instrument_failed(e).await),
        };
        let found = crate::vision::detect_all(&img, &self.detect);
        if let [d] = found.as_slice() {
            let iso = self.cfg.input.raw.moiety.isotropic;
            let theta = if iso { 0.0 } else { d.orientation_deg.unwrap_or(0.0) };
            self.place(
                i,
                Pose {
                    x: d.x_nm,
                    y: d.y_nm,
                    theta_deg: theta,
                },
                d.confidence,
            );
            let msg = format!(
                "moiety {i} located at ({:.2}, {:.2}) nm: the one adsorbate in the controller's frame ({})",
                d.x_nm,
                d.y_nm,
                describe(&frame)
            );
            self.emit(Event::Info(msg)).await;
            return None;
        }
        let positions: Vec<(f64, f64)> = found.iter().map(|d| (d.x_nm, d.y_nm)).collect();
        let why = match positions.len() {
            0 => format!("no adsorbate found in the controller's frame ({})", describe(&frame)),
            n => {
                // The candidates go on the map, where the user picks one.
                self.cfg.adsorbates.extend(positions.iter().copied());
                format!("{n} adsorbates in the controller's frame at {}", list(&positions))
            }
        };
        self.wait_for_placement(i, why).await
    }

    /// Waits until the user says where moiety `i` is (an adsorbate on the map, the tip's
    /// position, or `ctl RUN moiety X Y`); a headless run stops with the reason.
    async fn wait_for_placement(&mut self, i: usize, why: String) -> Option<Outcome> {
        self.unplaced = Some(i);
        let ask = if self.cfg.interactive {
            "pick the moiety on the map, or put the tip over it and take the tip position"
        } else {
            "say where the moiety is with a [[moiety]] table's position_nm in the goals file"
        };
        self.status = RunStatus::WaitingForUser(format!("moiety {i} not located: {why}: {ask}"));
        self.emit(Event::Warning(format!("moiety {i} not located: {why}"))).await;
        let _ = self.inst.safe_state().await;
        self.handle_commands().await
    }

    /// The user named where the unplaced moiety is: it is detected near `at` (AddMoiety while
    /// a moiety waits to be located).
    pub(super) async fn place_near(&mut self, at: (f64, f64)) -> Result<(), String> {
        let i = self.unplaced.ok_or("no moiety waits to be located")?;
        self.active = i;
        let (pose, confidence) = self
            .find(at)
            .await
            .map_err(|e| e.to_string())?
            .ok_or_else(|| format!("no adsorbate found near ({:.2}, {:.2}) nm", at.0, at.1))?;
        self.cfg.adsorbates.retain(|p| crate::geom::dist(*p, (pose.x, pose.y)) > 0.5);
        self.place(i, pose, confidence);
        let what = format!("moiety {i} is the adsorbate at ({:.3}, {:.3}) nm", pose.x, pose.y);
        self.emit(Event::Info(format!("user: {what}"))).await;
        self.placed().await;
        Ok(())
    }

    /// The wait for a location is over: go on.
    pub(super) async fn placed(&mut self) {
        self.unplaced = None;
        if matches!(self.status, RunStatus::WaitingForUser(_)) {
            self.status = RunStatus::Running;
            self.emit(Event::Resumed).await;
        }
    }

    fn place(&mut self, i: usize, pose: Pose, confidence: f64) {
        let m = &mut self.moieties[i];
        (m.pose, m.confidence) = (pose, confidence);
        m.path.clear();
        m.path.push_back((pose.x, pose.y));
        self.publish();
    }
}

/// A frame in a few words: centre and size, nm.
fn describe(f: &ScanFrame) -> String {
    format!(
        "centre ({:.2}, {:.2}) nm, {:.1} × {:.1} nm",
        f.centre_nm.0, f.centre_nm.1, f.size_nm.0, f.size_nm.1
    )
}

/// Positions as `(x, y), (x, y) nm`, at most eight.
fn list(p: &[(f64, f64)]) -> String {
    let shown: Vec<String> = p.iter().take(8).map(|q| format!("({:.2}, {:.2})", q.0, q.1)).collect();
    let more = if p.len() > 8 {
        format!(" and {} more", p.len() - 8)
    } else {
        String::new()
    };
    format!("{}{more} nm", shown.join(", "))
}
