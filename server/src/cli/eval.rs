//! `slamboard eval`: one estimate against one ground truth, printed as a table or as the
//! report JSON of SPEC 4. Both files are read at once, as the server reads them
//! ([`input::read`]).

use std::path::PathBuf;
use std::process::ExitCode;

use slamboard_evaluator::input::{self, Role, Source};
use slamboard_evaluator::{AlignMode, Format, Params, Report, RobustnessMode, RobustnessReport};

/// Options of `slamboard eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// Ground-truth trajectory file.
    #[arg(long)]
    pub gt: PathBuf,
    /// Estimated trajectory file.
    #[arg(long)]
    pub est: PathBuf,
    /// Format of the ground truth.
    #[arg(long, default_value = "auto")]
    pub gt_format: Format,
    /// Format of the estimate.
    #[arg(long, default_value = "auto")]
    pub est_format: Format,
    /// KITTI times.txt for the ground truth (one stamp a line).
    #[arg(long)]
    pub gt_times: Option<PathBuf>,
    /// Alignment: se3, sim3 or none.
    #[arg(long, default_value = "se3")]
    pub align: AlignMode,
    /// Largest stamp difference for association, seconds.
    #[arg(long, default_value_t = 0.01)]
    pub max_diff: f64,
    /// Robustness grid step, seconds.
    #[arg(long, default_value_t = 0.2)]
    pub dt: f64,
    /// Largest gap bridged by robustness resampling, seconds.
    #[arg(long, default_value_t = 1.0)]
    pub gap_max: f64,
    /// Robustness: spec (SPEC 3.6) or the official Robustness_Metric scripts' numbers
    /// (rm-head, rm-dec2024, rm-superloc; COMPAT.md).
    #[arg(long, default_value = "spec")]
    pub robustness_mode: RobustnessMode,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs the command: exit 0 with the report, 2 for a bad file (message on stderr), 1 when
/// the pair cannot be scored.
pub fn run(args: &EvalArgs) -> ExitCode {
    let params = Params {
        align: args.align,
        max_diff: args.max_diff,
        dt: args.dt,
        gap_max: args.gap_max,
        robustness_mode: args.robustness_mode,
        ..Params::default()
    };
    if let Err(e) = params.validate() {
        eprintln!("slamboard eval: {e}");
        return ExitCode::from(2);
    }
    let started = std::time::Instant::now();
    let timing = std::env::var_os("SLAMBOARD_EVAL_TIMING").is_some();
    let sources = [
        Source {
            path: &args.gt,
            format: args.gt_format,
            times: args.gt_times.as_deref(),
            role: Role::GroundTruth,
        },
        Source {
            path: &args.est,
            format: args.est_format,
            times: None,
            role: Role::Estimate,
        },
    ];
    let mut read = input::read(&sources, &params).into_iter();
    let (Some(gt), Some(est)) = (read.next(), read.next()) else {
        unreachable!("one result per file");
    };
    let (gt, est) = match (gt, est) {
        (Ok(gt), Ok(est)) => (gt, est),
        (Err(e), _) | (_, Err(e)) => {
            eprintln!("{e}");
            return ExitCode::from(2);
        }
    };
    let parsed = started.elapsed();
    let result = input::score(gt, est, &params);
    if timing {
        eprintln!(
            "eval.parse_ms={} eval.score_ms={}",
            parsed.as_millis(),
            (started.elapsed() - parsed).as_millis()
        );
    }
    match result {
        Ok(report) => {
            if args.json {
                match serde_json::to_string(&report) {
                    Ok(s) => println!("{s}"),
                    Err(e) => {
                        eprintln!("slamboard eval: cannot write JSON: {e}");
                        return ExitCode::from(1);
                    }
                }
            } else {
                print!("{}", table(&report));
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{}: {e}", args.est.display());
            ExitCode::from(1)
        }
    }
}

fn table(r: &Report) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "matched poses: {}   alignment: {} (scale {:.6})",
        r.matched, r.alignment.mode, r.alignment.scale
    );
    let _ = writeln!(
        out,
        "{:<14}{:>12}{:>12}{:>12}{:>12}{:>12}{:>12}",
        "", "rmse", "mean", "median", "std", "min", "max"
    );
    for (name, s) in [
        ("ATE (m)", &r.ate),
        ("ATE rot (deg)", &r.ate_rot_deg),
        ("RPE (m)", &r.rpe_trans),
        ("RPE rot (deg)", &r.rpe_rot_deg),
    ] {
        let _ = writeln!(
            out,
            "{name:<14}{:>12.6}{:>12.6}{:>12.6}{:>12.6}{:>12.6}{:>12.6}",
            s.rmse, s.mean, s.median, s.std, s.min, s.max
        );
    }
    match &r.robustness {
        Some(RobustnessReport::Spec(rb)) => {
            let _ = writeln!(
                out,
                "R_p {:.4}   R_r {:.4}   coverage {:.4} ({} of {} velocity samples)",
                rb.r_p, rb.r_r, rb.coverage, rb.est_samples, rb.gt_samples
            );
        }
        Some(RobustnessReport::Compat(rb)) => {
            let _ = writeln!(
                out,
                "R_p {}   R_r {}   of at most {:.4} in mode {} ({} GT rows, {} matched, {} errors)",
                rb.r_p, rb.r_r, rb.max_score, rb.mode, rb.n_gt, rb.matched, rb.n
            );
        }
        None => {
            let _ = writeln!(out, "R_p / R_r: not computed");
        }
    }
    for w in &r.warnings {
        let _ = writeln!(out, "warning: {w}");
    }
    out
}
