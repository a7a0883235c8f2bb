//! Tip changes of the simulated moiety's response (input.json `simulation.tip_changes`): after N
//! manipulations of a run, any of the response constants take new values, as a real tip that
//! picks up or loses an atom changes the response to every action at once.

use serde::{Deserialize, Serialize};

/// The most manipulations a change may wait for (a run of weeks at a second each).
pub const MAX_AFTER: u64 = 1_000_000_000;

/// New values for some of the lateral model's constants.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
pub struct LateralPatch {
    /// See [`crate::sim::model::LateralModelFile::v_move_at_z0_mV`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub v_move_at_z0_mV: Option<f64>,
    /// See [`crate::sim::model::LateralModelFile::v_move_slope_mV_per_nm`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub v_move_slope_mV_per_nm: Option<f64>,
    /// See [`crate::sim::model::LateralModelFile::v_move_width_mV`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub v_move_width_mV: Option<f64>,
    /// See [`crate::sim::model::LateralModelFile::z_pickup_nm`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z_pickup_nm: Option<f64>,
    /// See [`crate::sim::model::LateralModelFile::z_pickup_width_nm`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z_pickup_width_nm: Option<f64>,
    /// See [`crate::sim::model::LateralModelFile::release_sigma_nm`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub release_sigma_nm: Option<f64>,
    /// See [`crate::sim::model::LateralModelFile::drop_probability`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drop_probability: Option<f64>,
}

/// One change: after `after` manipulations the given constants take their new values (the
/// others keep theirs).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TipChange {
    /// Manipulations of the run before the change (the next one responds the new way).
    pub after: u64,
    /// New fixed points, nm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fixed_points_nm: Option<Vec<[f64; 2]>>,
    /// New σ_fix, nm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_fix_nm: Option<f64>,
    /// New displacement noise σ, nm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_noise_nm: Option<f64>,
    /// New μ of the rotation probability, nm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rot_mu_nm: Option<f64>,
    /// New σ_rot, nm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rot_sigma_nm: Option<f64>,
    /// New rotation step, degrees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rot_step_deg: Option<f64>,
    /// New lateral constants.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lateral: Option<LateralPatch>,
}

#[cfg(test)]
mod tests;
