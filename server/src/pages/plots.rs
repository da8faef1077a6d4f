//! Figures as inline SVG, drawn on the server (no script, no chart library): the F1 versus
//! threshold curves of the SubT-MRS paper's Figure 5, and a top-down trajectory plot.

use std::fmt::Write;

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

/// An F1-versus-threshold figure: one polyline per `(label, f1)` series (10 values each).
pub fn f1_figure(id: &str, title: &str, unit: &str, series: &[(String, Vec<f64>)]) -> String {
    let (pw, ph) = (W - LEFT - RIGHT, H - TOP - BOTTOM);
    let (t0, t1) = (threshold(0), threshold(THRESHOLDS - 1));
    let x = |t: f64| LEFT + (t - t0) / (t1 - t0) * pw;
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
    for j in (0..THRESHOLDS).step_by(2) {
        let t = threshold(j);
        let _ = write!(
            svg,
            r#"<text x="{:.1}" y="{}" font-size="11" text-anchor="middle">{t:.2}</text>"#,
            x(t),
            TOP + ph + 16.0
        );
    }
    let _ = write!(
        svg,
        r#"<text x="{}" y="{}" font-size="12" text-anchor="middle">threshold ({unit})</text>"#,
        LEFT + pw / 2.0,
        H - 6.0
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
            .map(|(j, f)| format!("{:.1},{:.1}", x(threshold(j)), y(*f)))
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
