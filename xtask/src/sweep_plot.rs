//! The sweep's comparison plot: median compute time per tick against RMS
//! tracking error, one series per backend (log time axis).

use crate::sweep_cmd::Row;
use plotters::prelude::*;
use std::path::Path;

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Write the plot as SVG.
pub fn sweep_plot(path: &Path, rows: &[Row]) -> Result<(), Box<dyn std::error::Error>> {
    let pts: Vec<&Row> = rows
        .iter()
        .filter(|r| r.tick_p50_ms.is_finite() && r.rms_deg.is_finite() && r.tick_p50_ms > 0.0)
        .collect();
    let root = SVGBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let (tmin, tmax) = pts.iter().fold((f64::INFINITY, 0.0f64), |(a, b), r| {
        (a.min(r.tick_p50_ms), b.max(r.tick_p50_ms))
    });
    let emax = pts.iter().fold(0.0f64, |a, r| a.max(r.rms_deg));
    let (tmin, tmax) = if pts.is_empty() {
        (0.01, 10.0)
    } else {
        (tmin * 0.7, tmax * 1.4)
    };
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Sweep: median compute time per tick vs RMS tracking error",
            ("sans-serif", 20),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d((tmin..tmax).log_scale(), 0.0..(emax * 1.15).max(1e-3))?;
    chart
        .configure_mesh()
        .x_desc("median compute time per tick [ms] (log)")
        .y_desc("RMS tracking error [deg]")
        .draw()?;
    let mut backends: Vec<&str> = pts.iter().map(|r| r.combo.backend.name()).collect();
    backends.sort();
    backends.dedup();
    for (k, b) in backends.iter().enumerate() {
        let c = COLORS[k % COLORS.len()];
        let series: Vec<(f64, f64)> = pts
            .iter()
            .filter(|r| r.combo.backend.name() == *b)
            .map(|r| (r.tick_p50_ms, r.rms_deg))
            .collect();
        chart
            .draw_series(
                series
                    .iter()
                    .map(|&(x, y)| Circle::new((x, y), 5, c.filled())),
            )?
            .label(b.to_string())
            .legend(move |(x, y)| Circle::new((x, y), 5, c.filled()));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}
