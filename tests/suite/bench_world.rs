//! The bench's world and oracle: transitions agree with the poses, the oracle heads for the goal.

use mamstm::bench::oracle::Oracle;
use mamstm::bench::world::{Square, World, goal_vec};
use mamstm::config::input::Input;
use mamstm::geom::Pose;
use mamstm::sim::ResponseModel;
use mamstm::sim::rng::{Purpose, stream};
use rand::Rng;

#[test]
fn transition_predicts_the_goal_vector_seen_from_the_new_pose() {
    let input = Input::paper();
    let model = ResponseModel::new(input.raw.simulation.clone(), false);
    let world = World::new(&input, &model);
    let mut rng = stream(1, Purpose::Simulator);
    let goal = (10.0, 0.0);
    let mut pose = Pose {
        x: 0.0,
        y: 0.0,
        theta_deg: 30.0,
    };
    let (mut moved, mut turned) = (0, 0);
    for _ in 0..2000 {
        let a = rng.random_range(0..input.actions.len());
        let g = goal_vec(&pose, goal);
        let after = world.manipulate(pose, a, goal, &mut rng);
        let t = World::transition(&pose, &after, 0, a, g);
        let (px, py) = t.goal_vec_after();
        let (ex, ey) = goal_vec(&after, goal);
        assert!((px - ex).abs() < 1e-9 && (py - ey).abs() < 1e-9, "{t:?}");
        moved += (t.disp_nm != (0.0, 0.0)) as usize;
        turned += (t.rot_deg != 0.0) as usize;
        pose = after;
    }
    assert!(moved > 100 && turned > 100, "moved {moved}, turned {turned}");
}

#[test]
fn oracle_picks_actions_that_approach_the_goal() {
    let input = Input::paper();
    let model = ResponseModel::new(input.raw.simulation.clone(), false);
    let mut oracle = Oracle::new(&model, &input.actions, 128);
    let mut rng = stream(2, Purpose::Oracle);
    for (gx, gy) in [(3.0, 0.0), (0.0, -3.0), (-2.0, 2.0), (1.0, 1.0)] {
        let act = input.actions.action(oracle.choose((gx, gy), &mut rng));
        let (mx, my) = model.mean_shift(act.v_mv, act.z_nm, act.x_nm, act.y_nm);
        let d0 = f64::hypot(gx, gy);
        let d1 = f64::hypot(gx - mx, gy - my);
        assert!(d1 < d0 - 0.5, "g ({gx}, {gy}): {act:?} leaves {d1} of {d0}");
        assert!(model.p_move(act.x_nm, act.y_nm) > 0.5, "{act:?}");
    }
}

#[test]
fn square_visits_the_corners_and_ends_at_the_start() {
    let sq = Square::new(10.0, 0.3);
    assert_eq!(sq.goals[3], sq.start);
    assert!(sq.reached(&sq.start_pose(), sq.start));
    assert!(!sq.reached(&sq.start_pose(), sq.goals[0]));
}
