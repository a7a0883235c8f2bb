//! The engine's enums as command-line values: the engine knows nothing of clap, so their
//! `clap::ValueEnum` lives here, one line per value with the help `--help` shows.

use crate::config::agent_kind::AgentKind;
use crate::instrument::nanonis::dialect::{GrabOrder, SignalGen, TipRecLayout};
use crate::vision::Polarity;
use clap::ValueEnum;
use clap::builder::PossibleValue;

/// Implements `ValueEnum` for an enum: each variant with its name on the command line and help.
macro_rules! values {
    ($ty:ident { $($variant:ident => $name:literal, $help:literal;)+ }) => {
        impl ValueEnum for $ty {
            fn value_variants<'a>() -> &'a [Self] {
                &[$($ty::$variant),+]
            }
            fn to_possible_value(&self) -> Option<PossibleValue> {
                Some(match self {
                    $($ty::$variant => PossibleValue::new($name).help($help)),+
                })
            }
        }
    };
}

values!(AgentKind {
    Paper => "paper", "The paper's ε-greedy tabular Q-learning with virtual goals";
    Model => "model", "Ours: per-action effect statistics, the action with the least predicted distance to the goal";
});

values!(Polarity {
    Auto => "auto", "Decided per image from which tail of the height distribution is heavier";
    Bump => "bump", "Protrusions";
    Depression => "depression", "Depressions (e.g. an inverted Z channel)";
});

values!(SignalGen {
    Slots => "slots", "Up to R10862: slot indexes 0–23, Signals.InSlotsGet, no Util.VersionGet";
    Rt => "rt", "R11798 and later: real-time indexes 0–127, Signals.InSlotsGet refused, Util.VersionGet";
});

values!(TipRecLayout {
    RowsChannels => "rows-channels", "One row per channel";
    RowsSamples => "rows-samples", "One row per sample";
});

values!(GrabOrder {
    Acquisition => "acquisition", "First scanned first (bottom after a scan up)";
    TopFirst => "top-first", "Top row first whatever the direction";
});

#[cfg(test)]
mod tests {
    use super::*;

    /// Each value's name parses back to it, and the names are what the docs and tests type.
    #[test]
    fn every_value_round_trips_by_name() {
        fn round<T: ValueEnum + PartialEq + std::fmt::Debug>() -> Vec<String> {
            T::value_variants()
                .iter()
                .map(|v| {
                    let name = v.to_possible_value().unwrap().get_name().to_string();
                    assert_eq!(&T::from_str(&name, false).unwrap(), v, "{name}");
                    name
                })
                .collect()
        }
        assert_eq!(round::<AgentKind>(), ["paper", "model"]);
        for (k, name) in round::<AgentKind>().iter().enumerate() {
            assert_eq!(AgentKind::ALL[k].name(), name, "the CLI name is input.json's");
        }
        assert_eq!(round::<Polarity>(), ["auto", "bump", "depression"]);
        assert_eq!(round::<SignalGen>(), ["slots", "rt"]);
        assert_eq!(round::<TipRecLayout>(), ["rows-channels", "rows-samples"]);
        assert_eq!(round::<GrabOrder>(), ["acquisition", "top-first"]);
    }
}
