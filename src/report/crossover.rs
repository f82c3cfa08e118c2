//! The figures of a crossover sweep (`harness merge` on a sweep whose cells
//! report a `verdict`): a heat map of best-learned ÷ best-model-based RMSE
//! over two axes with the line where the ratio crosses 1, and small
//! multiples of the three best controllers' RMSE against each axis.

use plotters::coord::ranged1d::SegmentValue;
use plotters::prelude::*;

use crate::report::plot::{e2s, render, rgb, FONT};
use crate::report::style::Rgb;

/// One heat-map panel: its title and the ratio per cell, `values[y][x]`
/// (NaN where no cell completed).
pub struct HeatPanel {
    pub title: String,
    pub values: Vec<Vec<f64>>,
    /// Points drawn on top: `(x, y, label)`, x and y as fractional cell
    /// indices (0 = the first cell's centre).
    pub marks: Vec<(f64, f64, String)>,
}

/// The two axes of a heat map: `(name, value labels)`.
pub struct HeatAxes<'a> {
    pub x: (&'a str, &'a [String]),
    pub y: (&'a str, &'a [String]),
}

/// Blue below 1 (the learned controller tracks better), white at 1, red
/// above, on a log scale saturating at 1/3 and 3.
pub fn ratio_colour(r: f64) -> Rgb {
    if !r.is_finite() || r <= 0.0 {
        return [215, 215, 215];
    }
    let t = (r.log2() / 3f64.log2()).clamp(-1.0, 1.0);
    let (end, t) = if t < 0.0 { ([33.0, 102.0, 172.0], -t) } else { ([178.0, 24.0, 43.0], t) };
    let mix = |k: usize| (255.0 + (end[k] - 255.0) * t).round() as u8;
    [mix(0), mix(1), mix(2)]
}

/// The cell edges where the ratio crosses 1 (one side < 1, the other ≥ 1):
/// `((x0, y0), (x1, y1))` in cell units, `values[y][x]`.
pub fn crossover_edges(values: &[Vec<f64>]) -> Vec<((usize, usize), (usize, usize))> {
    let wins = |v: f64| v < 1.0;
    let mut e = Vec::new();
    for (y, row) in values.iter().enumerate() {
        for (x, &v) in row.iter().enumerate() {
            if !v.is_finite() {
                continue;
            }
            if let Some(&r) = row.get(x + 1).filter(|r| r.is_finite()) {
                if wins(v) != wins(r) {
                    e.push(((x + 1, y), (x + 1, y + 1)));
                }
            }
            if let Some(&u) = values.get(y + 1).and_then(|r| r.get(x)).filter(|u| u.is_finite()) {
                if wins(v) != wins(u) {
                    e.push(((x, y + 1), (x + 1, y + 1)));
                }
            }
        }
    }
    e
}

/// The heat map: a panel per entry of `panels`, each cell coloured by
/// [`ratio_colour`] and labelled with its ratio, the crossover (ratio = 1)
/// drawn as a thick black line between cells.
pub fn heat_map(title: &str, axes: &HeatAxes, panels: &[HeatPanel]) -> Result<Vec<u8>, String> {
    let (xs, ys) = (axes.x.1, axes.y.1);
    if panels.is_empty() || xs.is_empty() || ys.is_empty() {
        return Err("plot: a heat map needs cells".into());
    }
    let cols = panels.len().min(2);
    let rows = panels.len().div_ceil(cols);
    let (pw, ph) = (150 + 110 * xs.len() as u32, 130 + 70 * ys.len() as u32);
    render(pw * cols as u32, ph * rows as u32 + 130, |root| {
        let (head, rest) = root.split_vertically(40);
        let (body, foot) = rest.split_vertically(ph * rows as u32);
        head.draw_text(title, &(FONT, 18).into_text_style(&head), (12, 10)).map_err(e2s)?;
        let legend = "ratio = best learned RMSE ÷ best model-based RMSE, mean over the cell's seeds: \
                      smaller is better, the inverse of the tables' \"vs best model-based\" (bigger is better there). \
                      Blue < 1: the learned controller tracks better; red > 1: the model-based one does; \
                      black line: ratio = 1 (the crossover); grey: no complete cell.";
        let marked = " ○: where a marked scenario's settings of these axes fall (its row; along x between the cells its value lies between; see merged.md).";
        let legend =
            if panels.iter().any(|p| !p.marks.is_empty()) { format!("{legend}{marked}") } else { legend.to_string() };
        let style = (FONT, 13).into_text_style(&foot);
        let mut line = String::new();
        let mut y = 8;
        for word in legend.split(' ') {
            if line.len() + word.len() > (pw as usize * cols) / 8 {
                foot.draw_text(&line, &style, (12, y)).map_err(e2s)?;
                line.clear();
                y += 18;
            }
            line.push_str(word);
            line.push(' ');
        }
        foot.draw_text(&line, &style, (12, y)).map_err(e2s)?;
        for (p, area) in panels.iter().zip(body.split_evenly((rows, cols)).iter()) {
            let (nx, ny) = (xs.len(), ys.len());
            let mut ch = ChartBuilder::on(area)
                .caption(&p.title, (FONT, 16))
                .margin(12)
                .x_label_area_size(46)
                .y_label_area_size(90)
                .build_cartesian_2d((0..nx - 1).into_segmented(), (0..ny - 1).into_segmented())
                .map_err(e2s)?;
            let label = |names: &[String], v: &SegmentValue<usize>| match v {
                SegmentValue::CenterOf(i) => names.get(*i).cloned().unwrap_or_default(),
                _ => String::new(),
            };
            ch.configure_mesh()
                .disable_mesh()
                .x_desc(axes.x.0)
                .y_desc(axes.y.0)
                .x_labels(nx)
                .y_labels(ny)
                .x_label_formatter(&|v| label(xs, v))
                .y_label_formatter(&|v| label(ys, v))
                .label_style((FONT, 13))
                .draw()
                .map_err(e2s)?;
            for (yi, row) in p.values.iter().enumerate() {
                for (xi, &v) in row.iter().enumerate() {
                    let c = ratio_colour(v);
                    ch.draw_series(std::iter::once(Rectangle::new(
                        [
                            (SegmentValue::Exact(xi), SegmentValue::Exact(yi)),
                            (SegmentValue::Exact(xi + 1), SegmentValue::Exact(yi + 1)),
                        ],
                        rgb(c).filled(),
                    )))
                    .map_err(e2s)?;
                    let dark = (c[0] as u32 + c[1] as u32 + c[2] as u32) < 330;
                    let text = if v.is_finite() { format!("{v:.2}") } else { "–".into() };
                    let ts = (FONT, 15).into_font().color(if dark { &WHITE } else { &BLACK });
                    ch.draw_series(std::iter::once(Text::new(
                        text,
                        (SegmentValue::CenterOf(xi), SegmentValue::CenterOf(yi)),
                        ts.pos(plotters::style::text_anchor::Pos::new(
                            plotters::style::text_anchor::HPos::Center,
                            plotters::style::text_anchor::VPos::Center,
                        )),
                    )))
                    .map_err(e2s)?;
                }
            }
            // a mark: a ringed dot, placed by interpolating the cells' pixel centres
            let a = ch.backend_coord(&(SegmentValue::CenterOf(0), SegmentValue::CenterOf(0)));
            let b = ch.backend_coord(&(SegmentValue::CenterOf(1.min(nx - 1)), SegmentValue::CenterOf(1.min(ny - 1))));
            let px = move |x: f64, y: f64| {
                let (dx, dy) = ((b.0 - a.0) as f64, (b.1 - a.1) as f64);
                ((a.0 as f64 + x * dx).round() as i32, (a.1 as f64 + y * dy).round() as i32)
            };
            for ((x0, y0), (x1, y1)) in crossover_edges(&p.values) {
                ch.draw_series(std::iter::once(PathElement::new(
                    vec![
                        (SegmentValue::Exact(x0), SegmentValue::Exact(y0)),
                        (SegmentValue::Exact(x1), SegmentValue::Exact(y1)),
                    ],
                    BLACK.stroke_width(5),
                )))
                .map_err(e2s)?;
            }
            for (x, y, text) in &p.marks {
                // a third of a cell below its row's centre, clear of the cell's number
                let c = px(*x, *y - 0.3);
                root.draw(&Circle::new(c, 9, WHITE.filled())).map_err(e2s)?;
                root.draw(&Circle::new(c, 9, BLACK.stroke_width(3))).map_err(e2s)?;
                root.draw(&Circle::new(c, 3, BLACK.filled())).map_err(e2s)?;
                let (tx, ty) = (c.0 + 12, c.1 + 8);
                let w = 7 * text.chars().count() as i32 + 6;
                root.draw(&Rectangle::new([(tx - 3, ty - 2), (tx + w, ty + 15)], WHITE.mix(0.85).filled()))
                    .map_err(e2s)?;
                let ts = (FONT, 13).into_font().color(&BLACK);
                root.draw(&Text::new(text.clone(), (tx, ty), ts)).map_err(e2s)?;
            }
        }
        Ok(())
    })
}

/// `(label, colour, points (x index, mean, std))`.
pub type RoleSeries = (String, Rgb, Vec<(usize, f64, f64)>);

/// Small multiples: one panel per entry, lines of mean ± std against the
/// axis values `xs` (evenly spaced, labelled with their values), a linear y
/// axis shared by every panel, one legend for all. A series drawn earlier
/// is drawn wider, so one hidden under a later one still shows at its edges.
pub fn role_panels(
    title: &str,
    xlabel: &str,
    xs: &[String],
    ylabel: &str,
    panels: &[(String, Vec<RoleSeries>)],
) -> Result<Vec<u8>, String> {
    let ys =
        || panels.iter().flat_map(|p| p.1.iter()).flat_map(|s| s.2.iter()).filter(|p| p.1.is_finite() && p.1 > 0.0);
    let lo = ys().map(|p| if p.1 - p.2 > 0.0 { p.1 - p.2 } else { p.1 }).fold(f64::INFINITY, f64::min);
    let hi = ys().map(|p| p.1 + p.2).fold(f64::NEG_INFINITY, f64::max);
    if !lo.is_finite() || xs.is_empty() {
        return Err("plot: no finite points".into());
    }
    let pad = (hi - lo).max(hi * 0.02) * 0.1;
    let (lo, hi) = ((lo - pad).max(0.0), hi + pad);
    let cols = panels.len().clamp(1, 4);
    let rows = panels.len().div_ceil(cols).max(1);
    let (pw, ph) = (380u32, 300u32);
    render(pw * cols as u32, ph * rows as u32 + 110, |root| {
        let (head, rest) = root.split_vertically(40);
        let (body, foot) = rest.split_vertically(ph * rows as u32);
        head.draw_text(title, &(FONT, 18).into_text_style(&head), (12, 10)).map_err(e2s)?;
        let mut legend: Vec<(String, RGBColor)> = Vec::new();
        let nx = xs.len() as f64;
        for (p, area) in panels.iter().zip(body.split_evenly((rows, cols)).iter()) {
            let mut ch = ChartBuilder::on(area)
                .caption(&p.0, (FONT, 14))
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(64)
                .build_cartesian_2d(-0.3..(nx - 0.7), lo..hi)
                .map_err(e2s)?;
            ch.configure_mesh()
                .x_desc(xlabel)
                .y_desc(ylabel)
                .x_labels(xs.len().max(2))
                .x_label_formatter(&|v| {
                    let i = v.round();
                    if (v - i).abs() < 1e-6 && i >= 0.0 {
                        xs.get(i as usize).cloned().unwrap_or_default()
                    } else {
                        String::new()
                    }
                })
                .label_style((FONT, 12))
                .draw()
                .map_err(e2s)?;
            let n = p.1.len() as u32;
            for (k, (label, c, pts)) in p.1.iter().enumerate() {
                let col = rgb(*c);
                let wide = 2 + 2 * (n - 1 - k as u32);
                let good: Vec<(f64, f64, f64)> =
                    pts.iter().filter(|q| q.1.is_finite() && q.1 > 0.0).map(|q| (q.0 as f64, q.1, q.2)).collect();
                ch.draw_series(LineSeries::new(good.iter().map(|q| (q.0, q.1)), col.stroke_width(wide)))
                    .map_err(e2s)?;
                ch.draw_series(good.iter().map(|q| Circle::new((q.0, q.1), 3 + wide as i32, col.filled())))
                    .map_err(e2s)?;
                for q in good.iter().filter(|q| q.2 > 0.0) {
                    let low = if q.1 - q.2 > 0.0 { q.1 - q.2 } else { q.1 };
                    ch.draw_series(std::iter::once(PathElement::new(
                        vec![(q.0, low), (q.0, q.1 + q.2)],
                        col.stroke_width(1),
                    )))
                    .map_err(e2s)?;
                }
                if !legend.iter().any(|(l, _)| l == label) {
                    legend.push((label.clone(), col));
                }
            }
        }
        let mut x = 12;
        for (label, col) in &legend {
            foot.draw(&PathElement::new(vec![(x, 24), (x + 24, 24)], col.stroke_width(4))).map_err(e2s)?;
            foot.draw_text(label, &(FONT, 15).into_text_style(&foot), (x + 30, 15)).map_err(e2s)?;
            x += 40 + 8 * label.len() as i32;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_crossover_runs_between_cells_on_either_side_of_one() {
        // y = 0 row: learning loses, then wins; y = 1: wins everywhere
        let v = vec![vec![1.2, 0.9, f64::NAN], vec![0.8, 0.7, 0.6]];
        let e = crossover_edges(&v);
        assert!(e.contains(&((1, 0), (1, 1))), "between (0,0) 1.2 and (1,0) 0.9: {e:?}");
        assert!(e.contains(&((0, 1), (1, 1))), "between (0,0) 1.2 and (0,1) 0.8: {e:?}");
        assert_eq!(e.len(), 2, "no edge at a missing cell or within one side: {e:?}");
        assert_eq!(ratio_colour(1.0), [255, 255, 255]);
        let (b, r) = (ratio_colour(0.5), ratio_colour(2.0));
        assert!(b[2] > b[0] && r[0] > r[2], "below 1 blue, above red: {b:?} {r:?}");
        assert_eq!(ratio_colour(0.1), [33, 102, 172], "saturates");
    }
}
