//! The figures that compare: a sweep's configurations, the surgery
//! benchmark's trade-off lines and its distributions per controller.

use std::path::Path;

use plotters::prelude::*;

use super::{draw_error, register_font, EQ1, FAMILY, POLICY, TRAINING_SIZE_PX};
use crate::error::Result;

/// One configuration of a sweep as its figure shows it.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepBar {
    /// The configuration's label.
    pub label: String,
    /// Mean `J/J_eq1` over its seeds.
    pub mean: f64,
    /// The 95% interval of the mean, `(low, high)` (equal to the mean for one seed).
    pub interval: (f64, f64),
}

/// `J/J_eq1` per sweep configuration: the mean and its 95% interval.
pub(crate) fn sweep_figure(path: &Path, bars: &[SweepBar]) -> Result<()> {
    register_font()?;
    let n = bars.len().max(1);
    let width = (240 + 120 * n).min(2400) as u32;
    let root = BitMapBackend::new(path, (width, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_error(path, e))?;
    let finite: Vec<f64> = bars
        .iter()
        .flat_map(|b| [b.interval.0, b.interval.1, b.mean])
        .filter(|v| v.is_finite())
        .collect();
    let lo = finite
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
        .min(1.0);
    let hi = finite
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max)
        .max(1.0);
    let pad = ((hi - lo) * 0.1).max(1e-3);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "sweep: J/J_eq1 per configuration (mean, 95% interval)",
            (FAMILY, 22),
        )
        .margin(15)
        .x_label_area_size(60)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5..(n as f64 - 0.5), (lo - pad)..(hi + pad))
        .map_err(|e| draw_error(path, e))?;
    let labels: Vec<String> = bars.iter().map(|b| b.label.clone()).collect();
    chart
        .configure_mesh()
        .x_labels(n)
        .x_label_formatter(&|x| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 {
                labels.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .y_desc("J / J_eq1")
        .label_style((FAMILY, 13))
        .draw()
        .map_err(|e| draw_error(path, e))?;
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(-0.5, 1.0), (n as f64 - 0.5, 1.0)],
            EQ1.stroke_width(2),
        )))
        .map_err(|e| draw_error(path, e))?
        .label("Eq. 1")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], EQ1.stroke_width(2)));
    for (i, b) in bars.iter().enumerate() {
        let x = i as f64;
        let (lo, hi) = b.interval;
        chart
            .draw_series([
                PathElement::new(vec![(x, lo), (x, hi)], POLICY.stroke_width(2)),
                PathElement::new(vec![(x - 0.12, lo), (x + 0.12, lo)], POLICY.stroke_width(2)),
                PathElement::new(vec![(x - 0.12, hi), (x + 0.12, hi)], POLICY.stroke_width(2)),
            ])
            .map_err(|e| draw_error(path, e))?;
    }
    chart
        .draw_series(
            bars.iter()
                .enumerate()
                .map(|(i, b)| Circle::new((i as f64, b.mean), 5, POLICY.filled())),
        )
        .map_err(|e| draw_error(path, e))?
        .label("agent")
        .legend(|(x, y)| Circle::new((x + 10, y), 4, POLICY.filled()));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font((FAMILY, 14))
        .draw()
        .map_err(|e| draw_error(path, e))?;
    root.present().map_err(|e| draw_error(path, e))?;
    Ok(())
}

/// One controller's line in [`surgery_figure`]: its label and, per harm
/// weight (min per infarct), its mean `J` (s).
pub type TradeOffLine = (String, Vec<(f64, f64)>);

/// The surgery benchmark's trade-off: mean `J` of each controller against
/// the harm weight, both axes logarithmic.
pub fn surgery_figure(path: &Path, title: &str, lines: &[TradeOffLine]) -> Result<()> {
    register_font()?;
    let root = BitMapBackend::new(path, TRAINING_SIZE_PX).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_error(path, e))?;
    let pts = lines.iter().flat_map(|l| l.1.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, 0.0_f64, f64::INFINITY, 0.0_f64);
    for &(x, y) in pts {
        if x > 0.0 && y > 0.0 && y.is_finite() {
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (1.0, 10.0, 1.0, 10.0);
    }
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FAMILY, 22))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(
            ((x0 * 0.8)..(x1 * 1.25)).log_scale(),
            ((y0 * 0.7)..(y1 * 1.5)).log_scale(),
        )
        .map_err(|e| draw_error(path, e))?;
    chart
        .configure_mesh()
        .x_desc("harm weight, min of working time per infarct")
        .y_desc("mean J over held-out patients, s")
        .label_style((FAMILY, 13))
        .draw()
        .map_err(|e| draw_error(path, e))?;
    let palette = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
    ];
    for (i, (label, pts)) in lines.iter().enumerate() {
        let c = palette[i % palette.len()];
        let pts: Vec<(f64, f64)> = pts.iter().copied().filter(|p| p.1 > 0.0).collect();
        chart
            .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
            .map_err(|e| draw_error(path, e))?
            .label(label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 4, c.filled())))
            .map_err(|e| draw_error(path, e))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font((FAMILY, 14))
        .draw()
        .map_err(|e| draw_error(path, e))?;
    root.present().map_err(|e| draw_error(path, e))?;
    Ok(())
}

/// One controller's row in `distribution_figure`: its name and its `J`
/// on each patient.
pub type Distribution = (String, Vec<f64>);

/// The distribution of `J` per controller over the same patients (a bench
/// scorecard): one row each, the 5-95% whisker, the 25-75% box, the median
/// (a bar) and the mean (a dot), on a logarithmic axis when every `J` is
/// positive.
pub(crate) fn distribution_figure(
    path: &Path,
    title: &str,
    x_desc: &str,
    rows: &[Distribution],
) -> Result<()> {
    use crate::surgery::percentile;
    register_font()?;
    let n = rows.len().max(1);
    let height = (160 + 60 * n).min(2400) as u32;
    let root = BitMapBackend::new(path, (1100, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_error(path, e))?;
    let finite = || {
        rows.iter()
            .flat_map(|r| r.1.iter().copied())
            .filter(|v| v.is_finite())
    };
    let lo = finite().fold(f64::INFINITY, f64::min);
    let hi = finite().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
    let log = lo > 0.0;
    // Per row: p05, p25, p50, p75, p95, mean.
    let stats: Vec<[f64; 6]> = rows
        .iter()
        .map(|(_, v)| {
            let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
            let mean = f.iter().sum::<f64>() / f.len().max(1) as f64;
            [0.05, 0.25, 0.5, 0.75, 0.95]
                .map(|q| percentile(&f, q))
                .iter()
                .copied()
                .chain([mean])
                .collect::<Vec<_>>()
                .try_into()
                .expect("six numbers")
        })
        .collect();
    let names: Vec<String> = rows.iter().map(|r| r.0.clone()).collect();
    let y_label = |y: &f64| {
        let i = y.round();
        if (y - i).abs() < 1e-6 && i >= 0.0 {
            names.get(n - 1 - i as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    };
    let palette = [
        POLICY,
        EQ1,
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(127, 127, 127),
    ];
    let y_range = -0.6..(n as f64 - 0.4);
    macro_rules! draw {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc(x_desc)
                .y_labels(n)
                .y_label_formatter(&y_label)
                .label_style((FAMILY, 15))
                .axis_desc_style((FAMILY, 17))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(|e| draw_error(path, e))?;
            for (k, s) in stats.iter().enumerate() {
                if !s[2].is_finite() {
                    continue;
                }
                let y = (n - 1 - k) as f64;
                let c = palette[k % palette.len()];
                chart
                    .draw_series([
                        PathElement::new(vec![(s[0], y), (s[4], y)], c.stroke_width(2)),
                        PathElement::new(
                            vec![(s[0], y - 0.15), (s[0], y + 0.15)],
                            c.stroke_width(2),
                        ),
                        PathElement::new(
                            vec![(s[4], y - 0.15), (s[4], y + 0.15)],
                            c.stroke_width(2),
                        ),
                        PathElement::new(
                            vec![(s[2], y - 0.3), (s[2], y + 0.3)],
                            BLACK.stroke_width(3),
                        ),
                    ])
                    .map_err(|e| draw_error(path, e))?;
                chart
                    .draw_series([Rectangle::new(
                        [(s[1], y - 0.25), (s[3], y + 0.25)],
                        c.mix(0.35).filled(),
                    )])
                    .map_err(|e| draw_error(path, e))?;
                chart
                    .draw_series([Circle::new((s[5], y), 6, c.filled())])
                    .map_err(|e| draw_error(path, e))?;
            }
        }};
    }
    let mut builder = ChartBuilder::on(&root);
    builder
        .caption(title, (FAMILY, 22))
        .margin(15)
        .x_label_area_size(50)
        // Wide enough for the longest name at the labels' 15 px font (about
        // 8.5 px a character), at most half the figure.
        .y_label_area_size(
            names
                .iter()
                .map(|n| n.chars().count() as u32 * 17 / 2 + 24)
                .max()
                .unwrap_or(0)
                .clamp(230, 520),
        );
    if log {
        let chart = builder
            .build_cartesian_2d(((lo * 0.8)..(hi * 1.25)).log_scale(), y_range)
            .map_err(|e| draw_error(path, e))?;
        draw!(chart);
    } else {
        let pad = ((hi - lo) * 0.05).max(1e-9);
        let chart = builder
            .build_cartesian_2d((lo - pad)..(hi + pad), y_range)
            .map_err(|e| draw_error(path, e))?;
        draw!(chart);
    }
    root.present().map_err(|e| draw_error(path, e))?;
    Ok(())
}
