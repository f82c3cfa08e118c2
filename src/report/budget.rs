//! The error budget's figure (`harness merge` on a sweep with an
//! `effects.off` axis): per effect switched off, one horizontal bar per
//! controller with what the effect costs it in tracking RMSE.

use plotters::prelude::*;

use crate::report::plot::{e2s, legend, render, rgb, FONT};
use crate::report::style::Rgb;

/// `cost[effect][controller]` in rad (drawn in mrad); NaN bars are left out.
pub fn budget_chart(
    title: &str,
    effects: &[String],
    controllers: &[String],
    colours: &[Rgb],
    cost: &[Vec<f64>],
) -> Result<Vec<u8>, String> {
    if effects.is_empty() || controllers.is_empty() {
        return Err("plot: an error budget needs effects and controllers".into());
    }
    let vals = || cost.iter().flatten().filter(|v| v.is_finite()).map(|v| 1e3 * v);
    let lo = vals().fold(0.0f64, f64::min);
    let hi = vals().fold(0.0f64, f64::max);
    let pad = 0.08 * (hi - lo).max(1e-3);
    let (x0, x1) = (lo - pad, hi + pad);
    let n = effects.len();
    let h = 120 + 26 * (n * controllers.len()).max(8) as u32 + 20 * controllers.len() as u32;
    render(1100, h, |root| {
        let mut ch = ChartBuilder::on(root)
            .caption(title, (FONT, 18))
            .margin(14)
            .x_label_area_size(44)
            .y_label_area_size(170)
            .build_cartesian_2d(x0..x1, 0.0..n as f64)
            .map_err(e2s)?;
        ch.configure_mesh()
            .disable_y_mesh()
            .y_labels(n * 2 + 1)
            .y_label_formatter(&|y| {
                // effect names at the centre of their band, top to bottom in the table's order
                let k = (*y - 0.5).round();
                if (y - 0.5 - k).abs() < 1e-6 && k >= 0.0 && (k as usize) < n {
                    effects[n - 1 - k as usize].clone()
                } else {
                    String::new()
                }
            })
            .x_desc("tracking RMSE with the effect on minus with it off [mrad] (positive: the effect costs that much)")
            .y_desc("effect switched off")
            .label_style((FONT, 13))
            .draw()
            .map_err(e2s)?;
        let band = 0.8 / controllers.len() as f64;
        for (ci, (c, col)) in controllers.iter().zip(colours).enumerate() {
            let bars = (0..n).filter_map(|e| {
                let v = 1e3 * cost[e].get(ci).copied().unwrap_or(f64::NAN);
                if !v.is_finite() {
                    return None;
                }
                let top = (n - e) as f64 - 0.1 - ci as f64 * band;
                Some(Rectangle::new([(0.0, top - band), (v, top)], rgb(*col).filled()))
            });
            ch.draw_series(bars)
                .map_err(e2s)?
                .label(c.as_str())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], rgb(*col).filled()));
        }
        ch.draw_series(LineSeries::new([(0.0, 0.0), (0.0, n as f64)], BLACK.stroke_width(1))).map_err(e2s)?;
        legend(&mut ch, SeriesLabelPosition::LowerRight)?;
        Ok(())
    })
}
