//! The simulated rig of a mask measurement: one moiety where the shuttle between the two fixed
//! points starts.

use super::MaskPlan;
use crate::config::input::Input;
use crate::config::settings::Settings;
use crate::geom::{Pose, wrap_deg};
use crate::instrument::safety::Guarded;
use crate::instrument::sim::{SimHandle, SimInstrument, SimMoiety};
use crate::sim::model::ResponseModel;
use std::time::Duration;

/// A simulated instrument with one moiety placed so that the shuttle is centred on the origin,
/// its orientation fixed by the seed; the plan looks for it there.
pub fn simulated(input: &Input, settings: &Settings, plan: &mut MaskPlan, seed: u64) -> (Guarded<SimInstrument>, SimHandle) {
    let m = &input.raw.moiety;
    let theta_deg = if m.isotropic { plan.axis_deg } else { wrap_deg(37.0 * seed as f64) };
    let u = super::geometry::unit(theta_deg);
    let half = plan.d_lat_nm / 2.0;
    let pose = Pose {
        x: -half * u.0,
        y: -half * u.1,
        theta_deg,
    };
    let moiety = SimMoiety {
        pose,
        length_nm: m.length_nm,
        width_nm: m.width_nm,
        isotropic: m.isotropic,
        on_surface: true,
        species: 0,
    };
    let model = ResponseModel::new(input.raw.simulation.clone(), m.isotropic);
    let sim = SimInstrument::new(settings.instrument.sim.clone(), model, vec![moiety], seed);
    let handle = sim.handle();
    // Pointed at roughly, as a user would: the first scan finds the exact position.
    plan.start_nm = Some((pose.x + 0.3, pose.y - 0.2));
    let timeout = Duration::from_millis(settings.instrument.timeout_ms);
    (Guarded::new(sim, settings.safety.clone(), timeout), handle)
}
