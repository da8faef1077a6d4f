//! slamboard's evaluator: reads trajectory files, associates them with ground truth, aligns
//! them and computes the metrics of the SPEC (section 3): ATE and RPE exactly as evo 1.38
//! computes them, and the SubT-MRS robustness metrics R_p / R_r.
//!
//! This crate is a pure library: it knows nothing of HTTP, databases or async runtimes. The
//! server and the `slamboard eval` command call [`evaluate`] and nothing else computes a score.
//!
//! Units: positions in metres (world frame of each file), stamps in seconds, angles in degrees
//! in reports and radians inside the code.

pub mod alignment;
pub mod association;
pub mod ate;
mod column;
pub mod compat;
pub mod error;
pub mod formats;
pub mod input;
pub mod params;
pub mod report;
pub mod robustness;
pub mod rpe;
pub mod so3;
pub mod stats;
pub mod trajectory;

#[cfg(test)]
mod proptests;

pub use alignment::{AlignMode, Alignment};
pub use compat::Mode as RobustnessMode;
pub use error::{EvalError, ParseError, ParseErrorKind};
pub use formats::{Format, Parsed};
pub use params::Params;
pub use report::{
    CompatInputs, Report, RobustnessReport, evaluate, evaluate_with, ground_truth_velocity_samples,
};
pub use trajectory::Trajectory;

/// The evaluator's version, recorded with every result it produces.
pub const EVALUATOR_VERSION: &str = env!("CARGO_PKG_VERSION");
