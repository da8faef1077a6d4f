//! `slamboard._native`: the evaluator crate as a Python extension module (PyO3, abi3 for
//! CPython 3.9 and newer). The `slamboard` package (python/slamboard) wraps these functions;
//! every number comes from `slamboard_evaluator`, read and scored as `slamboard eval` does
//! ([`input::read`], [`input::score`]), so a report here is the CLI's report.
//!
//! Arrays come and go as N x 8 float64 rows `t tx ty tz qx qy qz qw` (TUM's column order).
//! A `t` column of NaN means no stamps (a KITTI trajectory without times, paired by index).

use std::path::{Path, PathBuf};
use std::str::FromStr;

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use slamboard_evaluator::input::{self, Input, Role, Source};
use slamboard_evaluator::{AlignMode, Format, Params, ParseError, RobustnessMode, formats};

pyo3::create_exception!(
    slamboard,
    TrajectoryError,
    PyValueError,
    "A trajectory that cannot be read: `file` names it and `line` is the 1-based line (the row of an array), or None."
);
pyo3::create_exception!(
    slamboard,
    EvaluationError,
    PyValueError,
    "A pair of trajectories that cannot be scored (too few matched poses, counts that differ without stamps, a degenerate alignment)."
);

/// A Python `TrajectoryError` carrying the file and line of `e`.
fn trajectory_error(py: Python<'_>, e: &ParseError) -> PyErr {
    let err = TrajectoryError::new_err(e.to_string());
    let value = err.value(py);
    if let Err(set) = value
        .setattr("file", e.file.as_str())
        .and_then(|()| value.setattr("line", e.line))
    {
        return set;
    }
    err
}

fn parsed_enum<T: FromStr>(what: &str, text: &str) -> PyResult<T>
where
    T::Err: std::fmt::Display,
{
    T::from_str(text).map_err(|e| PyValueError::new_err(format!("{what}: {e}")))
}

/// One side of a pair: a file, or rows in memory.
#[derive(Debug, FromPyObject)]
enum Side<'py> {
    Rows(PyReadonlyArray2<'py, f64>),
    Path(PathBuf),
}

/// The rows of an N x 8 C-contiguous float64 array, as `[f64; 8]` without a copy.
fn rows_of<'a>(array: &'a PyReadonlyArray2<'_, f64>, name: &str) -> PyResult<&'a [[f64; 8]]> {
    let shape = array.shape();
    if shape.len() != 2 || shape[1] != 8 {
        return Err(PyValueError::new_err(format!(
            "{name}: an array of trajectory rows has shape (N, 8) (t tx ty tz qx qy qz qw), got {shape:?}"
        )));
    }
    let flat = array.as_slice().map_err(|_| {
        PyValueError::new_err(format!(
            "{name}: the array must be C-contiguous (numpy.ascontiguousarray)"
        ))
    })?;
    Ok(bytemuck::cast_slice(flat))
}

/// What one side of a pair is read from, without the GIL.
#[derive(Debug)]
enum Plan<'a> {
    Rows(&'a str, &'a [[f64; 8]]),
    File(Source<'a>),
}

/// How `side` is read; `name` is the argument's name, for messages.
fn plan<'a>(
    side: &'a Side<'_>,
    name: &'static str,
    role: Role,
    format: Format,
    times: Option<&'a Path>,
) -> PyResult<Plan<'a>> {
    Ok(match side {
        Side::Rows(a) => {
            if times.is_some() {
                return Err(PyValueError::new_err(format!(
                    "{name}_times: a times file goes with a KITTI file, not an array (its t column holds the stamps)"
                )));
            }
            Plan::Rows(name, rows_of(a, name)?)
        }
        Side::Path(path) => Plan::File(Source {
            path,
            format,
            times,
            role,
        }),
    })
}

/// Reads both sides: files at once, as `slamboard eval` reads them, and arrays each on a
/// thread of its own (converting a 1,000,000-row array takes about 40 ms).
fn read_plans(plans: [Plan<'_>; 2], params: &Params) -> [Result<Input, ParseError>; 2] {
    let rows = |name: &str, rows: &[[f64; 8]]| {
        formats::parse_rows(name, rows, params.max_poses).map(Input::from)
    };
    let files: Vec<Source<'_>> = plans
        .iter()
        .filter_map(|p| match p {
            Plan::File(s) => Some(*s),
            Plan::Rows(..) => None,
        })
        .collect();
    std::thread::scope(|s| {
        let gt = match plans[0] {
            Plan::Rows(name, r) => Some(s.spawn(move || rows(name, r))),
            Plan::File(_) => None,
        };
        let est = match plans[1] {
            Plan::Rows(name, r) => Some(rows(name, r)),
            Plan::File(_) => None,
        };
        let mut read = input::read(&files, params).into_iter();
        let mut file = || {
            read.next()
                .unwrap_or_else(|| unreachable!("one result per file"))
        };
        let gt = match gt {
            Some(h) => h.join().unwrap_or_else(|_| {
                Err(ParseError {
                    file: "gt".to_owned(),
                    line: None,
                    kind: slamboard_evaluator::ParseErrorKind::Refused(
                        "the reader thread failed".to_owned(),
                    ),
                })
            }),
            None => file(),
        };
        let est = est.unwrap_or_else(file);
        [gt, est]
    })
}

/// `slamboard.read_trajectory`: a file as the server reads it, as N x 8 rows.
#[pyfunction]
#[pyo3(signature = (path, format = "auto", times = None, max_poses = Params::default().max_poses))]
fn read_trajectory<'py>(
    py: Python<'py>,
    path: PathBuf,
    format: &str,
    times: Option<PathBuf>,
    max_poses: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let format: Format = parsed_enum("format", format)?;
    let params = Params {
        max_poses,
        ..Params::default()
    };
    let source = Source {
        path: &path,
        format,
        times: times.as_deref(),
        role: Role::Estimate,
    };
    let rows = py.detach(|| {
        let read = input::read(&[source], &params).pop();
        read.unwrap_or_else(|| unreachable!("one result per file"))
            .map(|input| {
                let t = &input.parsed.trajectory;
                let stamps = t.stamps();
                let poses = t.poses();
                let mut rows = Vec::with_capacity(t.len() * 8);
                for i in 0..t.len() {
                    let p = poses.position(i);
                    let q = poses.unit_quaternion(i);
                    rows.extend_from_slice(&[
                        stamps.map_or(f64::NAN, |s| s[i]),
                        p.x,
                        p.y,
                        p.z,
                        q.i,
                        q.j,
                        q.k,
                        q.w,
                    ]);
                }
                rows
            })
    });
    let rows = rows.map_err(|e| trajectory_error(py, &e))?;
    let n = rows.len() / 8;
    Ok(PyArray1::from_vec(py, rows).reshape([n, 8])?.into_any())
}

/// `slamboard.evaluate`: the report of `slamboard eval --json`, as its JSON text.
#[pyfunction]
#[pyo3(signature = (
    gt, est, *, align = "se3", max_diff = Params::default().max_diff, dt = Params::default().dt,
    gap_max = Params::default().gap_max, robustness_mode = "spec",
    max_poses = Params::default().max_poses, gt_format = "auto", est_format = "auto",
    gt_times = None, est_times = None
))]
#[expect(
    clippy::too_many_arguments,
    reason = "the keyword arguments of SPEC 3.8, as Python takes them"
)]
fn evaluate(
    py: Python<'_>,
    gt: Side<'_>,
    est: Side<'_>,
    align: &str,
    max_diff: f64,
    dt: f64,
    gap_max: f64,
    robustness_mode: &str,
    max_poses: usize,
    gt_format: &str,
    est_format: &str,
    gt_times: Option<PathBuf>,
    est_times: Option<PathBuf>,
) -> PyResult<String> {
    let params = Params {
        align: parsed_enum::<AlignMode>("align", align)?,
        max_diff,
        dt,
        gap_max,
        max_poses,
        robustness_mode: parsed_enum::<RobustnessMode>("robustness_mode", robustness_mode)?,
    };
    params.validate().map_err(PyValueError::new_err)?;
    let formats = [
        parsed_enum::<Format>("gt_format", gt_format)?,
        parsed_enum::<Format>("est_format", est_format)?,
    ];
    let plans = [
        plan(
            &gt,
            "gt",
            Role::GroundTruth,
            formats[0],
            gt_times.as_deref(),
        )?,
        plan(
            &est,
            "est",
            Role::Estimate,
            formats[1],
            est_times.as_deref(),
        )?,
    ];
    let scored = py.detach(|| {
        let [gt, est] = read_plans(plans, &params);
        let (gt, est) = (gt.map_err(Err)?, est.map_err(Err)?);
        let report = input::score(gt, est, &params).map_err(|e| Ok(e.to_string()))?;
        serde_json::to_string(&report).map_err(|e| Ok(e.to_string()))
    });
    scored.map_err(|e: Result<String, ParseError>| match e {
        Err(parse) => trajectory_error(py, &parse),
        Ok(message) => EvaluationError::new_err(message),
    })
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("TrajectoryError", m.py().get_type::<TrajectoryError>())?;
    m.add("EvaluationError", m.py().get_type::<EvaluationError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("EVALUATOR_VERSION", slamboard_evaluator::EVALUATOR_VERSION)?;
    m.add_function(wrap_pyfunction!(read_trajectory, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    Ok(())
}
