//! PNG charts with axes, labels and legends, drawn with `plotters` into an RGB
//! buffer and encoded with `png` (so they go to disk through the same atomic
//! write as every other output):
//!
//! - [`line_plot`]: nMSE against rank (Figure 2 of the paper, `harness sarcos --ranks`);
//! - [`tracking_png`]: the end-effector path of each controller against the
//!   reference in the reference's own plane, and the end-effector error over time;
//! - [`improvement_png`]: RMSE per controller per reference (bars: mean over
//!   seeds; whiskers: best to worst seed).
//!
//! Colours come from [`crate::report::style`], the same as in the recordings.

use plotters::coord::combinators::IntoLogRange;
use plotters::coord::ranged1d::SegmentValue;
use plotters::prelude::*;

use crate::report::style::{self, Rgb};

pub(crate) const FONT: &str = "sans-serif";

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, style::FONT_TTF)
            .unwrap_or_else(|_| panic!("the compiled-in font assets/fonts/DejaVuSans.ttf is not a TrueType font"));
    });
}

pub(crate) fn rgb(c: Rgb) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

/// Draws into a `w` × `h` RGB canvas and encodes it as PNG.
pub(crate) fn render(
    w: u32,
    h: u32,
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>) -> Result<(), String>,
) -> Result<Vec<u8>, String> {
    register_font();
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        draw(&root)?;
        root.present().map_err(|e| e.to_string())?;
    }
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header().map_err(|e| e.to_string())?;
        wr.write_image_data(&buf).map_err(|e| e.to_string())?;
    }
    Ok(out)
}

pub(crate) fn e2s<E: std::fmt::Debug>(e: E) -> String {
    format!("plot: {e:?}")
}

/// The series' legend at `pos`: a white, framed box, 13 pt labels.
pub(crate) fn legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    ch: &mut ChartContext<'a, DB, CT>,
    pos: SeriesLabelPosition,
) -> Result<(), String> {
    ch.configure_series_labels()
        .position(pos)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 13))
        .draw()
        .map_err(e2s)
}

/// `(label, colour, points)`.
pub type Series<'a> = (&'a str, Rgb, &'a [(f64, f64)]);

/// A line plot with markers (linear axes spanning the data).
pub fn line_plot(series: &[Series], title: &str, xlabel: &str, ylabel: &str) -> Result<Vec<u8>, String> {
    let pts = || series.iter().flat_map(|s| s.2.iter()).filter(|p| p.0.is_finite() && p.1.is_finite());
    let (x0, x1) = pts().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| (a.0.min(p.0), a.1.max(p.0)));
    let (y0, y1) = pts().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| (a.0.min(p.1), a.1.max(p.1)));
    if !x0.is_finite() || !y0.is_finite() {
        return Err("plot: no finite points".into());
    }
    let pad = |a: f64, b: f64| if b > a { (b - a) * 0.06 } else { a.abs().max(1.0) * 0.1 };
    let (px, py) = (pad(x0, x1), pad(y0, y1));
    render(720, 460, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 20))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(64)
            .build_cartesian_2d((x0 - px)..(x1 + px), (y0 - py)..(y1 + py))
            .map_err(e2s)?;
        chart.configure_mesh().x_desc(xlabel).y_desc(ylabel).label_style((FONT, 14)).draw().map_err(e2s)?;
        for (label, c, p) in series {
            let col = rgb(*c);
            chart
                .draw_series(LineSeries::new(p.iter().copied(), col.stroke_width(2)))
                .map_err(e2s)?
                .label(*label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
            chart.draw_series(p.iter().map(|&q| Circle::new(q, 4, col.filled()))).map_err(e2s)?;
        }
        chart
            .configure_series_labels()
            .label_font((FONT, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(e2s)?;
        Ok(())
    })
}

/// One controller's closed-loop run on the plotted reference.
pub struct PathRun<'a> {
    pub name: &'a str,
    /// End-effector positions, one per tick (m).
    pub ee: &'a [[f64; 3]],
    /// Tick length, s.
    pub dt: f64,
}

/// The plane of a path: centroid and the two principal directions.
fn plane(p: &[[f64; 3]]) -> ([f64; 3], nalgebra::Vector3<f64>, nalgebra::Vector3<f64>) {
    let n = p.len().max(1) as f64;
    let mut c = [0.0; 3];
    for q in p {
        for i in 0..3 {
            c[i] += q[i] / n;
        }
    }
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    for q in p {
        let d = nalgebra::Vector3::new(q[0] - c[0], q[1] - c[1], q[2] - c[2]);
        m += d * d.transpose();
    }
    let e = nalgebra::SymmetricEigen::new(m);
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| e.eigenvalues[b].total_cmp(&e.eigenvalues[a]));
    let mut u: nalgebra::Vector3<f64> = e.eigenvectors.column(idx[0]).into();
    let mut v: nalgebra::Vector3<f64> = e.eigenvectors.column(idx[1]).into();
    // a stable orientation: the larger component of each axis points positive
    for a in [&mut u, &mut v] {
        let k = a.iamax();
        if a[k] < 0.0 {
            *a = -*a;
        }
    }
    (c, u, v)
}

/// The tracking figure: left the paths in the reference's plane (mm), right
/// the end-effector error over time (mm, log axis).
pub fn tracking_png(reference_name: &str, reference: &[[f64; 3]], runs: &[PathRun]) -> Result<Vec<u8>, String> {
    if reference.is_empty() || runs.is_empty() {
        return Err("plot: no reference or no runs".into());
    }
    let pal = style::palette();
    let (c, u, v) = plane(reference);
    let project = |q: &[f64; 3]| {
        let d = nalgebra::Vector3::new(q[0] - c[0], q[1] - c[1], q[2] - c[2]);
        (1e3 * d.dot(&u), 1e3 * d.dot(&v))
    };
    let rp: Vec<(f64, f64)> = reference.iter().map(project).collect();
    let (mut lo, mut hi) = ((f64::INFINITY, f64::INFINITY), (f64::NEG_INFINITY, f64::NEG_INFINITY));
    for p in &rp {
        lo = (lo.0.min(p.0), lo.1.min(p.1));
        hi = (hi.0.max(p.0), hi.1.max(p.1));
    }
    // the path window: the reference with a margin (runs far off it are clipped, their error is on the right)
    let span = (hi.0 - lo.0).max(hi.1 - lo.1).max(1.0);
    let (cx, cy) = ((lo.0 + hi.0) / 2.0, (lo.1 + hi.1) / 2.0);
    let half = 0.5 * span * 1.25;
    let errs: Vec<Vec<(f64, f64)>> = runs
        .iter()
        .map(|r| {
            r.ee.iter()
                .zip(reference)
                .enumerate()
                .map(|(k, (a, b))| {
                    let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
                    (k as f64 * r.dt, (1e3 * d).max(1e-3))
                })
                .collect()
        })
        .collect();
    let t_end = errs.iter().filter_map(|e| e.last().map(|p| p.0)).fold(0.0, f64::max).max(1e-3);
    let e_max = errs.iter().flatten().map(|p| p.1).fold(1e-3, f64::max);
    let e_min = errs.iter().flatten().map(|p| p.1).fold(f64::INFINITY, f64::min).max(1e-3);
    render(1400, 620, |root| {
        let (left, right) = root.split_horizontally(620);
        let mut ch = ChartBuilder::on(&left)
            .caption(format!("{reference_name}: end-effector path (plane of the reference)"), (FONT, 18))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(56)
            .build_cartesian_2d((cx - half)..(cx + half), (cy - half)..(cy + half))
            .map_err(e2s)?;
        ch.configure_mesh()
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .x_desc("first principal axis [mm]")
            .y_desc("second principal axis [mm]")
            .label_style((FONT, 13))
            .draw()
            .map_err(e2s)?;
        let black = rgb(pal.reference);
        ch.draw_series(DashedLineSeries::new(rp.iter().copied(), 8, 5, black.stroke_width(3)))
            .map_err(e2s)?
            .label("reference")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], black.stroke_width(3)));
        let inside = |p: &(f64, f64)| (p.0 - cx).abs() <= half && (p.1 - cy).abs() <= half;
        for r in runs {
            let col = rgb(pal.controller(r.name));
            let pts: Vec<(f64, f64)> = r.ee.iter().map(project).collect();
            // the parts inside the window, each its own line (a path leaving it is not drawn along the frame)
            let mut first = true;
            for part in pts.split(|p| !inside(p)).filter(|s| s.len() > 1) {
                let drawn = ch.draw_series(LineSeries::new(part.iter().copied(), col.stroke_width(2))).map_err(e2s)?;
                if first {
                    drawn
                        .label(r.name)
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
                    first = false;
                }
            }
        }
        ch.configure_series_labels()
            .label_font((FONT, 13))
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(e2s)?;

        let mut ch = ChartBuilder::on(&right)
            .caption(format!("{reference_name}: end-effector error"), (FONT, 18))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(64)
            .build_cartesian_2d(0.0..t_end, (e_min * 0.8..e_max * 1.25).log_scale())
            .map_err(e2s)?;
        ch.configure_mesh()
            .x_desc("time [s]")
            .y_desc("|x_des − x| [mm]")
            .label_style((FONT, 13))
            .draw()
            .map_err(e2s)?;
        for (r, e) in runs.iter().zip(&errs) {
            let col = rgb(pal.controller(r.name));
            ch.draw_series(LineSeries::new(e.iter().copied(), col.stroke_width(2)))
                .map_err(e2s)?
                .label(r.name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
        }
        ch.configure_series_labels()
            .label_font((FONT, 13))
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(e2s)?;
        Ok(())
    })
}

/// One panel of the improvement figure: a reference (or the pool) and, per
/// controller, the mean RMSE with the best and worst seed.
pub struct Panel {
    pub title: String,
    /// `(controller, mean, best seed, worst seed)`, rad.
    pub bars: Vec<(String, f64, f64, f64)>,
}

/// Horizontal bars, one panel per reference, log RMSE axis shared by all panels.
pub fn improvement_png(panels: &[Panel], seeds: usize) -> Result<Vec<u8>, String> {
    let finite = || {
        panels.iter().flat_map(|p| p.bars.iter()).flat_map(|b| [b.1, b.2, b.3]).filter(|v| v.is_finite() && *v > 0.0)
    };
    let lo = finite().fold(f64::INFINITY, f64::min);
    let hi = finite().fold(f64::NEG_INFINITY, f64::max);
    if !lo.is_finite() || panels.is_empty() {
        return Err("plot: no finite RMSE".into());
    }
    let (lo, hi) = (lo / 1.6, hi * 1.6);
    let pal = style::palette();
    let cols = panels.len().min(3);
    let rows = panels.len().div_ceil(cols);
    let n_bars = panels.iter().map(|p| p.bars.len()).max().unwrap_or(1);
    let panel_h = (60 + 26 * n_bars as u32).max(240);
    let title = if seeds > 1 {
        format!("tracking RMSE per controller: mean over {seeds} seeds, whiskers from best to worst seed")
    } else {
        "tracking RMSE per controller (one seed)".to_string()
    };
    render(480 * cols as u32, panel_h * rows as u32 + 40, |root| {
        let (head, body) = root.split_vertically(40);
        head.draw_text(&title, &(FONT, 18).into_text_style(&head), (12, 10)).map_err(e2s)?;
        let areas = body.split_evenly((rows, cols));
        for (p, area) in panels.iter().zip(areas.iter()) {
            let n = p.bars.len().max(1);
            // the first controller at the top
            let names: Vec<String> = p.bars.iter().rev().map(|b| b.0.clone()).collect();
            let mut ch = ChartBuilder::on(area)
                .caption(&p.title, (FONT, 16))
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(170)
                .build_cartesian_2d((lo..hi).log_scale(), (0..n - 1).into_segmented())
                .map_err(e2s)?;
            ch.configure_mesh()
                .disable_y_mesh()
                .x_desc("RMSE [rad]")
                .y_labels(n)
                .y_label_formatter(&|v| match v {
                    SegmentValue::CenterOf(i) => names.get(*i).cloned().unwrap_or_default(),
                    _ => String::new(),
                })
                .label_style((FONT, 13))
                .draw()
                .map_err(e2s)?;
            for (i, b) in p.bars.iter().rev().enumerate() {
                if !(b.1.is_finite() && b.1 > 0.0) {
                    continue;
                }
                let col = rgb(pal.controller(&b.0));
                let mut r =
                    Rectangle::new([(lo, SegmentValue::Exact(i)), (b.1, SegmentValue::Exact(i + 1))], col.filled());
                r.set_margin(4, 4, 0, 0);
                ch.draw_series(std::iter::once(r)).map_err(e2s)?;
                if seeds > 1 && b.2.is_finite() && b.3.is_finite() {
                    let y = SegmentValue::CenterOf(i);
                    ch.draw_series(std::iter::once(PathElement::new(
                        vec![(b.2.min(b.3), y.clone()), (b.2.max(b.3), y)],
                        BLACK.stroke_width(2),
                    )))
                    .map_err(e2s)?;
                }
            }
        }
        Ok(())
    })
}

/// `(label, colour, points (x, mean, std))`.
pub type SpreadSeries<'a> = (&'a str, Rgb, &'a [(f64, f64, f64)]);

/// Means with ± std whiskers against a numeric axis; the legend to the right
/// of the plot (never over the lines); a log y axis when `log_y` (values ≤ 0 left out).
pub fn spread_plot(
    series: &[SpreadSeries],
    title: &str,
    xlabel: &str,
    ylabel: &str,
    log_y: bool,
) -> Result<Vec<u8>, String> {
    let ok = |y: f64| y.is_finite() && (!log_y || y > 0.0);
    let pts = || series.iter().flat_map(|s| s.2.iter()).filter(|p| p.0.is_finite() && ok(p.1));
    let (x0, x1) = pts().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| (a.0.min(p.0), a.1.max(p.0)));
    let lo = pts().map(|p| if ok(p.1 - p.2) { p.1 - p.2 } else { p.1 }).fold(f64::INFINITY, f64::min);
    let hi = pts().map(|p| p.1 + p.2).fold(f64::NEG_INFINITY, f64::max);
    if !x0.is_finite() || !lo.is_finite() {
        return Err("plot: no finite points".into());
    }
    let px = if x1 > x0 { (x1 - x0) * 0.08 } else { x0.abs().max(1.0) * 0.1 };
    let (w, h, legend_w) = (1000u32, 480u32, 330u32);
    let integer_x = pts().all(|p| p.0.fract() == 0.0);
    let mut xs: Vec<f64> = pts().map(|p| p.0).collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    let x_ticks = if integer_x { xs.len().clamp(2, 12) } else { 10 };
    // a log axis only across more than a decade (else plotters draws no labels on it)
    let log_y = log_y && hi / lo > 10.0;
    render(w, h, |root| {
        let (plot_area, legend_area) = root.split_horizontally(w - legend_w);
        let mut b = ChartBuilder::on(&plot_area);
        b.caption(title, (FONT, 18)).margin(12).x_label_area_size(44).y_label_area_size(70);
        let xr = (x0 - px)..(x1 + px);
        let mut entries: Vec<(String, RGBColor)> = Vec::new();
        macro_rules! draw {
            ($chart:expr) => {{
                let mut ch = $chart;
                ch.configure_mesh()
                    .x_desc(xlabel)
                    .y_desc(ylabel)
                    .x_labels(x_ticks)
                    .x_label_formatter(&|v| {
                        if !integer_x {
                            format!("{v}")
                        } else if (v - v.round()).abs() < 1e-9 {
                            format!("{v:.0}")
                        } else {
                            String::new()
                        }
                    })
                    .label_style((FONT, 13))
                    .draw()
                    .map_err(e2s)?;
                for (label, c, p) in series {
                    let col = rgb(*c);
                    let good: Vec<(f64, f64, f64)> = p.iter().copied().filter(|q| q.0.is_finite() && ok(q.1)).collect();
                    ch.draw_series(LineSeries::new(good.iter().map(|q| (q.0, q.1)), col.stroke_width(2)))
                        .map_err(e2s)?;
                    ch.draw_series(good.iter().map(|q| Circle::new((q.0, q.1), 4, col.filled()))).map_err(e2s)?;
                    for q in good.iter().filter(|q| q.2 > 0.0) {
                        let low = if ok(q.1 - q.2) { q.1 - q.2 } else { q.1 };
                        ch.draw_series(std::iter::once(PathElement::new(
                            vec![(q.0, low), (q.0, q.1 + q.2)],
                            col.stroke_width(1),
                        )))
                        .map_err(e2s)?;
                    }
                    entries.push((label.to_string(), col));
                }
            }};
        }
        if log_y {
            draw!(b.build_cartesian_2d(xr, ((lo / 1.3)..(hi * 1.3)).log_scale()).map_err(e2s)?);
        } else {
            let py = if hi > lo { (hi - lo) * 0.08 } else { lo.abs().max(1.0) * 0.1 };
            draw!(b.build_cartesian_2d(xr, (lo - py)..(hi + py)).map_err(e2s)?);
        }
        for (k, (label, col)) in entries.iter().enumerate() {
            let y = 50 + 22 * k as i32;
            legend_area.draw(&PathElement::new(vec![(8, y), (32, y)], col.stroke_width(3))).map_err(e2s)?;
            legend_area.draw_text(label, &(FONT, 13).into_text_style(&legend_area), (40, y - 7)).map_err(e2s)?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(png_bytes: &[u8]) -> (u32, u32, Vec<u8>) {
        let dec = png::Decoder::new(std::io::Cursor::new(png_bytes));
        let mut r = dec.read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size().unwrap()];
        let info = r.next_frame(&mut buf).unwrap();
        (info.width, info.height, buf)
    }

    fn has_colour(buf: &[u8], c: Rgb) -> bool {
        buf.chunks(3).any(|p| p == c)
    }

    #[test]
    fn the_tracking_figure_draws_each_controller_in_its_colour() {
        let reference: Vec<[f64; 3]> =
            (0..400).map(|k| k as f64 * 0.0157).map(|t| [0.3 + 0.1 * t.sin(), 0.05 * (2.0 * t).sin(), 0.8]).collect();
        let off: Vec<[f64; 3]> = reference.iter().map(|p| [p[0] + 0.01, p[1], p[2]]).collect();
        let png = tracking_png(
            "figure8",
            &reference,
            &[PathRun { name: "oracle", ee: &reference, dt: 0.002 }, PathRun { name: "pd", ee: &off, dt: 0.002 }],
        )
        .unwrap();
        let (w, h, buf) = decode(&png);
        assert_eq!((w, h), (1400, 620));
        let pal = style::palette();
        for c in ["oracle", "pd"] {
            assert!(has_colour(&buf, pal.controller(c)), "{c}'s colour is not drawn");
        }
        assert!(!has_colour(&buf, pal.controller("tucker")));
        assert!(tracking_png("x", &[], &[]).is_err());
    }

    #[test]
    fn the_improvement_figure_has_a_panel_per_reference() {
        let bars =
            |k: f64| vec![("pd".to_string(), 0.18 * k, 0.17, 0.19), ("tucker".to_string(), 0.02 * k, 0.015, 0.03)];
        let png = improvement_png(
            &[
                Panel { title: "a".into(), bars: bars(1.0) },
                Panel { title: "b".into(), bars: bars(2.0) },
                Panel { title: "pooled".into(), bars: bars(1.5) },
                Panel { title: "c".into(), bars: bars(1.1) },
            ],
            3,
        )
        .unwrap();
        let (w, h, buf) = decode(&png);
        assert_eq!(w, 3 * 480);
        assert!(h > 2 * 240);
        assert!(has_colour(&buf, style::palette().controller("tucker")));
        assert!(improvement_png(
            &[Panel { title: "x".into(), bars: vec![("pd".into(), f64::NAN, f64::NAN, f64::NAN)] }],
            1
        )
        .is_err_and(|e| e.contains("no finite")));
    }
}
