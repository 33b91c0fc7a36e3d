//! The `[learning_curve]` config table: the demonstration counts `evaluate
//! learning-curve` learns ours and the behaviour-cloning baseline from.

use serde::{Deserialize, Serialize};
use unbolt_run::{ParamError, ensure};
use unbolt_schemas::params;

/// How long each point of the curve trains.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CurveTraining {
    /// `train.epochs` and `imitate.epochs` at every point: a smaller set takes fewer
    /// optimisation steps, as it would with the configured recipe.
    #[default]
    Configured,
    /// A point of fewer demonstrations than the run's own (`simulate.episodes`) trains for
    /// proportionally more epochs (rounded up), so it takes at least as many steps as the
    /// run's own count.
    EqualSteps,
}

unbolt_schemas::vocabulary!(CurveTraining {
    Configured => "configured": "the configured epochs at every point",
    EqualSteps => "equal-steps": "epochs scaled up below the run's own count, for as many optimisation steps",
});

params! {
    /// The `[learning_curve]` config table.
    #[derive(Debug, Clone, PartialEq)]
    pub struct LearningCurveParams in "learning_curve" {
        /// Demonstration counts, one point of the curve each, in increasing order. A point records
        /// the first N demonstrations of `simulate.seed` (episode i comes from the seed and i
        /// alone, so each point's demonstrations hold the smaller points'), learns ours and the
        /// clone from them with the configured training, and runs the static and dynamic
        /// experiments on `evaluate.seed`.
        pub demonstrations: Vec<u64> = vec![25, 50, 100, 200, 400, 600, 1200],
        /// How long each point trains (configured | equal-steps). Changing it runs the points
        /// again, in the same directories.
        pub training: CurveTraining = CurveTraining::Configured,
    }
}

impl CurveTraining {
    /// The epochs a point of `demonstrations` trains for, where the run's own count of
    /// `own` trains for `epochs`.
    pub fn epochs(self, epochs: u32, demonstrations: u64, own: u64) -> u32 {
        match self {
            Self::EqualSteps if demonstrations < own => {
                let scaled = (u64::from(epochs) * own).div_ceil(demonstrations.max(1));
                u32::try_from(scaled).unwrap_or(u32::MAX)
            }
            _ => epochs,
        }
    }
}

impl LearningCurveParams {
    /// Validates the counts before any work; the error names the config key.
    pub fn check(&self) -> Result<(), ParamError> {
        self.check_declared()?;
        let d = &self.demonstrations;
        ensure(
            !d.is_empty() && d[0] >= 1 && d.windows(2).all(|w| w[0] < w[1]),
            "learning_curve.demonstrations",
            || format!("needs counts >= 1 in increasing order, got {d:?}"),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_steps_scale_the_epochs_below_the_runs_own_count_only() {
        let t = CurveTraining::EqualSteps;
        assert_eq!(t.epochs(10, 200, 600), 30);
        assert_eq!(t.epochs(10, 400, 600), 15);
        assert_eq!(t.epochs(20, 25, 600), 480);
        assert_eq!(t.epochs(10, 700, 600), 10);
        assert_eq!(t.epochs(10, 1200, 600), 10);
        assert_eq!(CurveTraining::Configured.epochs(10, 25, 600), 10);
    }

    #[test]
    fn the_counts_must_rise_from_one() {
        LearningCurveParams::default().check().unwrap();
        for bad in [vec![], vec![0, 10], vec![50, 25], vec![25, 25]] {
            let p = LearningCurveParams {
                demonstrations: bad.clone(),
                ..LearningCurveParams::default()
            };
            let e = p.check().unwrap_err();
            assert_eq!(e.key, "learning_curve.demonstrations", "{bad:?}");
        }
    }
}
