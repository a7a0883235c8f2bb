//! The input.json key reference, generated from the code's own definitions. `mamstm check
//! --explain` prints it and docs/input.md is this text (a test keeps them equal).

use super::input::InputFile;

/// One documented key.
#[derive(Debug, Clone, Copy)]
pub struct KeyDoc {
    /// Dotted key path.
    pub key: &'static str,
    /// Unit, or `-`.
    pub unit: &'static str,
    /// Allowed values.
    pub range: &'static str,
    /// What it means.
    pub meaning: &'static str,
    /// Paper section or "ours".
    pub source: &'static str,
}

macro_rules! k {
    ($key:expr, $unit:expr, $range:expr, $meaning:expr, $src:expr) => {
        KeyDoc {
            key: $key,
            unit: $unit,
            range: $range,
            meaning: $meaning,
            source: $src,
        }
    };
}

/// Every key of input.json.
pub const KEYS: &[KeyDoc] = &[
    k!(
        "state_space.d_min_nm",
        "nm",
        ">= 0, on the grid",
        "smallest distance moiety → goal",
        "1.1.1"
    ),
    k!(
        "state_space.d_max_nm",
        "nm",
        "> d_min, d_min + k·d_step",
        "largest distance; farther goals fall in the last bin",
        "1.1.1"
    ),
    k!(
        "state_space.d_step_nm",
        "nm",
        "> 0",
        "distance bin width (binning: nearest grid point)",
        "1.1.1"
    ),
    k!("state_space.phi_min_deg", "deg", "any", "start of the angle range (included)", "1.1.1"),
    k!(
        "state_space.phi_max_deg",
        "deg",
        "phi_min + 360/n",
        "end of the angle range (excluded; periodic)",
        "1.1.1"
    ),
    k!("state_space.phi_step_deg", "deg", "> 0, divides the span", "angle bin width", "1.1.1"),
    k!("action_space.v_min_mV", "mV", "< v_max", "lowest bias", "1.1.2"),
    k!("action_space.v_max_mV", "mV", "v_min + k·v_step", "highest bias", "1.1.2"),
    k!("action_space.v_step_mV", "mV", "> 0", "bias step", "1.1.2"),
    k!("action_space.z_min_nm", "nm", ">= 0", "smallest approach from imaging height", "1.1.2"),
    k!("action_space.z_max_nm", "nm", "z_min + k·z_step", "largest approach", "1.1.2"),
    k!("action_space.z_step_nm", "nm", "> 0", "approach step", "1.1.2"),
    k!(
        "action_space.x_min_nm",
        "nm",
        "< x_max",
        "tip x in the moiety frame (vertical) / drag end x relative to the goal (lateral)",
        "1.1.2"
    ),
    k!("action_space.x_max_nm", "nm", "x_min + k·x_step", "largest tip x", "1.1.2"),
    k!("action_space.x_step_nm", "nm", "> 0", "tip x step", "1.1.2"),
    k!("action_space.y_min_nm", "nm", "< y_max", "tip y, same frame as x", "1.1.2"),
    k!("action_space.y_max_nm", "nm", "y_min + k·y_step", "largest tip y", "1.1.2"),
    k!("action_space.y_step_nm", "nm", "> 0", "tip y step", "1.1.2"),
    k!(
        "mask",
        "-",
        "list of [v_mV, z_nm] on the grid, \"all\", a mask.json path, or {vertical, lateral}",
        "allowed (v, z) pairs, for both modes or one per mode; default: our 35-pair benchmark assumption",
        "1.4"
    ),
    k!(
        "mask.vertical",
        "-",
        "as `mask` (not another per-mode mask)",
        "the mask of vertical manipulation",
        "1.4"
    ),
    k!(
        "mask.lateral",
        "-",
        "as `mask`, or \"builtin:sim-lateral\"",
        "the mask of lateral manipulation: measure it (`mamstm mask`, `A`); builtin:sim-lateral is the one measured on the simulator",
        "1.4"
    ),
    k!("q_learning.epsilon", "-", "0 … 1", "exploration probability ε (eq. 2)", "1.2"),
    k!(
        "q_learning.alpha",
        "-",
        "(0, 1]",
        "learning rate α (eq. 1): how fast old estimates are overwritten",
        "1.2"
    ),
    k!("q_learning.gamma", "-", "[0, 1)", "discount γ (eq. 1): weight of future reward", "1.2"),
    k!(
        "q_learning.virtual_goals",
        "-",
        "true/false",
        "replay each manipulation against every goal",
        "1.3"
    ),
    k!(
        "q_learning.q_init",
        "-",
        "-1000 … 1000",
        "value every Q(s, a) starts from (the paper: 0; docs/bench.md measures others)",
        "ours"
    ),
    k!("q_learning.seed", "-", "0 … 2^64−1", "seed of every random draw", "ours"),
    k!(
        "agent",
        "-",
        "\"paper\" | \"model\"",
        "learning agent: the paper's Q-learning, or per-action effect statistics choosing the least predicted distance (docs/agents.md); `--agent` overrides",
        "ours"
    ),
    k!("goal.radius_nm", "nm", "0.01 … 10", "a goal is reached closer than this", "2.2"),
    k!("mode", "-", "\"vertical\" | \"lateral\"", "manipulation mode", "1.1.2"),
    k!("vertical.t_max_s", "s", "(0, 10]", "pulse duration", "1.1.2"),
    k!(
        "vertical.i_max_pA",
        "pA",
        "> 0, <= config [safety] i_max_pA",
        "the pulse stops early above this current",
        "1.1.2"
    ),
    k!(
        "lateral.speed_nm_s",
        "nm/s",
        "> 0, <= config [safety] max_drag_speed_nm_s",
        "drag speed",
        "1.1.2"
    ),
    k!(
        "lateral.offset_factor",
        "-",
        "0 … 10",
        "drag starts max(l, w) × this behind the centre",
        "1.1.2"
    ),
    k!(
        "moiety.length_nm",
        "nm",
        "0.1 … 20",
        "apparent length along the orientation; the detector's expected size (docs/detection.md)",
        "1.1.2"
    ),
    k!(
        "moiety.width_nm",
        "nm",
        "0.1 … 20",
        "apparent width across it (an adatom's diameter)",
        "1.1.2"
    ),
    k!(
        "moiety.keep_out_nm",
        "nm",
        "0 … 10 (absent: max(l, w) / 2 + 0.5)",
        "in a build no tip action (pulse position, drag segment) comes closer to this species (docs/build.md)",
        "ours"
    ),
    k!(
        "moiety.isotropic",
        "-",
        "true/false",
        "no readable orientation (adatom): lab frame; detection never orients, always splits touching neighbours",
        "ours"
    ),
    k!(
        "reward.k_move",
        "-",
        "(0, 1000]",
        "vertical: R_move = tanh(k_move · Δd / a_max)",
        "1.1.3, ours"
    ),
    k!(
        "reward.c_prec",
        "-",
        "(0, 1000]",
        "R_prec = max(0, 1 − d_{t+1} / (c_prec · a_max))",
        "1.1.3, ours"
    ),
    k!(
        "reward.lateral_penalty",
        "-",
        "0 … 10",
        "lateral: − penalty · d_{t+1} / a_max",
        "1.1.3, ours"
    ),
    k!(
        "simulation.sigma_fix_nm",
        "nm",
        "> 0",
        "width of the translation probability around the fixed points",
        "2.1"
    ),
    k!(
        "simulation.fixed_points_nm",
        "nm",
        "non-empty list of [x, y]",
        "tip positions (moiety frame) where a pulse always moves it",
        "2.1"
    ),
    k!("simulation.sigma_noise_nm", "nm", ">= 0", "σ of the random displacement N(0, σ)", "2.1"),
    k!("simulation.rot_mu_nm", "nm", "finite", "μ of the rotation probability in z", "2.1"),
    k!("simulation.rot_sigma_nm", "nm", "> 0", "σ_rot of the rotation probability in z", "2.1"),
    k!("simulation.rot_step_deg", "deg", "−180 … 180", "rotation step when it rotates", "2.1"),
    k!(
        "simulation.lateral.v_move_at_z0_mV",
        "mV",
        "finite",
        "lateral: bias needed to move at zero approach",
        "ours"
    ),
    k!(
        "simulation.lateral.v_move_slope_mV_per_nm",
        "mV/nm",
        "finite",
        "lateral: bias needed falls by this per nm approach",
        "ours"
    ),
    k!(
        "simulation.lateral.v_move_width_mV",
        "mV",
        "> 0",
        "lateral: width of the move/stay transition",
        "ours"
    ),
    k!(
        "simulation.lateral.z_pickup_nm",
        "nm",
        "finite",
        "lateral: approach beyond which it is picked up",
        "ours"
    ),
    k!(
        "simulation.lateral.z_pickup_width_nm",
        "nm",
        "> 0",
        "lateral: width of the pick-up transition",
        "ours"
    ),
    k!(
        "simulation.lateral.release_sigma_nm",
        "nm",
        ">= 0",
        "lateral: scatter of the release point",
        "ours"
    ),
    k!(
        "simulation.lateral.drop_probability",
        "-",
        "0 … 1",
        "lateral: chance a following moiety is dropped part-way",
        "ours"
    ),
    k!(
        "simulation.tip_changes",
        "-",
        "list of { \"after\": N, … }, after 1 … 10⁹ and increasing",
        "tip changes: after N manipulations of the run any of fixed_points_nm, sigma_fix_nm, sigma_noise_nm, rot_mu_nm, rot_sigma_nm, rot_step_deg and lateral.* take the values given, checked like the keys above (an error names simulation.tip_changes[k].key); bench --protocol tip-change trains until the first (docs/environments/tip-change.json, tip-turned.json)",
        "ours (issue 24)"
    ),
];

/// The default value of a key as JSON text, from `InputFile::default()`.
pub fn default_of(key: &str) -> String {
    let mut v = serde_json::to_value(InputFile::default()).expect("defaults serialise");
    for part in key.split('.') {
        v = v.get(part).cloned().unwrap_or(serde_json::Value::Null);
    }
    match &v {
        serde_json::Value::Array(a) if a.len() > 4 => format!("[{} entries]", a.len()),
        other => other.to_string(),
    }
}

/// The whole reference as a Markdown table.
pub fn markdown() -> String {
    let mut s = String::from(
        "# input.json keys\n\nGenerated by `mamstm check --explain` from the code's own definitions; a test keeps this file equal to it.\nSections refer to Ramsauer, Cartus, Hofmann, Comput. Phys. Commun. 2024; \"ours\" marks our own definitions.\n\n| key | unit | default | allowed | meaning | paper |\n|---|---|---|---|---|---|\n",
    );
    for k in KEYS {
        s += &format!(
            "| `{}` | {} | `{}` | {} | {} | {} |\n",
            k.key,
            k.unit,
            default_of(k.key),
            k.range.replace('|', "\\|"),
            k.meaning.replace('|', "\\|"),
            k.source
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every leaf key of the default file is documented, and every documented key exists.
    #[test]
    fn table_covers_every_key() {
        fn leaves(prefix: &str, v: &serde_json::Value, out: &mut Vec<String>) {
            match v {
                serde_json::Value::Object(m) => {
                    for (k, v) in m {
                        let p = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                        leaves(&p, v, out);
                    }
                }
                _ => out.push(prefix.to_string()),
            }
        }
        let mut keys = Vec::new();
        leaves("", &serde_json::to_value(InputFile::default()).unwrap(), &mut keys);
        let documented: Vec<&str> = KEYS.iter().map(|k| k.key).collect();
        for k in &keys {
            assert!(documented.contains(&k.as_str()), "undocumented key {k}");
        }
        for k in documented.iter().filter(|k| !k.starts_with("mask.") && **k != "moiety.keep_out_nm") {
            // mask.vertical / mask.lateral are the per-mode form, absent from the default file;
            // moiety.keep_out_nm is absent until given (its default is derived from the size).
            assert!(keys.iter().any(|x| x == k), "documented key {k} does not exist");
        }
    }
}
