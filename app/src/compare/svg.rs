//! The overlaid profiles as an SVG picture, written by hand: the linear plot P(x)/P(0) and
//! the log-log plot of |P| side by side, one colour per brush, a legend with each brush's
//! far-field slope, its 1% and 0.01% radii and its tip, and the slope labelled at the end of
//! each log-log curve.

use super::curves::{Curve, LINEAR_RANGE, LOG_FLOOR, LOG_RANGE};
use std::fmt::Write;

/// The size of one plot, in SVG user units (pixels).
const PLOT: (f64, f64) = (460.0, 320.0);
/// Margins round a plot: left, right, top, bottom.
const MARGIN: (f64, f64, f64, f64) = (62.0, 18.0, 34.0, 46.0);
/// One legend line.
const LEGEND_LINE: f64 = 20.0;

/// `&`, `<`, `>` and `"` escaped for text and attributes.
fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn hex([r, g, b]: [u8; 3]) -> String {
    format!("#{r:02x}{g:02x}{b:02x}")
}

/// Tick positions along an axis and their text.
type Ticks = [(f64, String)];

/// One plot's frame: data ranges and where they land.
struct Frame {
    x: (f64, f64),
    y: (f64, f64),
    left: f64,
    top: f64,
}

impl Frame {
    fn at(&self, [x, y]: [f64; 2]) -> (f64, f64) {
        let u = (x - self.x.0) / (self.x.1 - self.x.0);
        let v = (y - self.y.0) / (self.y.1 - self.y.0);
        (self.left + u * PLOT.0, self.top + (1.0 - v) * PLOT.1)
    }
}

/// Draws one plot: frame, grid, ticks, curves, labels. Every point is
/// inside the frame by construction (the ranges hold the data; the log plot leaves out what
/// falls below its floor), so nothing needs a clip path, which some renderers ignore.
fn plot(
    out: &mut String,
    id: &str,
    frame: &Frame,
    curves: &[(&Curve, &[[f64; 2]])],
    ticks: (&Ticks, &Ticks),
    labels: (&str, &str, &str),
) {
    let (l, t) = (frame.left, frame.top);
    let (w, h) = PLOT;
    let _ = writeln!(
        out,
        r##"<rect x="{l}" y="{t}" width="{w}" height="{h}" fill="#ffffff" stroke="#888888"/>"##
    );
    for (x, text) in ticks.0 {
        let (px, _) = frame.at([*x, frame.y.0]);
        let _ = writeln!(
            out,
            r##"<line x1="{px:.2}" y1="{t}" x2="{px:.2}" y2="{}" stroke="#e4e4e4"/><text x="{px:.2}" y="{}" text-anchor="middle">{}</text>"##,
            t + h,
            t + h + 16.0,
            escape(text)
        );
    }
    for (y, text) in ticks.1 {
        let (_, py) = frame.at([frame.x.0, *y]);
        let _ = writeln!(
            out,
            r##"<line x1="{l}" y1="{py:.2}" x2="{}" y2="{py:.2}" stroke="#e4e4e4"/><text x="{}" y="{:.2}" text-anchor="end">{}</text>"##,
            l + w,
            l - 6.0,
            py + 4.0,
            escape(text)
        );
    }
    for (curve, points) in curves {
        // a new sub-path after every stretch below the floor
        let mut d = String::new();
        let mut pen_down = false;
        for p in points.iter() {
            if p[1] < frame.y.0 || p[1] <= LOG_FLOOR {
                pen_down = false;
                continue;
            }
            let (px, py) = frame.at(*p);
            let sep = if d.is_empty() { "" } else { " " };
            let _ = write!(
                d,
                "{sep}{}{px:.2},{py:.2}",
                if pen_down { "L" } else { "M" }
            );
            pen_down = true;
        }
        let _ = writeln!(
            out,
            r##"<path class="{id}" d="{d}" fill="none" stroke="{}" stroke-width="1.8"><title>{}</title></path>"##,
            hex(curve.color),
            escape(&curve.label)
        );
    }
    let (title, x_label, y_label) = labels;
    let _ = writeln!(
        out,
        r##"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-weight="bold">{}</text>"##,
        l + w / 2.0,
        t - 12.0,
        escape(title)
    );
    let _ = writeln!(
        out,
        r##"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"##,
        l + w / 2.0,
        t + h + 36.0,
        escape(x_label)
    );
    let _ = writeln!(
        out,
        r##"<text transform="translate({:.1} {:.1}) rotate(-90)" text-anchor="middle">{}</text>"##,
        l - 44.0,
        t + h / 2.0,
        escape(y_label)
    );
}

/// The SVG document of `curves` overlaid (see the module docs).
pub fn profiles_svg(curves: &[Curve]) -> String {
    let plot_w = MARGIN.0 + PLOT.0 + MARGIN.1;
    let width = 2.0 * plot_w;
    let legend_top = MARGIN.2 + PLOT.1 + MARGIN.3 + 8.0;
    let height = legend_top + LEGEND_LINE * curves.len() as f64 + 10.0;
    let mut out = String::new();
    let _ = writeln!(
        out,
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="12">"##
    );
    let _ = writeln!(
        out,
        r##"<rect width="{width}" height="{height}" fill="#fafafa"/>"##
    );

    // linear: P/P(0), with room for the bi-Laplacians' negative lobe
    let lowest = curves
        .iter()
        .flat_map(|c| c.linear.iter().map(|p| p[1]))
        .fold(0.0f64, f64::min);
    let y0 = ((lowest - 0.05) * 10.0).floor() / 10.0;
    let frame = Frame {
        x: LINEAR_RANGE,
        y: (y0, 1.05),
        left: MARGIN.0,
        top: MARGIN.2,
    };
    let x_ticks: Vec<(f64, String)> = (-5..=5).map(|k| (f64::from(k), k.to_string())).collect();
    let y_ticks: Vec<(f64, String)> = (0..=10)
        .map(|k| f64::from(k) * 0.2 - 1.0)
        .filter(|y| *y >= y0 - 1e-9 && *y <= 1.0 + 1e-9)
        .map(|y| (y, format!("{:.1}", y + 0.0)))
        .collect();
    let linear: Vec<(&Curve, &[[f64; 2]])> = curves.iter().map(|c| (c, &c.linear[..])).collect();
    plot(
        &mut out,
        "linear",
        &frame,
        &linear,
        (&x_ticks, &y_ticks),
        ("P(x)/P(0)", "x/ε", "P/P(0)"),
    );

    // log-log: |P|, down to the lowest decade any curve reaches (at most LOG_FLOOR)
    let lowest = curves
        .iter()
        .flat_map(|c| c.log.iter().map(|p| p[1]))
        .fold(0.0f64, f64::min)
        .max(LOG_FLOOR);
    let y0 = (lowest / 2.0).floor() * 2.0;
    let frame = Frame {
        x: LOG_RANGE,
        y: (y0, 0.5),
        left: plot_w + MARGIN.0,
        top: MARGIN.2,
    };
    let x_ticks: Vec<(f64, String)> = (LOG_RANGE.0 as i32..=LOG_RANGE.1 as i32)
        .map(|k| (f64::from(k), k.to_string()))
        .collect();
    let y_ticks: Vec<(f64, String)> = (y0 as i32..=0)
        .step_by(2)
        .map(|k| (f64::from(k), k.to_string()))
        .collect();
    let log: Vec<(&Curve, &[[f64; 2]])> = curves.iter().map(|c| (c, &c.log[..])).collect();
    plot(
        &mut out,
        "loglog",
        &frame,
        &log,
        (&x_ticks, &y_ticks),
        ("|P(x)|/P(0), log-log", "log₁₀ x/ε", "log₁₀ |P|/P(0)"),
    );
    // the slope at each curve's end, nudged down where two would overlap
    let mut placed: Vec<f64> = Vec::new();
    for curve in curves {
        let end = curve.log.iter().rev().find(|p| p[1] > LOG_FLOOR);
        let (Some(facts), Some(&end)) = (curve.facts, end) else {
            continue;
        };
        let (px, mut py) = frame.at(end);
        py = py.clamp(frame.top + 12.0, frame.top + PLOT.1 - 4.0);
        while placed.iter().any(|&q| (q - py).abs() < 13.0) {
            py += 13.0;
        }
        placed.push(py);
        let _ = writeln!(
            out,
            r##"<text x="{:.2}" y="{py:.2}" text-anchor="end" fill="{}">{}</text>"##,
            px - 4.0,
            hex(curve.color),
            escape(&facts.decay_label())
        );
    }

    for (i, curve) in curves.iter().enumerate() {
        let y = legend_top + LEGEND_LINE * i as f64;
        let facts = curve
            .facts
            .map(|f| format!(" — {}", f.summary(curve.eps)))
            .unwrap_or_default();
        let _ = writeln!(
            out,
            r##"<line x1="{}" y1="{:.1}" x2="{}" y2="{:.1}" stroke="{}" stroke-width="3"/><text x="{}" y="{:.1}">{}{}</text>"##,
            MARGIN.0,
            y + 10.0,
            MARGIN.0 + 24.0,
            y + 10.0,
            hex(curve.color),
            MARGIN.0 + 32.0,
            y + 14.0,
            escape(&curve.label),
            escape(&facts)
        );
    }
    out.push_str("</svg>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compare::brushes::figure_11;
    use crate::compare::curves::PALETTE;
    use kelvinlets::Material;

    fn curves() -> Vec<Curve> {
        let material = Material::new(1.0, 0.5).unwrap();
        figure_11()
            .iter()
            .zip(PALETTE)
            .map(|(b, color)| {
                Curve::of_shape(
                    &b.label,
                    color,
                    &b.shape(1.0, material).unwrap(),
                    (160, 120),
                )
            })
            .collect()
    }

    #[test]
    fn every_brush_has_a_path_on_each_plot_and_a_legend_line() {
        let svg = profiles_svg(&curves());
        assert!(svg.starts_with("<svg xmlns=\"http://www.w3.org/2000/svg\""));
        assert!(svg.trim_end().ends_with("</svg>"));
        assert_eq!(svg.matches("<path ").count(), 12);
        for label in [
            "Kelvinlet",
            "Cusped Bi-Laplacian",
            "O(1/r⁹)",
            "O(1/r³)",
            "O(1/r)",
        ] {
            assert!(svg.contains(label), "{label}");
        }
        assert_eq!(svg.matches("cusped tip").count(), 3);
        assert_eq!(svg.matches("smooth tip").count(), 3);
        // balanced tags, as a reader needs
        assert_eq!(svg.matches("<text").count(), svg.matches("</text>").count());
    }

    #[test]
    fn points_land_inside_their_plot() {
        // the tip of every linear curve, P(0) = 1, is at the same height, inside the frame
        let svg = profiles_svg(&curves());
        let tips: Vec<f64> = svg
            .lines()
            .filter(|l| l.starts_with("<path class=\"linear\""))
            .map(|l| {
                let d = l.split("d=\"").nth(1).unwrap();
                let middle = d.split(" L").nth(80).unwrap();
                middle.split(',').nth(1).unwrap().parse::<f64>().unwrap()
            })
            .collect();
        assert_eq!(tips.len(), 6);
        assert!(tips.iter().all(|&y| (y - tips[0]).abs() < 1e-9));
        assert!(tips[0] > MARGIN.2 && tips[0] < MARGIN.2 + PLOT.1);
    }

    #[test]
    fn text_is_escaped() {
        let mut c = curves();
        c[0].label = "a<b & \"c\"".into();
        let svg = profiles_svg(&c);
        assert!(svg.contains("a&lt;b &amp; &quot;c&quot;"));
        assert!(!svg.contains("a<b"));
    }
}
