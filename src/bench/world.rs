//! The benchmark's world: one moiety on the surface, the square of goals, one manipulation
//! (a pulse in vertical mode, a drag in lateral mode, input.json `mode`).

use crate::config::input::{Input, Mode};
use crate::config::space::ActionSpace;
use crate::geom::Pose;
use crate::geom::frames::{drag_path, motion};
use crate::learn::Transition;
use crate::sim::ResponseModel;
use rand::Rng;

/// One manipulation of a square: the moiety before and after, the action, the goal.
#[derive(Debug, Clone, Copy)]
pub struct Step {
    /// Before.
    pub before: Pose,
    /// After.
    pub after: Pose,
    /// The action.
    pub action: usize,
    /// The goal, lab frame, nm.
    pub goal: (f64, f64),
}

/// The paper's course: start at a corner, then the other three corners and back (section 3.1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Square {
    /// Start corner, lab nm.
    pub start: (f64, f64),
    /// Goals in the order they are visited; the last is the start.
    pub goals: [(f64, f64); 4],
    /// A goal is reached when the moiety is closer than this, nm.
    pub radius_nm: f64,
}

impl Square {
    /// The square of side `side_nm` from (0, 0): (s, 0), (s, s), (0, s), (0, 0).
    pub fn new(side_nm: f64, radius_nm: f64) -> Self {
        let s = side_nm;
        Self {
            start: (0.0, 0.0),
            goals: [(s, 0.0), (s, s), (0.0, s), (0.0, 0.0)],
            radius_nm,
        }
    }

    /// The moiety at the start corner, orientation 0.
    pub fn start_pose(&self) -> Pose {
        Pose {
            x: self.start.0,
            y: self.start.1,
            theta_deg: 0.0,
        }
    }

    /// Whether `pose` lies within the goal radius of `goal`.
    pub fn reached(&self, pose: &Pose, goal: (f64, f64)) -> bool {
        (goal.0 - pose.x).hypot(goal.1 - pose.y) < self.radius_nm
    }
}

/// The goal vector seen from the moiety, in its frame (θ stays 0 for an isotropic moiety).
pub fn goal_vec(pose: &Pose, goal: (f64, f64)) -> (f64, f64) {
    pose.to_frame((goal.0 - pose.x, goal.1 - pose.y))
}

/// The simulator and the action space: what one manipulation does.
#[derive(Debug, Clone)]
pub struct World<'a> {
    /// The moiety's response.
    pub model: &'a ResponseModel,
    /// The actions of the mode (vertical: tip position in the moiety frame; lateral: drag end
    /// relative to the goal), bias, approach.
    pub actions: &'a ActionSpace,
    /// Pulses or drags.
    pub mode: Mode,
    /// Lateral: the drag starts this far behind the moiety, nm (as in the session).
    pub offset_nm: f64,
}

impl<'a> World<'a> {
    /// The world of input.json's mode: its actions and its drag offset.
    pub fn new(input: &'a Input, model: &'a ResponseModel) -> Self {
        let mo = &input.raw.moiety;
        Self {
            model,
            actions: input.actions_for(input.raw.mode),
            mode: input.raw.mode,
            offset_nm: mo.length_nm.max(mo.width_nm) * input.raw.lateral.offset_factor,
        }
    }

    /// Applies action `a` to the moiety in `pose` aiming at `goal`: the new pose. A drag that
    /// picks the moiety up leaves it where it was (the simulator puts a lost moiety back).
    pub fn manipulate(&self, pose: Pose, a: usize, goal: (f64, f64), rng: &mut impl Rng) -> Pose {
        let act = self.actions.action(a);
        match self.mode {
            Mode::Vertical => self.model.pulse(pose, act.v_mv, act.z_nm, act.x_nm, act.y_nm, rng),
            Mode::Lateral => {
                let (_, end) = drag_path(pose, goal, act.x_nm, act.y_nm, self.offset_nm);
                self.model.drag(pose, act.v_mv, act.z_nm, end, rng).0
            }
        }
    }

    /// The transition from `before` to `after` for state `s`, action `a` and goal vector `g`.
    pub fn transition(before: &Pose, after: &Pose, state: usize, action: usize, g: (f64, f64)) -> Transition {
        let (disp_nm, rot_deg) = motion(*before, *after, false);
        Transition {
            state,
            action,
            goal_vec_nm: g,
            disp_nm,
            rot_deg,
        }
    }

    /// Runs the square once from the start with `policy(g, rng) -> action`: the manipulations
    /// needed, or `cap` when it is not done after `cap` manipulations.
    pub fn run_square<R: Rng>(&self, square: &Square, cap: usize, rng: &mut R, policy: impl FnMut((f64, f64), &mut R) -> usize) -> usize {
        self.run_square_observed(square, cap, rng, policy, |_| {})
    }

    /// [`World::run_square`], telling `observe` of every manipulation (the same draws: `observe`
    /// gets none of `rng`).
    pub fn run_square_observed<R: Rng>(
        &self,
        square: &Square,
        cap: usize,
        rng: &mut R,
        mut policy: impl FnMut((f64, f64), &mut R) -> usize,
        mut observe: impl FnMut(Step),
    ) -> usize {
        let mut pose = square.start_pose();
        let mut n = 0;
        for &goal in &square.goals {
            while !square.reached(&pose, goal) {
                if n >= cap {
                    return cap;
                }
                let action = policy(goal_vec(&pose, goal), rng);
                let after = self.manipulate(pose, action, goal, rng);
                observe(Step {
                    before: pose,
                    after,
                    action,
                    goal,
                });
                pose = after;
                n += 1;
            }
        }
        n
    }
}
