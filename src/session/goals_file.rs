//! A goals file (`mamstm run --goals FILE`): the moieties with their goals and the reference
//! adsorbate, read into plans; and the demonstration square used without one.

use super::plan::{MoietyPlan, ReferencePlan};
use crate::config::{ConfigError, parse_toml, read_file};
use serde::Deserialize;

/// One moiety of a goals file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GoalsMoiety {
    position_nm: [f64; 2],
    goals_nm: Vec<[f64; 2]>,
}

/// A goals file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GoalsFile {
    #[serde(default)]
    goals_nm: Vec<[f64; 2]>,
    #[serde(default)]
    moiety: Vec<GoalsMoiety>,
    /// A fixed adsorbate the goals are anchored to (drift correction).
    reference_nm: Option<[f64; 2]>,
    /// Re-detect the reference every this many manipulations.
    reference_every: Option<u32>,
}

/// The paper's demonstration trajectory: a 10 nm square from the origin, back to the start.
pub fn square_goals() -> Vec<(f64, f64)> {
    vec![(10.0, 0.0), (10.0, 10.0), (0.0, 10.0), (0.0, 0.0)]
}

/// What a goals file asks for.
#[derive(Debug, Clone, PartialEq)]
pub struct Goals {
    /// The moieties with their goals.
    pub moieties: Vec<MoietyPlan>,
    /// The adsorbate the goals are anchored to.
    pub reference: Option<ReferencePlan>,
    /// The first moiety's position is assumed (plain `goals_nm`, no `position_nm`).
    pub assumed_start: bool,
}

/// Reads a goals file into moiety plans (default start at the origin) and an optional reference.
pub fn load_goals(path: &std::path::Path) -> Result<Goals, ConfigError> {
    let f: GoalsFile = parse_toml(&read_file(path)?).map_err(|e| e.in_file(path))?;
    let to = |v: &[[f64; 2]]| v.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>();
    let mut plans: Vec<MoietyPlan> = f
        .moiety
        .iter()
        .map(|m| MoietyPlan {
            position_nm: (m.position_nm[0], m.position_nm[1]),
            goals: to(&m.goals_nm),
        })
        .collect();
    if !f.goals_nm.is_empty() {
        plans.insert(
            0,
            MoietyPlan {
                position_nm: (0.0, 0.0),
                goals: to(&f.goals_nm),
            },
        );
    }
    if plans.is_empty() || plans.iter().any(|p| p.goals.is_empty()) {
        return Err(ConfigError::message("goals_nm", "at least one goal [x, y] for each moiety").in_file(path));
    }
    let every = f.reference_every.unwrap_or(10);
    if every == 0 {
        return Err(ConfigError::field("reference_every", 0, ">= 1").in_file(path));
    }
    let reference = f.reference_nm.map(|p| ReferencePlan {
        position_nm: (p[0], p[1]),
        every,
    });
    Ok(Goals {
        moieties: plans,
        reference,
        assumed_start: !f.goals_nm.is_empty(),
    })
}
