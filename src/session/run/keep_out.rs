//! The spatial action mask of a build: on top of the ASM, the actions whose tip position
//! (vertical) or drag (lateral) would touch another moiety are left out for this step. Like an
//! action the safety envelope refuses, a masked action is never tried, so nothing is learnt
//! from it.

use super::{Instrument, Observer, Session};
use crate::config::input::Mode;
use crate::config::space::ActionSpace;
use crate::geom::Pose;
use crate::geom::frames::{drag_path, tip_position};
use crate::geom::keep_out::{KeepOut, drag_clear, pulse_clear};

impl<I: Instrument, O: Observer> Session<I, O> {
    /// The actions that would touch a neighbour of the moving block (a build's keep-out) with
    /// the block's agent frame `frame` and goal `goal`; empty outside a build.
    pub(super) fn touching(&mut self, frame: Pose, block: Pose, goal: (f64, f64), mode: Mode) -> Vec<usize> {
        let Some(others) = self.director.as_ref().map(|d| d.keep_out()) else {
            return Vec::new();
        };
        if others.is_empty() {
            return Vec::new();
        }
        let mo = &self.cfg.input.raw.moiety;
        let offset = mo.length_nm.max(mo.width_nm) * self.cfg.input.raw.lateral.offset_factor;
        let space = &self.agent_mut_for(mode).actions;
        let at = Spot { frame, block, goal, offset };
        masked(space, &at, mode, &others)
    }
}

/// Where a step acts: the agent frame, the block, its goal and the lateral drag's start offset.
pub struct Spot {
    /// The block's agent frame.
    pub frame: Pose,
    /// The block's pose.
    pub block: Pose,
    /// The goal, lab nm.
    pub goal: (f64, f64),
    /// A drag starts this far behind the block, nm.
    pub offset: f64,
}

/// The indices of the actions of `space` whose tip (vertical) or drag (lateral) touches one of
/// `others` at `at`. A tip position is checked once for every (v, z) pair it has.
pub fn masked(space: &ActionSpace, at: &Spot, mode: Mode, others: &[KeepOut]) -> Vec<usize> {
    let n_pos = space.n_pos();
    let b = (at.block.x, at.block.y);
    let touches: Vec<usize> = (0..n_pos)
        .filter(|&pos| {
            let a = space.action(pos);
            match mode {
                Mode::Vertical => !pulse_clear(tip_position(at.frame, a.x_nm, a.y_nm), b, others),
                Mode::Lateral => {
                    let (s, e) = drag_path(at.frame, at.goal, a.x_nm, a.y_nm, at.offset);
                    !drag_clear(s, e, others)
                }
            }
        })
        .collect();
    let pairs = space.len() / n_pos.max(1);
    (0..pairs).flat_map(|p| touches.iter().map(move |&pos| p * n_pos + pos)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::input::Input;

    fn space() -> ActionSpace {
        Input::paper().actions_for(Mode::Vertical).clone()
    }

    #[test]
    fn a_neighbour_masks_the_tip_positions_beside_it_for_every_pair() {
        let s = space();
        let block = Pose {
            x: 0.0,
            y: 0.0,
            theta_deg: 0.0,
        };
        let at = Spot {
            frame: block,
            block,
            goal: (-3.0, 0.0),
            offset: 1.875,
        };
        let n = [KeepOut {
            at: (2.0, 0.0),
            radius_nm: 1.25,
        }];
        let m = masked(&s, &at, Mode::Vertical, &n);
        assert!(!m.is_empty() && m.len().is_multiple_of(s.len() / s.n_pos()), "{} masked", m.len());
        for a in 0..s.len() {
            let act = s.action(a);
            let tip = (act.x_nm, act.y_nm);
            let touches = crate::geom::dist(tip, (2.0, 0.0)) < 1.25 || act.x_nm >= 1.0;
            assert_eq!(m.contains(&a), touches, "action {a} at {tip:?}");
        }
        assert!(masked(&s, &at, Mode::Vertical, &[]).is_empty());
    }

    #[test]
    fn a_neighbour_beside_the_drag_line_masks_the_drags_that_pass_it() {
        let s = space();
        let block = Pose {
            x: 0.0,
            y: 0.0,
            theta_deg: 30.0,
        };
        // Dragged from (0, 0) to the goal (3, 0); a neighbour 1 nm beside the middle of the way.
        let at = Spot {
            frame: block,
            block,
            goal: (3.0, 0.0),
            offset: 1.875,
        };
        let n = [KeepOut {
            at: (1.5, 1.0),
            radius_nm: 1.25,
        }];
        let m = masked(&s, &at, Mode::Lateral, &n);
        let straight = (0..s.n_pos()).find(|&p| s.action(p).x_nm == 0.0 && s.action(p).y_nm == 0.0).unwrap();
        assert!(m.contains(&straight), "the straight drag passes 1 nm off");
        assert!(m.len() < s.len(), "drags ending below the goal pass farther off");
    }
}
