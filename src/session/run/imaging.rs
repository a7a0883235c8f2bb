//! Imaging around the moiety and finding it again: frames kept inside the allowed area, larger
//! frames before a moiety counts as lost, the reference adsorbate followed against drift.

use super::*;
use crate::config::settings::Strategy;
use crate::vision::find_moiety_apart;
use crate::vision::relocate::{LocalSearch, Next, acceptance_nm, look};

impl<I: Instrument, O: Observer> Session<I, O> {
    /// A square frame around `centre`, shifted (and shrunk if need be) to stay inside the
    /// allowed area, so that re-imaging near the area's edge is not refused.
    pub(super) fn scan_frame(&self, centre: (f64, f64), scale: f64) -> ScanFrame {
        let s = &self.cfg.settings.imaging;
        self.square_at(centre, s.frame_nm * scale, s.pixels)
    }

    /// A square frame of `side` nm and `pixels` around `centre`, inside the allowed area.
    fn square_at(&self, centre: (f64, f64), side: f64, pixels: usize) -> ScanFrame {
        let [x0, y0, x1, y1] = self.cfg.settings.safety.area_nm;
        // Half a µm-millionth inside, so that a corner at the area's edge is not outside it by
        // a rounding error (a 3 nm frame at y0 = -0.3 had its corner at -0.30000000000000004).
        let e = 5e-7;
        let side = side.min(x1 - x0 - 2.0 * e).min(y1 - y0 - 2.0 * e);
        let h = side / 2.0;
        let c = (centre.0.clamp(x0 + h + e, x1 - h - e), centre.1.clamp(y0 + h + e, y1 - h - e));
        ScanFrame::square(c, side, pixels)
    }

    /// `local`: half the side of the square in which a detection in the local frame counts (the
    /// frame less half the moiety's length: nearer its edge the moiety may be cut).
    pub(super) fn local_acceptance_nm(&self) -> f64 {
        acceptance_nm(self.cfg.settings.imaging.local_frame_nm / 2.0, &self.detect.expected)
    }

    /// `strategy = "local"`: the frames of [`LocalSearch`] around `expected` (`was`: where the
    /// moiety was before). Found with enough confidence: the pose; otherwise where to centre the
    /// full frame (the detection, or `expected`).
    async fn find_local(&mut self, expected: (f64, f64), was: (f64, f64)) -> Result<Result<(Pose, f64), (f64, f64)>, InstrumentError> {
        let im = &self.cfg.settings.imaging;
        let min_confidence = im.min_confidence;
        let mut search = LocalSearch::new(expected, was, im);
        let mut ask = search.first();
        loop {
            let frame = self.square_at(ask.centre_nm, ask.side_nm, ask.pixels);
            let img = self.scan_in(frame, ScanPurpose::Frame).await?;
            let track = self.director.as_ref().map_or(f64::INFINITY, |d| d.track_radius());
            let iso = self.cfg.input.raw.moiety.isotropic;
            let others = self.neighbours();
            let d = find_moiety_apart(&img, ask.centre_nm, (ask.side_nm * 0.45).min(track), iso, &self.detect, &others);
            match search.next(look(&frame, d, &self.detect.expected, min_confidence)) {
                Next::Scan(next) => ask = next,
                Next::Full(at) => return Ok(Err(at)),
                Next::Found(d) => {
                    let prev_theta = self.moieties[self.active].pose.theta_deg;
                    let theta = if iso { 0.0 } else { d.orientation_deg.unwrap_or(prev_theta) };
                    let pose = Pose {
                        x: d.x_nm,
                        y: d.y_nm,
                        theta_deg: theta,
                    };
                    return Ok(Ok((pose, d.confidence)));
                }
            }
        }
    }

    /// Scans a frame around a position for `purpose`; instrument errors stop the session.
    pub(super) async fn image(&mut self, centre: (f64, f64), scale: f64, purpose: ScanPurpose) -> Result<ScanImage, InstrumentError> {
        let frame = self.scan_frame(centre, scale);
        self.scan_in(frame, purpose).await
    }

    /// Scans one frame: the image is kept (journal, snapshot) and returned.
    pub(super) async fn scan_in(&mut self, frame: ScanFrame, purpose: ScanPurpose) -> Result<ScanImage, InstrumentError> {
        self.inst.set_frame(frame).await?;
        let img = self.inst.scan(Channel::Topography).await?;
        // Named for the manipulation whose outcome it shows (0: before the first).
        let n = self.snap.counters.manipulations + u64::from(self.imaging_outcome);
        match self.observer.scan(&img, n, purpose) {
            Ok(None) => {}
            Ok(Some(note)) => self.emit(Event::Info(note)).await,
            Err(e) => tracing::warn!("journal: scan image not saved: {e}"),
        }
        self.snap.frame = Some(frame);
        self.snap.image = Some(Arc::new(img.clone()));
        Ok(img)
    }

    /// Where the other moieties of a build are (the moving block is never one of them); empty
    /// outside a build.
    fn neighbours(&self) -> Vec<(f64, f64)> {
        self.director
            .as_ref()
            .map_or_else(Vec::new, |d| d.keep_out().iter().map(|k| k.at).collect())
    }

    /// Finds the active moiety near `expected`, re-imaging larger frames before giving up.
    pub(super) async fn find(&mut self, expected: (f64, f64)) -> Result<Option<(Pose, f64)>, InstrumentError> {
        self.find_around(expected, expected).await
    }

    /// [`Self::find`] for a moiety expected at `expected` that was at `was` (the local
    /// strategy's second frame covers both).
    pub(super) async fn find_around(&mut self, expected: (f64, f64), was: (f64, f64)) -> Result<Option<(Pose, f64)>, InstrumentError> {
        let mut expected = expected;
        if self.cfg.settings.imaging.strategy == Strategy::Local {
            match self.find_local(expected, was).await? {
                Ok(found) => return Ok(Some(found)),
                Err(near) => expected = near,
            }
        }
        let iso = self.cfg.input.raw.moiety.isotropic;
        let prev_theta = self.moieties[self.active].pose.theta_deg;
        for k in 0..=self.cfg.lost_tries {
            let scale = 1.0 + k as f64;
            let purpose = if k == 0 { ScanPurpose::Frame } else { ScanPurpose::Search };
            let img = self.image(expected, scale, purpose).await?;
            let track = self.director.as_ref().map_or(f64::INFINITY, |d| d.track_radius());
            let radius = (self.cfg.settings.imaging.frame_nm * scale * 0.45).min(track);
            if let Some(d) = find_moiety_apart(&img, expected, radius, iso, &self.detect, &self.neighbours()) {
                let theta = d.orientation_deg.unwrap_or(prev_theta);
                return Ok(Some((
                    Pose {
                        x: d.x_nm,
                        y: d.y_nm,
                        theta_deg: if iso { 0.0 } else { theta },
                    },
                    d.confidence,
                )));
            }
        }
        Ok(None)
    }

    /// Looks for the active moiety along the segment `from` → `to` in frames of the usual size,
    /// overlapping by a fifth (a moiety dropped mid-drag lies on the path).
    pub(super) async fn find_on_path(&mut self, from: (f64, f64), to: (f64, f64)) -> Result<Option<(Pose, f64)>, InstrumentError> {
        let iso = self.cfg.input.raw.moiety.isotropic;
        let prev_theta = self.moieties[self.active].pose.theta_deg;
        let side = self.cfg.settings.imaging.frame_nm;
        let len = crate::geom::dist(from, to);
        let n = (len / (0.8 * side)).ceil().max(1.0) as usize;
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let at = (from.0 + t * (to.0 - from.0), from.1 + t * (to.1 - from.1));
            let img = self.image(at, 1.0, ScanPurpose::Path).await?;
            if let Some(d) = find_moiety_apart(&img, at, side * 0.6, iso, &self.detect, &self.neighbours()) {
                let theta = if iso { 0.0 } else { d.orientation_deg.unwrap_or(prev_theta) };
                return Ok(Some((
                    Pose {
                        x: d.x_nm,
                        y: d.y_nm,
                        theta_deg: theta,
                    },
                    d.confidence,
                )));
            }
        }
        Ok(None)
    }

    /// First detection of moiety i at its planned position.
    pub(super) async fn locate_initial(&mut self, i: usize) -> Option<Outcome> {
        let p = (self.moieties[i].pose.x, self.moieties[i].pose.y);
        match self.find(p).await {
            Ok(Some((pose, c))) => {
                let m = &mut self.moieties[i];
                m.pose = pose;
                m.confidence = c;
                m.path.push_back((pose.x, pose.y));
                self.publish();
                None
            }
            Ok(None) => {
                self.status = RunStatus::WaitingForUser(format!("moiety {i} not found at ({:.2}, {:.2}) nm", p.0, p.1));
                self.emit(Event::MoietyLost { moiety: i }).await;
                self.handle_commands().await
            }
            Err(e) => Some(self.instrument_failed(e).await),
        }
    }

    /// Re-detects the reference adsorbate and moves every goal by how far it drifted.
    pub(super) async fn follow_reference(&mut self, _plan: ReferencePlan) -> Result<(), InstrumentError> {
        let Some(old) = self.reference else { return Ok(()) };
        let img = self.image(old, 1.0, ScanPurpose::Reference).await?;
        let radius = self.cfg.settings.imaging.frame_nm * 0.4;
        let Some(d) = find_moiety(&img, old, radius, true, &self.detect) else {
            self.emit(Event::Info(format!(
                "reference adsorbate not found near ({:.2}, {:.2}) nm; goals not corrected",
                old.0, old.1
            )))
            .await;
            return Ok(());
        };
        let (dx, dy) = (d.x_nm - old.0, d.y_nm - old.1);
        self.reference = Some((d.x_nm, d.y_nm));
        for m in &mut self.moieties {
            m.goals.iter_mut().for_each(|g| *g = (g.0 + dx, g.1 + dy));
        }
        self.emit(Event::Info(format!("drift: reference moved by ({dx:+.3}, {dy:+.3}) nm; goals follow")))
            .await;
        Ok(())
    }

    pub(super) async fn instrument_failed(&mut self, e: InstrumentError) -> Outcome {
        let msg = if e.is_connection_lost() {
            format!("{e} — THE INSTRUMENT CANNOT BE MADE SAFE FROM HERE: check it now")
        } else {
            e.to_string()
        };
        self.emit(Event::Error(msg.clone())).await;
        Outcome::Failed(msg)
    }
}
