//! `plan.json`: the moieties, their goals and the lap settings a run started with.

use super::layout::{PLAN, RunDir};
use crate::session::plan::MoietyPlan;
use crate::session::setup::SessionConfig;
use serde::{Deserialize, Serialize};

/// One moiety of the plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanMoiety {
    /// Start position, lab nm.
    pub position_nm: (f64, f64),
    /// Goals, lab nm (one lap).
    pub goals: Vec<(f64, f64)>,
}

/// The stored plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Schema version.
    pub schema: u32,
    /// Moieties in order.
    pub moieties: Vec<PlanMoiety>,
    /// Goals repeat forever.
    pub cyclic: bool,
    /// Laps when not cyclic.
    pub laps: u32,
    /// Seed of the run.
    pub seed: u64,
    /// How the first moiety is found (a run before this field: at its plan).
    #[serde(default)]
    pub locate: crate::session::setup::Locate,
}

impl Plan {
    /// The plan of a session configuration.
    pub fn of(cfg: &SessionConfig) -> Self {
        Self {
            schema: 1,
            moieties: cfg
                .moieties
                .iter()
                .map(|m| PlanMoiety {
                    position_nm: m.position_nm,
                    goals: m.goals.clone(),
                })
                .collect(),
            cyclic: cfg.cyclic,
            laps: cfg.laps,
            seed: cfg.seed,
            locate: cfg.locate,
        }
    }

    /// The moiety plans for a session.
    pub fn moiety_plans(&self) -> Vec<MoietyPlan> {
        self.moieties
            .iter()
            .map(|m| MoietyPlan {
                position_nm: m.position_nm,
                goals: m.goals.clone(),
            })
            .collect()
    }
}

/// Writes plan.json atomically.
pub fn write(dir: &RunDir, p: &Plan) -> std::io::Result<()> {
    let json = serde_json::to_vec_pretty(p).map_err(std::io::Error::other)?;
    crate::util::atomic_write(&dir.file(PLAN), &json)
}

/// Reads plan.json.
pub fn read(dir: &RunDir) -> Result<Plan, String> {
    let p = dir.file(PLAN);
    let b = crate::util::read_member(&p, crate::util::MAX_TEXT_BYTES).map_err(|e| format!("{}: {e}", p.display()))?;
    serde_json::from_slice(&b).map_err(|e| format!("{}: {e}", p.display()))
}
