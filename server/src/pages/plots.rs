//! Figures as inline SVG, drawn on the server (no script, no chart library): the F1 versus
//! threshold curves of the SubT-MRS paper's Figure 5, and a top-down trajectory plot.

use std::fmt::Write;

use slamboard_evaluator::RobustnessMode;
use slamboard_evaluator::robustness::{THRESHOLDS, threshold};

const COLOURS: [&str; 8] = [
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2",
];
const W: f64 = 520.0;
const H: f64 = 300.0;
const LEFT: f64 = 48.0;
const RIGHT: f64 = 160.0;
const TOP: f64 = 20.0;
const BOTTOM: f64 = 40.0;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The legend text: the label up to its first " (", at most 20 characters.
fn short(label: &str) -> String {
    let head = label.split(" (").next().unwrap_or(label);
    let mut s: String = head.chars().take(20).collect();
    if head.chars().count() > 20 {
        s.push('…');
    }
    s
}

/// The x axis of a robustness mode's F1 curves: one value per grid point, and its label.
/// SPEC 3.6 draws F1 against the threshold itself (velocity error); the official modes
/// against their grid variable `s`, whose threshold is `e^(-10 s)` (a pose-pair error).
#[derive(Debug, Clone)]
pub struct CurveAxis {
    xs: Vec<f64>,
    label: String,
}

impl CurveAxis {
    /// The axis of `mode` for the translational (`rotational` false) or rotational curve.
    pub fn of(mode: RobustnessMode, rotational: bool) -> Self {
        match mode.grid() {
            None => Self {
                xs: (0..THRESHOLDS).map(threshold).collect(),
                label: format!("threshold ({})", if rotational { "rad/s" } else { "m/s" }),
            },
            Some(g) => Self {
                xs: g.s_values(),
                label: format!(
                    "s (threshold e^(-10 s) {}, {mode})",
                    if rotational { "rad" } else { "m" }
                ),
            },
        }
    }
}

/// The two F1 figures of a robustness mode (translation, rotation) for `(label, curve)`
/// series.
pub fn f1_figures(
    mode: RobustnessMode,
    pos: &[(String, Vec<f64>)],
    rot: &[(String, Vec<f64>)],
) -> (String, String) {
    let (what_t, what_r) = if mode.is_compat() {
        ("relative translation error", "relative rotation error")
    } else {
        ("linear velocity", "angular velocity")
    };
    (
        f1_figure(
            "f1-position",
            &format!("F1 of {what_t} against threshold"),
            &CurveAxis::of(mode, false),
            pos,
        ),
        f1_figure(
            "f1-rotation",
            &format!("F1 of {what_r} against threshold"),
            &CurveAxis::of(mode, true),
            rot,
        ),
    )
}

/// An F1-versus-threshold figure: one polyline per `(label, f1)` series (one value per point
/// of `axis`).
pub fn f1_figure(id: &str, title: &str, axis: &CurveAxis, series: &[(String, Vec<f64>)]) -> String {
    let (pw, ph) = (W - LEFT - RIGHT, H - TOP - BOTTOM);
    let xs = &axis.xs;
    let (t0, t1) = (
        xs.first().copied().unwrap_or(0.0),
        xs.last().copied().unwrap_or(1.0),
    );
    let span = if t1 > t0 { t1 - t0 } else { 1.0 };
    let x = |t: f64| LEFT + (t - t0) / span * pw;
    let y = |f: f64| TOP + (1.0 - f.clamp(0.0, 1.0)) * ph;
    let mut svg = String::new();
    let _ = write!(
        svg,
        r#"<svg id="{id}" class="figure" viewBox="0 0 {W} {H}" role="img" aria-labelledby="{id}-title" xmlns="http://www.w3.org/2000/svg"><title id="{id}-title">{}</title>"#,
        esc(title)
    );
    let _ = write!(
        svg,
        r##"<rect x="{LEFT}" y="{TOP}" width="{pw}" height="{ph}" fill="none" stroke="#999"/>"##
    );
    for k in 0..=4 {
        let f = f64::from(k) / 4.0;
        let _ = write!(
            svg,
            r##"<line x1="{LEFT}" x2="{}" y1="{y}" y2="{y}" stroke="#ddd"/><text x="{}" y="{}" font-size="11" text-anchor="end">{f:.2}</text>"##,
            LEFT + pw,
            LEFT - 6.0,
            y(f) + 4.0,
            y = y(f)
        );
    }
    // About five labelled ticks, on grid points.
    for &t in xs.iter().step_by(xs.len().div_ceil(5).max(1)) {
        let _ = write!(
            svg,
            r#"<text x="{:.1}" y="{}" font-size="11" text-anchor="middle">{t:.2}</text>"#,
            x(t),
            TOP + ph + 16.0
        );
    }
    let _ = write!(
        svg,
        r#"<text x="{}" y="{}" font-size="12" text-anchor="middle">{}</text>"#,
        LEFT + pw / 2.0,
        H - 6.0,
        esc(&axis.label)
    );
    let _ = write!(
        svg,
        r#"<text x="14" y="{}" font-size="12" text-anchor="middle" transform="rotate(-90 14 {})">F1</text>"#,
        TOP + ph / 2.0,
        TOP + ph / 2.0
    );
    for (i, (label, f1)) in series.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let points: Vec<String> = f1
            .iter()
            .enumerate()
            .filter_map(|(j, f)| Some(format!("{:.1},{:.1}", x(*xs.get(j)?), y(*f))))
            .collect();
        let _ = write!(
            svg,
            r#"<polyline class="curve" fill="none" stroke="{colour}" stroke-width="2" points="{}"><title>{}</title></polyline>"#,
            points.join(" "),
            esc(label)
        );
        let ly = TOP + 14.0 + 18.0 * i as f64;
        let lx = LEFT + pw + 12.0;
        let _ = write!(
            svg,
            r#"<line x1="{lx}" x2="{}" y1="{ly}" y2="{ly}" stroke="{colour}" stroke-width="3"/><text x="{}" y="{}" font-size="11">{}</text>"#,
            lx + 18.0,
            lx + 24.0,
            ly + 4.0,
            esc(&short(label))
        );
    }
    svg.push_str("</svg>");
    svg
}

/// A plot of the aligned estimate over the ground truth in the plane `axes` (horizontal,
/// vertical: the ground truth's two axes of largest extent), both thinned to at most 2,000
/// points, with the axes named.
pub fn trajectory_figure(
    id: &str,
    gt: &[(f64, f64)],
    est: &[(f64, f64)],
    axes: (&str, &str),
) -> String {
    let all = gt.iter().chain(est);
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y) in all {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    let span = (x1 - x0).max(y1 - y0).max(1e-9);
    let size = 360.0;
    let px = |x: f64| 10.0 + (x - x0) / span * size;
    let py = |y: f64| 10.0 + size - (y - y0) / span * size;
    let line = |pts: &[(f64, f64)]| -> String {
        let step = (pts.len() / 2000).max(1);
        pts.iter()
            .step_by(step)
            .map(|&(x, y)| format!("{:.1},{:.1}", px(x), py(y)))
            .collect::<Vec<_>>()
            .join(" ")
    };
    format!(
        r##"<svg id="{id}" class="figure" viewBox="0 0 400 440" role="img" aria-label="The {h}-{v} plane: ground truth in grey, aligned estimate in blue" xmlns="http://www.w3.org/2000/svg"><g transform="translate(20 0)"><polyline fill="none" stroke="#888" stroke-width="2" points="{}"/><polyline fill="none" stroke="#1f77b4" stroke-width="1.5" points="{}"/></g><text class="axis" x="200" y="392" font-size="12" text-anchor="middle">{h} (m) →</text><text class="axis" x="12" y="190" font-size="12" text-anchor="middle" transform="rotate(-90 12 190)">{v} (m) →</text><text x="20" y="420" font-size="12">grey: ground truth, blue: aligned estimate; {:.1} m across</text></svg>"##,
        line(gt),
        line(est),
        span,
        h = axes.0,
        v = axes.1,
    )
}

#[cfg(test)]
mod tests {
    use super::trajectory_figure;

    #[test]
    fn a_trajectory_figure_names_its_plane_and_axes() {
        let gt = [(0.0, 0.0), (10.0, 40.0)];
        let svg = trajectory_figure("t", &gt, &gt, ("x", "z"));
        assert!(svg.contains("x (m)") && svg.contains("z (m)"), "{svg}");
        assert!(svg.contains("The x-z plane"), "{svg}");
    }
}
