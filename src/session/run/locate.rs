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
        let img = match self.scan_in(frame, ScanPurpose::Locate).await {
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
        let (pose, confidence) = self.pick(at, Some(i)).await?;
        self.active = i;
        self.cfg.adsorbates.retain(|p| crate::geom::dist(*p, (pose.x, pose.y)) > 0.5);
        self.place(i, pose, confidence);
        let what = format!("moiety {i} is the adsorbate at ({:.3}, {:.3}) nm", pose.x, pose.y);
        self.emit(Event::Info(format!("user: {what}"))).await;
        self.placed().await;
        Ok(())
    }

    /// The adsorbate the user named at `at` (a pick on the map, `ctl RUN moiety X Y`): the one
    /// detected within a pick radius (twice the moiety's width, at least 1 nm) of `at` in one
    /// frame there. Refused when there is none, when two are about as near (the pick would be a
    /// guess), or when it is a moiety already tracked (other than `except`).
    pub(super) async fn pick(&mut self, at: (f64, f64), except: Option<usize>) -> Result<(Pose, f64), String> {
        let img = self.image(at, 1.0, ScanPurpose::Pick).await.map_err(|e| e.to_string())?;
        let width = self.detect.expected.width_nm;
        let radius = (2.0 * width).max(1.0);
        let d = |p: &crate::vision::Detection| crate::geom::dist((p.x_nm, p.y_nm), at);
        let mut near: Vec<_> = crate::vision::detect_all(&img, &self.detect)
            .into_iter()
            .filter(|p| d(p) <= radius)
            .collect();
        near.sort_by(|a, b| d(a).total_cmp(&d(b)));
        let xy = |p: &crate::vision::Detection| format!("({:.2}, {:.2})", p.x_nm, p.y_nm);
        let best = match near.as_slice() {
            [] => {
                return Err(format!(
                    "no adsorbate within {radius:.1} nm of ({:.2}, {:.2}) nm: name a position on one",
                    at.0, at.1
                ));
            }
            [a, b, ..] if d(b) < d(a) + 0.5 * width => {
                return Err(format!(
                    "({:.2}, {:.2}) nm is about as near to the adsorbate at {} as to the one at {} nm: name one more closely",
                    at.0,
                    at.1,
                    xy(a),
                    xy(b)
                ));
            }
            [a, ..] => a,
        };
        let same = (0.5 * width).max(0.3);
        if let Some(k) = (0..self.moieties.len())
            .filter(|k| Some(*k) != except)
            .find(|k| crate::geom::dist((self.moieties[*k].pose.x, self.moieties[*k].pose.y), (best.x_nm, best.y_nm)) < same)
        {
            return Err(format!("the adsorbate at {} nm is moiety {k} already", xy(best)));
        }
        let theta = if self.cfg.input.raw.moiety.isotropic {
            0.0
        } else {
            best.orientation_deg.unwrap_or(0.0)
        };
        let pose = Pose {
            x: best.x_nm,
            y: best.y_nm,
            theta_deg: theta,
        };
        Ok((pose, best.confidence))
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
