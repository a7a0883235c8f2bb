//! The tip changes: applied when due, in order, validated with the entry and key named.

use super::*;
use crate::sim::model::{SimulationFile, after, validate_changes as validate};

fn change(after: u64) -> TipChange {
    TipChange {
        after,
        sigma_noise_nm: Some(0.3),
        ..Default::default()
    }
}

#[test]
fn changes_apply_in_order_and_only_when_due() {
    let f = SimulationFile {
        tip_changes: vec![
            change(10),
            TipChange {
                after: 20,
                fixed_points_nm: Some(vec![[0.0, 0.0]]),
                lateral: Some(LateralPatch {
                    drop_probability: Some(0.5),
                    ..Default::default()
                }),
                ..Default::default()
            },
        ],
        ..Default::default()
    };
    assert_eq!(after(&f, 9).sigma_noise_nm, 0.17);
    assert_eq!(after(&f, 10).sigma_noise_nm, 0.3);
    assert_eq!(after(&f, 10).fixed_points_nm.len(), 4);
    let late = after(&f, 25);
    assert_eq!(
        (late.sigma_noise_nm, late.fixed_points_nm.clone(), late.lateral.drop_probability),
        (0.3, vec![[0.0, 0.0]], 0.5)
    );
    assert_eq!(late.sigma_fix_nm, 0.5, "untouched constants keep their values");
}

#[test]
fn the_model_takes_each_change_once_when_it_is_due() {
    let f = SimulationFile {
        tip_changes: vec![change(3)],
        ..Default::default()
    };
    let mut m = crate::sim::ResponseModel::new(f, false);
    assert!(!m.advance(2));
    assert_eq!(m.file.sigma_noise_nm, 0.17);
    assert!(m.advance(3), "due after 3 manipulations");
    assert_eq!(m.file.sigma_noise_nm, 0.3);
    assert!(!m.advance(4), "already in");
    assert_eq!(m.after(0).file.sigma_noise_nm, 0.3, "a model only moves forward");
}

#[test]
fn a_bad_list_names_the_entry_and_the_key() {
    let mut f = SimulationFile {
        tip_changes: vec![change(10), change(10)],
        ..Default::default()
    };
    let e = validate(&f).unwrap_err().to_string();
    assert!(e.contains("simulation.tip_changes[1].after = 10") && e.contains("11 …"), "{e}");
    f.tip_changes = vec![change(0)];
    assert!(validate(&f).unwrap_err().to_string().contains("tip_changes[0].after = 0"));
    f.tip_changes = vec![TipChange {
        after: 5,
        sigma_fix_nm: Some(-1.0),
        ..Default::default()
    }];
    let e = validate(&f).unwrap_err().to_string();
    assert!(e.contains("simulation.tip_changes[0].sigma_fix_nm = -1"), "{e}");
    f.tip_changes = vec![TipChange {
        after: 5,
        fixed_points_nm: Some(vec![]),
        ..Default::default()
    }];
    assert!(validate(&f).unwrap_err().to_string().contains("tip_changes[0].fixed_points_nm"));
    let json = r#"{"after": 3, "sigma_nois_nm": 0.2}"#;
    assert!(serde_json::from_str::<TipChange>(json).is_err(), "unknown keys are refused");
}
