//! Figures as inline SVG, drawn on the server (no script, no chart library): the F1 versus
//! threshold curves of the SubT-MRS paper's Figure 5, and a top-down trajectory plot.

use std::fmt::Write;

use slamboard_evaluator::RobustnessMode;
use slamboard_evaluator::robustness::{THRESHOLDS, threshold};

const COLOURS: [&str; 8] = [
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2",
];
/// Dash patterns, one per series with its colour, so that curves differ without colour too.
const DASHES: [&str; 8] = [
    "", "8 4", "2 3", "10 3 2 3", "5 5", "1 2", "12 2", "4 2 1 2",
];
/// Text size in view-box units: 11 CSS px or more at the figure's minimum width (style.css).
const FONT: f64 = 13.0;
const W: f64 = 520.0;
const H: f64 = 300.0;
const LEFT: f64 = 48.0;
const RIGHT: f64 = 170.0;
const TOP: f64 = 20.0;
const BOTTOM: f64 = 40.0;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Series `i`'s dash pattern as an attribute (none for the first, a solid line).
fn dash(i: usize) -> String {
    match DASHES[i % DASHES.len()] {
        "" => String::new(),
        d => format!(r#" stroke-dasharray="{d}""#),
    }
}

/// Five horizontal grid lines from `lo` to `hi` with their values (`decimals` of them) left of
/// the plot, which starts at `left` and is `pw` wide; `y` places a value.
fn value_grid(
    svg: &mut String,
    (left, pw): (f64, f64),
    (lo, hi): (f64, f64),
    decimals: usize,
    y: impl Fn(f64) -> f64,
) {
    for k in 0..=4 {
        let v = lo + (hi - lo) * f64::from(k) / 4.0;
        let _ = write!(
            svg,
            r##"<line x1="{left}" x2="{}" y1="{yy:.1}" y2="{yy:.1}" stroke="#eee"/><text x="{}" y="{:.1}" font-size="{FONT}" text-anchor="end">{v:.decimals$}</text>"##,
            left + pw,
            left - 6.0,
            y(v) + 4.0,
            yy = y(v)
        );
    }
}

/// The marker shapes, one per series (with its colour and dash pattern).
const MARKERS: [&str; 6] = ["circle", "square", "triangle", "diamond", "cross", "plus"];

/// Series `i`'s marker centred at `(x, y)`.
fn marker(i: usize, x: f64, y: f64, colour: &str) -> String {
    let r = 3.5;
    match MARKERS[i % MARKERS.len()] {
        "circle" => format!(r#"<circle cx="{x:.1}" cy="{y:.1}" r="{r}" fill="{colour}"/>"#),
        "square" => format!(
            r#"<rect x="{:.1}" y="{:.1}" width="{}" height="{}" fill="{colour}"/>"#,
            x - r,
            y - r,
            2.0 * r,
            2.0 * r
        ),
        "triangle" => format!(
            r#"<path d="M{x:.1} {:.1}L{:.1} {:.1}L{:.1} {:.1}Z" fill="{colour}"/>"#,
            y - r - 0.5,
            x + r,
            y + r,
            x - r,
            y + r
        ),
        "diamond" => format!(
            r#"<path d="M{x:.1} {:.1}L{:.1} {y:.1}L{x:.1} {:.1}L{:.1} {y:.1}Z" fill="{colour}"/>"#,
            y - r - 0.5,
            x + r + 0.5,
            y + r + 0.5,
            x - r - 0.5
        ),
        "cross" => format!(
            r#"<path d="M{:.1} {:.1}L{:.1} {:.1}M{:.1} {:.1}L{:.1} {:.1}" stroke="{colour}" stroke-width="2"/>"#,
            x - r,
            y - r,
            x + r,
            y + r,
            x - r,
            y + r,
            x + r,
            y - r
        ),
        _ => format!(
            r#"<path d="M{:.1} {y:.1}L{:.1} {y:.1}M{x:.1} {:.1}L{x:.1} {:.1}" stroke="{colour}" stroke-width="2"/>"#,
            x - r - 0.5,
            x + r + 0.5,
            y - r - 0.5,
            y + r + 0.5
        ),
    }
}

/// The legend text: the label up to its first " (", at most 18 characters.
fn short(label: &str) -> String {
    let head = label.split(" (").next().unwrap_or(label);
    let mut s: String = head.chars().take(18).collect();
    if head.chars().count() > 18 {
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
    f1_figures_as(mode, pos, rot, "")
}

/// [`f1_figures`] with `suffix` after the figures' ids (`f1-position{suffix}`), for pages with
/// several pairs.
pub fn f1_figures_as(
    mode: RobustnessMode,
    pos: &[(String, Vec<f64>)],
    rot: &[(String, Vec<f64>)],
    suffix: &str,
) -> (String, String) {
    let (what_t, what_r) = if mode.is_compat() {
        ("relative translation error", "relative rotation error")
    } else {
        ("linear velocity", "angular velocity")
    };
    (
        f1_figure(
            &format!("f1-position{suffix}"),
            &format!("F1 of {what_t} against threshold"),
            &CurveAxis::of(mode, false),
            pos,
        ),
        f1_figure(
            &format!("f1-rotation{suffix}"),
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
        r#"<svg id="{id}" class="figure f1" viewBox="0 0 {W} {H}" role="img" aria-labelledby="{id}-title" xmlns="http://www.w3.org/2000/svg"><title id="{id}-title">{}</title>"#,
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
            r##"<line x1="{LEFT}" x2="{}" y1="{y}" y2="{y}" stroke="#ddd"/><text x="{}" y="{}" font-size="{FONT}" text-anchor="end">{f:.2}</text>"##,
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
            r#"<text x="{:.1}" y="{}" font-size="{FONT}" text-anchor="middle">{t:.2}</text>"#,
            x(t),
            TOP + ph + 16.0
        );
    }
    let _ = write!(
        svg,
        r#"<text x="{}" y="{}" font-size="{FONT}" text-anchor="middle">{}</text>"#,
        LEFT + pw / 2.0,
        H - 6.0,
        esc(&axis.label)
    );
    // The axis's name above its ticks, beside the frame's top-left corner (drawn along the
    // axis, it crossed the "0.50" tick).
    let _ = write!(
        svg,
        r#"<text x="{LEFT}" y="{}" font-size="{FONT}">F1</text>"#,
        TOP - 6.0
    );
    for (i, (label, f1)) in series.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let dash = dash(i);
        let pts: Vec<(f64, f64)> = f1
            .iter()
            .enumerate()
            .filter_map(|(j, f)| Some((x(*xs.get(j)?), y(*f))))
            .collect();
        let points: Vec<String> = pts.iter().map(|(a, b)| format!("{a:.1},{b:.1}")).collect();
        let _ = write!(
            svg,
            r#"<g class="series" data-marker="{}"><polyline class="curve" fill="none" stroke="{colour}" stroke-width="2"{dash} points="{}"><title>{}</title></polyline>"#,
            MARKERS[i % MARKERS.len()],
            points.join(" "),
            esc(label)
        );
        // A marker on about ten points of the curve (every point of SPEC 3.6's ten).
        for &(a, b) in pts.iter().step_by(pts.len().div_ceil(10).max(1)) {
            svg.push_str(&marker(i, a, b, colour));
        }
        let ly = TOP + 14.0 + 20.0 * i as f64;
        let lx = LEFT + pw + 10.0;
        let _ = write!(
            svg,
            r#"<line x1="{lx}" x2="{}" y1="{ly}" y2="{ly}" stroke="{colour}" stroke-width="3"{dash}/>{}<text x="{}" y="{}" font-size="{FONT}">{}</text></g>"#,
            lx + 22.0,
            marker(i, lx + 11.0, ly, colour),
            lx + 28.0,
            ly + 4.5,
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
    overlay_figure(id, gt, &[(String::new(), est.to_vec())], axes)
}

/// [`trajectory_figure`] with several aligned estimates over one ground truth: one line per
/// `(label, points)`, each with its colour and dash pattern, named in a legend below the plot
/// (one series: "blue: aligned estimate").
pub fn overlay_figure(
    id: &str,
    gt: &[(f64, f64)],
    series: &[(String, Vec<(f64, f64)>)],
    axes: (&str, &str),
) -> String {
    let all = gt.iter().chain(series.iter().flat_map(|s| &s.1));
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
        // Every step-th point, the step rounded up: at most 2,000 (rounded down, 3,999
        // points kept 3,999).
        let step = pts.len().div_ceil(2000).max(1);
        pts.iter()
            .step_by(step)
            .map(|&(x, y)| format!("{:.1},{:.1}", px(x), py(y)))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let (h, v) = axes;
    let one = series.len() == 1;
    let height = 440.0 + if one { 0.0 } else { 20.0 * series.len() as f64 };
    let mut svg = format!(
        r##"<svg id="{id}" class="figure" viewBox="0 0 400 {height}" role="img" aria-label="The {h}-{v} plane: ground truth in grey, {}" xmlns="http://www.w3.org/2000/svg"><g transform="translate(20 0)"><polyline fill="none" stroke="#888" stroke-width="2" points="{}"/>"##,
        if one {
            "aligned estimate in blue".to_owned()
        } else {
            format!("{} aligned estimates", series.len())
        },
        line(gt),
    );
    for (i, (_, pts)) in series.iter().enumerate() {
        let dash = dash(i);
        let _ = write!(
            svg,
            r#"<polyline fill="none" stroke="{}" stroke-width="1.5"{dash} points="{}"/>"#,
            COLOURS[i % COLOURS.len()],
            line(pts)
        );
    }
    let _ = write!(
        svg,
        r#"</g><text class="axis" x="200" y="392" font-size="12" text-anchor="middle">{h} (m) →</text><text class="axis" x="12" y="190" font-size="12" text-anchor="middle" transform="rotate(-90 12 190)">{v} (m) →</text>"#
    );
    if one {
        let _ = write!(
            svg,
            r#"<text x="20" y="420" font-size="12">grey: ground truth, blue: aligned estimate; {span:.1} m across</text>"#
        );
    } else {
        let _ = write!(
            svg,
            r#"<text x="20" y="420" font-size="12">grey: ground truth; {span:.1} m across</text>"#
        );
        for (i, (label, _)) in series.iter().enumerate() {
            let y = 440.0 + 20.0 * i as f64;
            let dash = dash(i);
            let _ = write!(
                svg,
                r#"<line x1="20" x2="44" y1="{}" y2="{}" stroke="{}" stroke-width="3"{dash}/><text x="50" y="{y}" font-size="12">{}</text>"#,
                y - 4.0,
                y - 4.0,
                COLOURS[i % COLOURS.len()],
                esc(&label.chars().take(48).collect::<String>())
            );
        }
    }
    svg.push_str("</svg>");
    svg
}

/// A metric over time: a marker per point and a step line (a value holds until the next
/// point and, at the end, until `until`), through the points' own values or, with
/// `best_so_far`, through the best value so far (`lower_is_better` says which is best).
/// Points are `(milliseconds, value, complete)` in any order; an incomplete entry's marker is
/// hollow. Drawn in a 400-unit view box with 13-unit text, readable down to a phone's width
/// without scrolling.
pub fn progress_figure(
    id: &str,
    title: &str,
    y_label: &str,
    lower_is_better: bool,
    points: &[(i64, f64, bool)],
    best_so_far: bool,
    until: i64,
) -> String {
    let (w, h, left, right, top, bottom) = (400.0, 250.0, 60.0, 14.0, 28.0, 46.0);
    let (pw, ph) = (w - left - right, h - top - bottom);
    let mut pts: Vec<(i64, f64, bool)> =
        points.iter().copied().filter(|p| p.1.is_finite()).collect();
    pts.sort_by_key(|p| p.0);
    let t0 = pts.first().map_or(until, |p| p.0);
    // At least an hour across, so that points of one moment still spread from the edge.
    let t1 = until
        .max(pts.last().map_or(until, |p| p.0))
        .max(t0 + 3_600_000);
    let (mut lo, mut hi) = pts
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.1), hi.max(p.1))
        });
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    let pad = if hi > lo {
        (hi - lo) * 0.08
    } else {
        (lo.abs() * 0.1).max(0.05)
    };
    let (lo, hi) = (
        (lo - pad).max(if lo >= 0.0 { 0.0 } else { f64::MIN }),
        hi + pad,
    );
    let x = |t: i64| left + (t - t0) as f64 / (t1 - t0) as f64 * pw;
    let y = |v: f64| top + (1.0 - (v - lo) / (hi - lo)) * ph;
    let mut svg = format!(
        r##"<svg id="{id}" class="figure progress" viewBox="0 0 {w} {h}" role="img" aria-labelledby="{id}-title" xmlns="http://www.w3.org/2000/svg"><title id="{id}-title">{}</title><rect x="{left}" y="{top}" width="{pw}" height="{ph}" fill="none" stroke="#999"/><text x="{left}" y="{}" font-size="{FONT}">{}</text>"##,
        esc(title),
        top - 9.0,
        esc(y_label)
    );
    value_grid(&mut svg, (left, pw), (lo, hi), 3, y);
    // Three dates: the start, the middle and the end (with the time of day under two days).
    let short_span = t1 - t0 < 2 * 86_400_000;
    let day = |t: i64| {
        chrono::DateTime::from_timestamp_millis(t).map_or_else(String::new, |d| {
            if short_span {
                d.format("%m-%d %H:%M").to_string()
            } else {
                d.format("%Y-%m-%d").to_string()
            }
        })
    };
    for (t, anchor) in [(t0, "start"), ((t0 + t1) / 2, "middle"), (t1, "end")] {
        let _ = write!(
            svg,
            r#"<text x="{:.1}" y="{}" font-size="{FONT}" text-anchor="{anchor}">{}</text>"#,
            x(t),
            top + ph + 17.0,
            day(t)
        );
    }
    let _ = write!(
        svg,
        r#"<text x="{}" y="{}" font-size="{FONT}" text-anchor="middle">submitted (UTC)</text>"#,
        left + pw / 2.0,
        h - 6.0
    );
    let better = |a: f64, b: f64| if lower_is_better { a < b } else { a > b };
    let mut path = String::new();
    let mut held: Option<f64> = None;
    for &(t, v, _) in &pts {
        let next = match held {
            Some(b) if best_so_far && !better(v, b) => b,
            _ => v,
        };
        if held.is_none() {
            let _ = write!(path, "M{:.1} {:.1}", x(t), y(next));
        } else {
            let _ = write!(path, "H{:.1}V{:.1}", x(t), y(next));
        }
        held = Some(next);
    }
    if held.is_some() {
        let _ = write!(path, "H{:.1}", x(t1));
        let _ = write!(
            svg,
            r##"<path class="step" d="{path}" fill="none" stroke="#d62728" stroke-width="2"/>"##
        );
    }
    for &(t, v, complete) in &pts {
        if complete {
            svg.push_str(&marker(0, x(t), y(v), COLOURS[0]));
        } else {
            let _ = write!(
                svg,
                r##"<circle class="incomplete" cx="{:.1}" cy="{:.1}" r="3.5" fill="#fff" stroke="{}" stroke-width="2"/>"##,
                x(t),
                y(v),
                COLOURS[0]
            );
        }
    }
    svg.push_str("</svg>");
    svg
}

/// The translation error of each pose pair against time (`(t, metres)`, `t` in seconds or,
/// with `indexed`, the pose index), thinned to at most 1,000 columns that keep each column's
/// largest error (so that spikes stay visible), with the ATE RMSE as a dashed line.
pub fn error_figure(id: &str, errors: &[(f64, f64)], rmse: f64, indexed: bool) -> String {
    let (w, h, left, right, top, bottom) = (520.0, 240.0, 56.0, 12.0, 16.0, 40.0);
    let (pw, ph) = (w - left - right, h - top - bottom);
    let t0 = errors.first().map_or(0.0, |e| e.0);
    let t1 = errors.last().map_or(1.0, |e| e.0);
    let span = if t1 > t0 { t1 - t0 } else { 1.0 };
    let top_err = errors.iter().map(|e| e.1).fold(rmse, f64::max).max(1e-9);
    let x = |t: f64| left + (t - t0) / span * pw;
    let y = |e: f64| top + (1.0 - e / top_err) * ph;
    let columns = 1000usize;
    let mut thinned: Vec<(f64, f64)> = Vec::new();
    let per = errors.len().div_ceil(columns).max(1);
    for chunk in errors.chunks(per) {
        if let Some(&(t, e)) = chunk.iter().max_by(|a, b| a.1.total_cmp(&b.1)) {
            thinned.push((t, e));
        }
    }
    let points: Vec<String> = thinned
        .iter()
        .map(|&(t, e)| format!("{:.1},{:.1}", x(t), y(e)))
        .collect();
    let mut svg = format!(
        r##"<svg id="{id}" class="figure errors" viewBox="0 0 {w} {h}" role="img" aria-label="Translation error of each matched pose against time; ATE RMSE {rmse:.3} m" xmlns="http://www.w3.org/2000/svg"><rect x="{left}" y="{top}" width="{pw}" height="{ph}" fill="none" stroke="#999"/>"##
    );
    value_grid(&mut svg, (left, pw), (0.0, top_err), 3, y);
    for k in 0..=4 {
        let t = t0 + span * f64::from(k) / 4.0;
        let _ = write!(
            svg,
            r#"<text x="{:.1}" y="{}" font-size="{FONT}" text-anchor="middle">{t:.0}</text>"#,
            x(t),
            top + ph + 16.0
        );
    }
    let _ = write!(
        svg,
        r##"<polyline class="error-curve" fill="none" stroke="#1f77b4" stroke-width="1.5" points="{}"/><line class="rmse" x1="{left}" x2="{}" y1="{r:.1}" y2="{r:.1}" stroke="#d62728" stroke-dasharray="6 4"/><text x="{}" y="{:.1}" font-size="{FONT}" text-anchor="end" fill="#a40e26">RMSE {rmse:.3} m</text><text x="{}" y="{}" font-size="{FONT}" text-anchor="middle">{}</text><text x="14" y="{}" font-size="{FONT}" text-anchor="middle" transform="rotate(-90 14 {})">error (m)</text></svg>"##,
        points.join(" "),
        left + pw,
        left + pw - 4.0,
        y(rmse) - 4.0,
        left + pw / 2.0,
        h - 6.0,
        if indexed {
            "pose index"
        } else {
            "time since the first ground-truth pose (s)"
        },
        top + ph / 2.0,
        top + ph / 2.0,
        r = y(rmse),
    );
    svg
}

/// A bar per day of `days` (`(YYYY-MM-DD, count)`, oldest first), for the statistics page:
/// whole-number gridlines, the first, middle and last dates under the axis. Drawn in a
/// 400-unit view box with 13-unit text, readable down to a phone's width.
pub fn day_bars(id: &str, title: &str, days: &[(String, i64)]) -> String {
    let (w, h, left, right, top, bottom) = (400.0, 220.0, 44.0, 10.0, 26.0, 36.0);
    let (pw, ph) = (w - left - right, h - top - bottom);
    let max = days.iter().map(|d| d.1).max().unwrap_or(0).max(4);
    // Gridlines at whole numbers: a quarter of the rounded-up maximum each.
    let step = (max + 3) / 4;
    let hi = (step * 4) as f64;
    let y = |v: f64| top + (1.0 - v / hi) * ph;
    let mut svg = format!(
        r##"<svg id="{id}" class="figure bars" viewBox="0 0 {w} {h}" role="img" aria-labelledby="{id}-title" xmlns="http://www.w3.org/2000/svg"><title id="{id}-title">{}</title><text x="{left}" y="{}" font-size="{FONT}">{}</text>"##,
        esc(title),
        top - 9.0,
        esc(title)
    );
    // Whole-number gridlines: the top is four times a whole step.
    value_grid(&mut svg, (left, pw), (0.0, hi), 0, y);
    let n = days.len().max(1) as f64;
    let slot = pw / n;
    for (i, (_, count)) in days.iter().enumerate() {
        let x = left + i as f64 * slot + slot * 0.15;
        let top_y = y(*count as f64);
        let _ = write!(
            svg,
            r##"<rect x="{x:.1}" y="{top_y:.1}" width="{:.1}" height="{:.1}" fill="#3366aa"/>"##,
            slot * 0.7,
            (top + ph - top_y).max(0.0)
        );
    }
    let _ = write!(
        svg,
        r##"<line x1="{left}" x2="{}" y1="{base:.1}" y2="{base:.1}" stroke="#999"/>"##,
        left + pw,
        base = top + ph
    );
    let label = |i: usize| days.get(i).map_or("", |d| d.0.get(5..).unwrap_or(&d.0));
    if !days.is_empty() {
        for (i, anchor) in [
            (0, "start"),
            (days.len() / 2, "middle"),
            (days.len() - 1, "end"),
        ] {
            let x = left + (i as f64 + 0.5) * slot;
            let x = match anchor {
                "start" => left,
                "end" => left + pw,
                _ => x,
            };
            let _ = write!(
                svg,
                r##"<text x="{x:.1}" y="{:.1}" font-size="{FONT}" text-anchor="{anchor}">{}</text>"##,
                top + ph + 18.0,
                esc(label(i))
            );
        }
    }
    svg.push_str("</svg>");
    svg
}

#[cfg(test)]
mod tests {
    use super::{f1_figure, trajectory_figure};
    use slamboard_evaluator::RobustnessMode;

    #[test]
    fn a_trajectory_figure_keeps_at_most_2000_points_of_each_line() {
        for n in [10u32, 2000, 2001, 3999, 4000, 100_001] {
            let pts: Vec<(f64, f64)> = (0..n).map(|i| (f64::from(i), f64::from(i % 7))).collect();
            let svg = trajectory_figure("t", &pts, &pts, ("x", "y"));
            for line in svg.split("points=\"").skip(1) {
                let kept = line.split('"').next().expect("points").split(' ').count();
                assert!(
                    kept <= 2000 && kept >= usize::try_from(n.min(2000) / 2).expect("small"),
                    "{n} points: {kept} kept"
                );
            }
        }
    }

    #[test]
    fn the_error_figure_keeps_each_column_s_largest_error() {
        let errors: Vec<(f64, f64)> = (0..10_000)
            .map(|i| (f64::from(i) * 0.01, if i == 4321 { 2.0 } else { 0.1 }))
            .collect();
        let svg = super::error_figure("e", &errors, 0.1, false);
        let points = svg
            .split(r#"class="error-curve""#)
            .nth(1)
            .and_then(|s| s.split("points=\"").nth(1))
            .and_then(|s| s.split('"').next())
            .unwrap_or("");
        assert_eq!(points.split(' ').count(), 1000);
        // The spike (the top of the plot, y = 16) survives the thinning.
        assert!(points.split(' ').any(|p| p.ends_with(",16.0")), "{points}");
        assert!(svg.contains("RMSE 0.100 m"));
    }

    #[test]
    fn each_f1_curve_differs_by_dash_and_marker_as_well_as_colour() {
        let series: Vec<(String, Vec<f64>)> = (0..4)
            .map(|i| (format!("m{i} (team)"), vec![0.5; 10]))
            .collect();
        let svg = f1_figure(
            "f",
            "t",
            &super::CurveAxis::of(RobustnessMode::Spec, false),
            &series,
        );
        let groups: Vec<&str> = svg.split(r#"<g class="series""#).skip(1).collect();
        assert_eq!(groups.len(), 4);
        let dashes: Vec<Option<&str>> = groups
            .iter()
            .map(|g| {
                g.split("stroke-dasharray=\"")
                    .nth(1)
                    .and_then(|d| d.split('"').next())
            })
            .collect();
        let mut distinct = dashes.clone();
        distinct.dedup();
        assert_eq!(distinct.len(), 4, "{dashes:?}");
        let markers: Vec<&str> = groups
            .iter()
            .map(|g| g.split('"').nth(1).unwrap_or(""))
            .collect();
        assert_eq!(markers, ["circle", "square", "triangle", "diamond"]);
        // Ten markers on the curve and one in the legend.
        assert_eq!(groups[0].matches("<circle").count(), 11);
        assert!(
            !svg.contains("font-size=\"11\""),
            "text of 13 units, not 11"
        );
    }

    #[test]
    fn a_progress_figure_steps_through_the_best_so_far_and_holds_it_until_now() {
        let day = 86_400_000;
        let points = [
            (0, 0.5, true),
            (day, 0.7, true),
            (2 * day, 0.3, true),
            (3 * day, 0.4, false),
        ];
        let step = |svg: &str| -> Vec<String> {
            let d = svg
                .split(r#"class="step" d=""#)
                .nth(1)
                .and_then(|s| s.split('"').next())
                .unwrap_or("");
            // The heights after each vertical move (the values the line holds).
            d.split('V')
                .skip(1)
                .map(|v| v.split('H').next().unwrap_or("").to_owned())
                .collect()
        };
        let best = super::progress_figure("p", "t", "ATE", true, &points, true, 5 * day);
        let own = super::progress_figure("p", "t", "ATE", true, &points, false, 5 * day);
        let (b, o) = (step(&best), step(&own));
        // Best so far: 0.5 held at day 1 (0.7 is worse), 0.3 at day 2, held at day 3.
        assert_eq!(b.len(), 3);
        assert!(b[1] != b[0] && b[2] == b[1], "{b:?}");
        // Its own values: every point moves the line.
        assert!(o.windows(2).all(|w| w[0] != w[1]), "{o:?}");
        // A marker per point (hollow for the incomplete one), and the line runs on to the
        // right edge (now).
        assert_eq!(best.matches("<circle").count(), 4);
        assert_eq!(best.matches(r#"class="incomplete""#).count(), 1);
        assert!(best.contains("H386.0\""), "{best}");
        // Dates on the axis, whole days over a span of five.
        assert!(best.contains(">1970-01-01<"), "{best}");
    }

    #[test]
    fn an_overlay_names_each_estimate_in_its_legend() {
        let gt = [(0.0, 0.0), (10.0, 40.0)];
        let series = vec![
            ("A (one)".to_owned(), gt.to_vec()),
            ("B (two)".to_owned(), gt.to_vec()),
        ];
        let svg = super::overlay_figure("o", &gt, &series, ("x", "y"));
        assert_eq!(svg.matches("<polyline").count(), 3);
        assert!(
            svg.contains(">A (one)<") && svg.contains(">B (two)<"),
            "{svg}"
        );
        assert!(svg.contains("2 aligned estimates"), "{svg}");
    }

    #[test]
    fn a_trajectory_figure_names_its_plane_and_axes() {
        let gt = [(0.0, 0.0), (10.0, 40.0)];
        let svg = trajectory_figure("t", &gt, &gt, ("x", "z"));
        assert!(svg.contains("x (m)") && svg.contains("z (m)"), "{svg}");
        assert!(svg.contains("The x-z plane"), "{svg}");
    }
}
