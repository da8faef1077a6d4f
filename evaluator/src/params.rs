//! Metric parameters of a track (SPEC 3.8), with their defaults.

use serde::{Deserialize, Serialize};

use crate::alignment::AlignMode;
use crate::compat::Mode;

/// Parameters that change a score. Results record them next to the evaluator version.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Params {
    /// Alignment of the estimate to the ground truth before ATE and robustness.
    pub align: AlignMode,
    /// Largest stamp difference (seconds) for two poses to be associated.
    pub max_diff: f64,
    /// Grid step (seconds) of the robustness resampling.
    pub dt: f64,
    /// Largest gap (seconds) between two poses that resampling interpolates across.
    pub gap_max: f64,
    /// Most poses accepted in one file.
    pub max_poses: usize,
    /// SPEC 3.6 (`spec`) or one of the official scripts' modes (COMPAT.md). Parameters
    /// recorded before modes existed read as `spec`.
    #[serde(default)]
    pub robustness_mode: Mode,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            align: AlignMode::Se3,
            max_diff: 0.01,
            dt: 0.2,
            gap_max: 1.0,
            max_poses: 2_000_000,
            robustness_mode: Mode::Spec,
        }
    }
}

impl Params {
    /// Checks that the parameters can be used: `max_diff >= 0`, `dt > 0`, `gap_max >= 0`,
    /// all finite, `max_poses >= 3`.
    ///
    /// # Errors
    /// A message naming the offending parameter.
    pub fn validate(&self) -> Result<(), String> {
        let ok =
            |v: f64, positive: bool| v.is_finite() && if positive { v > 0.0 } else { v >= 0.0 };
        if !ok(self.max_diff, false) {
            return Err(format!(
                "max_diff must be a finite number >= 0, got {}",
                self.max_diff
            ));
        }
        if !ok(self.dt, true) {
            return Err(format!("dt must be a finite number > 0, got {}", self.dt));
        }
        if !ok(self.gap_max, false) {
            return Err(format!(
                "gap_max must be a finite number >= 0, got {}",
                self.gap_max
            ));
        }
        if self.max_poses < 3 {
            return Err(format!(
                "max_poses must be at least 3, got {}",
                self.max_poses
            ));
        }
        Ok(())
    }
}
