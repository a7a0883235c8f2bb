//! Instrument time per square (issue 26): the bench moves the simulated moiety without imaging
//! it, so at the first-phase and the last validation points it replays each run and images as a
//! session would. `fixed`: one frame per manipulation. `local`: the frames of
//! [`LocalSearch`] rendered by the simulator's renderer and read by the detector, around where
//! the agent's landings put the moiety; a full frame where they give up. Each scan, tip move,
//! pulse and drag is charged by `[instrument.sim.timing]` as the simulated instrument charges
//! it, except that a pulse counts its whole `t_max` (the bench draws no current trace).

use super::world::{Square, Step, World, goal_vec};
use crate::config::imaging::{ImagingSettings, Strategy};
use crate::config::input::{Input, Mode};
use crate::config::settings::SimSettings;
use crate::geom::Pose;
use crate::geom::dist;
use crate::geom::frames::{agent_frame, drag_path, motion, tip_position};
use crate::image::ScanFrame;
use crate::learn::Agent;
use crate::learn::landing::{CAPTURE_SHARE, Landings};
use crate::sim::render::{Noise, RenderMoiety, render};
use crate::sim::rng::{Purpose, stream};
use crate::vision::relocate::{LocalSearch, Next, look};
use crate::vision::{DetectParams, find_moiety};
use rand_chacha::ChaCha8Rng;

/// What the replay needs of the config: the imaging strategy, the timings, the image noise.
#[derive(Debug, Clone, PartialEq)]
pub struct Imager {
    imaging: ImagingSettings,
    sim: SimSettings,
    detect: DetectParams,
    moiety: (f64, f64, bool),
    pulse_s: f64,
    lateral_speed_nm_s: f64,
}

/// The instrument time of one point's squares, means per square over its runs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SquareTime {
    /// `fixed` or `local`.
    pub strategy: Strategy,
    /// Instrument time per square, s.
    pub instrument_s: f64,
    /// Of it imaging, s.
    pub imaging_s: f64,
    /// Scans per square.
    pub scans: f64,
    /// Manipulations per square (the point's mean).
    pub manipulations: f64,
}

/// One run's tally.
#[derive(Debug, Default, Clone, Copy)]
struct Tally {
    instrument_s: f64,
    imaging_s: f64,
    scans: usize,
    manipulations: usize,
}

impl Imager {
    /// From the input (moiety, pulse, drag speed) and the config's `[imaging]` and
    /// `[instrument.sim]`.
    pub fn new(input: &Input, imaging: &ImagingSettings, sim: &SimSettings) -> Self {
        let m = &input.raw.moiety;
        Self {
            imaging: imaging.clone(),
            sim: sim.clone(),
            detect: DetectParams::for_input(m),
            moiety: (m.length_nm, m.width_nm, m.isotropic),
            pulse_s: input.raw.vertical.t_max_s,
            lateral_speed_nm_s: input.raw.lateral.speed_nm_s,
        }
    }

    /// Replays the validation runs of a frozen agent (the same streams as
    /// [`super::protocol::validate`], so the same squares) and images after each manipulation.
    pub fn squares(&self, agent: &Agent, world: &World, square: &Square, runs: usize, cap: usize, seed: u64) -> SquareTime {
        let mut ties = Vec::new();
        let mut sum = Tally::default();
        for k in 0..runs {
            let mut rng = stream(seed, Purpose::Validation(k as u32));
            let mut noise_rng = stream(seed ^ (k as u64).rotate_left(32), Purpose::Imaging);
            let mut run = Run {
                imager: self,
                landings: agent.landings.clone(),
                frame_at: square.start,
                tally: Tally::default(),
            };
            world.run_square_observed(
                square,
                cap,
                &mut rng,
                |g, rng| agent.act_frozen(agent.state_of(g.0, g.1), g, rng, &mut ties),
                |step| run.after(world, agent, step, &mut noise_rng),
            );
            sum = sum.plus(run.tally);
        }
        let per = |v: f64| v / runs.max(1) as f64;
        SquareTime {
            strategy: self.imaging.strategy,
            instrument_s: per(sum.instrument_s),
            imaging_s: per(sum.imaging_s),
            scans: per(sum.scans as f64),
            manipulations: per(sum.manipulations as f64),
        }
    }

    /// The time of a scan of `frame` after the frame moved from `from`, s.
    fn scan_s(&self, from: (f64, f64), frame: &ScanFrame) -> f64 {
        let t = &self.sim.timing;
        let lines = frame.pixels.1 as f64 * t.line_s(frame.size_nm.0, frame.pixels.0, self.sim.line_time_s);
        dist(from, frame.centre_nm) / t.move_speed_nm_s + t.frame_settle_s + lines
    }
}

impl Tally {
    fn plus(self, o: Tally) -> Tally {
        Tally {
            instrument_s: self.instrument_s + o.instrument_s,
            imaging_s: self.imaging_s + o.imaging_s,
            scans: self.scans + o.scans,
            manipulations: self.manipulations + o.manipulations,
        }
    }
}

/// One replayed run: its landings (kept as a session keeps them), where the frame is, the tally.
struct Run<'a> {
    imager: &'a Imager,
    landings: Landings,
    frame_at: (f64, f64),
    tally: Tally,
}

impl Run<'_> {
    /// Charges one manipulation and the imaging after it.
    fn after(&mut self, world: &World, agent: &Agent, s: Step, rng: &mut ChaCha8Rng) {
        let im = self.imager;
        let t = &im.sim.timing;
        let iso = im.moiety.2;
        let frame = agent_frame(s.before, iso);
        let g = goal_vec(&s.before, s.goal);
        let act = agent.actions.action(s.action);
        let operation = match world.mode {
            Mode::Vertical => {
                let tip = tip_position(frame, act.x_nm, act.y_nm);
                dist(self.frame_at, tip) / t.move_speed_nm_s + 2.0 * t.feedback_settle_s + im.pulse_s
            }
            Mode::Lateral => {
                let (start, end) = drag_path(s.before, s.goal, act.x_nm, act.y_nm, world.offset_nm);
                dist(self.frame_at, start) / t.move_speed_nm_s + 2.0 * t.feedback_settle_s + dist(start, end) / im.lateral_speed_nm_s
            }
        };
        let was = (s.before.x, s.before.y);
        let imaging = match im.imaging.strategy {
            Strategy::Fixed => self.scan(ScanFrame::square(was, im.imaging.frame_nm, im.imaging.pixels)),
            Strategy::Local => {
                let half = crate::vision::relocate::acceptance_nm(im.imaging.local_frame_nm / 2.0, &im.detect.expected);
                let d = self.landings.predict(&act, g, frame.theta_deg, half * CAPTURE_SHARE);
                self.local((was.0 + d.0, was.1 + d.1), was, s.after, rng)
            }
        };
        let (disp, _) = motion(s.before, s.after, iso);
        self.landings.record(&act, g, disp);
        self.tally.instrument_s += operation + imaging;
        self.tally.imaging_s += imaging;
        self.tally.manipulations += 1;
    }

    /// One scan; its time.
    fn scan(&mut self, frame: ScanFrame) -> f64 {
        let s = self.imager.scan_s(self.frame_at, &frame);
        self.frame_at = frame.centre_nm;
        self.tally.scans += 1;
        s
    }

    /// The local frames around `expected` for a moiety now at `at`: rendered, detected, charged;
    /// a full frame where they give up.
    fn local(&mut self, expected: (f64, f64), was: (f64, f64), at: Pose, rng: &mut ChaCha8Rng) -> f64 {
        let im = self.imager;
        let (length_nm, width_nm, isotropic) = im.moiety;
        let moiety = [RenderMoiety {
            pose: at,
            length_nm,
            width_nm,
            isotropic,
        }];
        let noise = Noise {
            white_pm: im.sim.noise_pm,
            line_pm: im.sim.line_noise_pm,
            tilt_pm_per_nm: im.sim.tilt_pm_per_nm,
        };
        let mut search = LocalSearch::new(expected, was, &im.imaging);
        let mut ask = search.first();
        let mut s = 0.0;
        loop {
            let frame = ScanFrame::square(ask.centre_nm, ask.side_nm, ask.pixels);
            s += self.scan(frame);
            let img = render(&frame, &moiety, &[], &noise, rng);
            let d = find_moiety(&img, ask.centre_nm, ask.side_nm * 0.45, isotropic, &im.detect);
            match search.next(look(&frame, d, &im.detect.expected, im.imaging.min_confidence)) {
                Next::Scan(next) => ask = next,
                Next::Found(_) => return s,
                Next::Full(c) => return s + self.scan(ScanFrame::square(c, im.imaging.frame_nm, im.imaging.pixels)),
            }
        }
    }
}
