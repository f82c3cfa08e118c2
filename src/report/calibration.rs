//! `calibration.png` (`harness calibrate`): left, each model's mean nMSE on
//! the real sample and on the simulated arm with either target (log scale);
//! right, the simulated arm's signal standard deviations over the real
//! sample's per joint, with the band.

use plotters::coord::combinators::IntoLogRange;
use plotters::prelude::*;

use crate::report::plot::{e2s, legend, render, rgb, FONT};
use crate::sim::arm::NJ;

/// `nmse[model] = [real, command, joint_torque]` (%, NaN = not run);
/// `ratios[signal] = (name, per joint sim ÷ real)`; `band` the std band.
pub fn calibration_png(
    title: &str,
    models: &[String],
    nmse: &[[f64; 3]],
    ratios: &[(String, [f64; NJ])],
    band: f64,
) -> Result<Vec<u8>, String> {
    if models.is_empty() {
        return Err("plot: a calibration figure needs models".into());
    }
    render(1400, 560, |root| {
        let root = root.titled(title, (FONT, 20)).map_err(e2s)?;
        let (left, right) = root.split_horizontally(760);
        let vals = || nmse.iter().flatten().copied().filter(|v| v.is_finite() && *v > 0.0);
        let lo = vals().fold(f64::INFINITY, f64::min).min(1.0) * 0.7;
        let hi = vals().fold(0.0f64, f64::max).max(2.0) * 1.4;
        let n = models.len();
        let mut ch = ChartBuilder::on(&left)
            .margin(14)
            .x_label_area_size(60)
            .y_label_area_size(60)
            .caption("mean nMSE, random split", (FONT, 16))
            .build_cartesian_2d(0.0..n as f64, (lo..hi).log_scale())
            .map_err(e2s)?;
        ch.configure_mesh()
            .disable_x_mesh()
            .y_max_light_lines(1)
            .x_labels(2 * n + 1)
            .x_label_formatter(&|x| {
                let k = (*x - 0.5).round();
                if (x - 0.5 - k).abs() < 1e-6 && k >= 0.0 && (k as usize) < n {
                    models[k as usize].clone()
                } else {
                    String::new()
                }
            })
            .y_desc("nMSE [%] (log)")
            .label_style((FONT, 13))
            .draw()
            .map_err(e2s)?;
        let sets = [
            ("real SARCOS sample", [40u8, 40, 40]),
            ("simulated, command target", [230, 140, 40]),
            ("simulated, joint-torque target", [40, 110, 200]),
        ];
        for (si, (name, col)) in sets.iter().enumerate() {
            let col = rgb(*col);
            let bars = (0..n).filter_map(|m| {
                let v = nmse[m][si];
                (v.is_finite() && v > 0.0).then(|| {
                    let x0 = m as f64 + 0.12 + 0.26 * si as f64;
                    Rectangle::new([(x0, lo), (x0 + 0.24, v)], col.filled())
                })
            });
            ch.draw_series(bars)
                .map_err(e2s)?
                .label(*name)
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], col.filled()));
        }
        legend(&mut ch, SeriesLabelPosition::UpperRight)?;

        let rv = || ratios.iter().flat_map(|(_, r)| r.iter().copied()).filter(|v| v.is_finite());
        let top = rv().fold(1.0 + band, f64::max) * 1.1;
        let bottom = rv().fold(1.0 - band, f64::min).min(0.5) * 0.9;
        let mut ch = ChartBuilder::on(&right)
            .margin(14)
            .x_label_area_size(44)
            .y_label_area_size(56)
            .caption("std, simulated (joint torque) ÷ real", (FONT, 16))
            .build_cartesian_2d(0.5..NJ as f64 + 0.5, bottom..top)
            .map_err(e2s)?;
        ch.configure_mesh()
            .y_max_light_lines(1)
            .x_labels(NJ)
            .x_label_formatter(&|x| format!("{}", x.round() as i64))
            .x_desc("joint")
            .y_desc("ratio")
            .label_style((FONT, 13))
            .draw()
            .map_err(e2s)?;
        let shade = RGBColor(120, 200, 120).mix(0.18);
        ch.draw_series([Rectangle::new([(0.5, 1.0 - band), (NJ as f64 + 0.5, 1.0 + band)], shade.filled())])
            .map_err(e2s)?
            .label(format!("band ±{:.0} %", 100.0 * band))
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], shade.filled()));
        ch.draw_series(LineSeries::new([(0.5, 1.0), (NJ as f64 + 0.5, 1.0)], BLACK.stroke_width(1))).map_err(e2s)?;
        let palette = crate::report::style::palette();
        for (k, (name, r)) in ratios.iter().enumerate() {
            let col = rgb(palette.joint(k));
            let pts: Vec<(f64, f64)> = (0..NJ).map(|j| (j as f64 + 1.0, r[j])).collect();
            ch.draw_series(LineSeries::new(pts.clone(), col.stroke_width(2)))
                .map_err(e2s)?
                .label(name.as_str())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 14, y)], col.stroke_width(2)));
            ch.draw_series(pts.iter().map(|p| Circle::new(*p, 4, col.filled()))).map_err(e2s)?;
        }
        legend(&mut ch, SeriesLabelPosition::UpperRight)?;
        Ok(())
    })
}
