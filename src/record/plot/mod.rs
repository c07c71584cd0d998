//! PNG figures (plotters): an episode of a policy against the Eq. 1 law
//! (position, force and velocity over time, the seed's Figures 10-18) and
//! the training curve (episode reward, its moving average and the greedy
//! evaluation's `J / J_eq1`, the seed's Figure 9). Text is drawn with the
//! bundled DejaVu Sans (`assets/fonts/`), so no system font is needed.

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::control::Rollout;
use crate::error::{Error, Result};
use crate::record::TrainingPoint;

mod compare;

pub(crate) use compare::{distribution_figure, sweep_figure};
pub use compare::{surgery_figure, Distribution, SweepBar, TradeOffLine};

/// The bundled font (DejaVu Sans, Bitstream Vera licence).
static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");
/// Family name the figures ask for.
const FAMILY: &str = "sans-serif";
/// Figure size, pixels.
const EPISODE_SIZE_PX: (u32, u32) = (1000, 1000);
/// Figure size, pixels.
const TRAINING_SIZE_PX: (u32, u32) = (1000, 700);
/// The policy's colour.
const POLICY: RGBColor = RGBColor(31, 119, 180);
/// The Eq. 1 law's colour.
const EQ1: RGBColor = RGBColor(255, 127, 14);

fn register_font() -> Result<()> {
    static ONCE: Once = Once::new();
    let mut result = Ok(());
    ONCE.call_once(|| {
        if plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_err() {
            result = Err(Error::Record {
                target: "assets/fonts/DejaVuSans.ttf".into(),
                message: "the bundled font does not parse".into(),
            });
        }
    });
    result
}

fn draw_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Record {
        target: path.display().to_string(),
        message: format!("cannot draw the figure: {e}"),
    }
}

/// A curve: legend label, colour, `(x, y)` points.
type Curve<'a> = (&'a str, RGBColor, Vec<(f64, f64)>);

/// `(lo, hi)` covering every point's `y` with a 5% margin (never empty).
fn y_range(curves: &[Curve<'_>], floor: Option<f64>) -> (f64, f64) {
    let ys = curves
        .iter()
        .flat_map(|c| c.2.iter().map(|p| p.1))
        .filter(|y| y.is_finite());
    let (mut lo, mut hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), y| {
        (lo.min(y), hi.max(y))
    });
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    if let Some(f) = floor {
        lo = lo.min(f);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    let lo = if floor == Some(lo) { lo } else { lo - pad };
    (lo, hi + pad)
}

/// A tick label without float noise or trailing zeros: `50`, `0.25`.
fn tick(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

/// Draw one panel of line curves with axis labels and a legend.
fn panel(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    path: &Path,
    [title, x_desc, y_desc]: [&str; 3],
    x_range: (f64, f64),
    curves: &[Curve<'_>],
    y_floor: Option<f64>,
) -> Result<()> {
    let (lo, hi) = y_range(curves, y_floor);
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FAMILY, 22))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(70)
        .build_cartesian_2d(x_range.0..x_range.1, lo..hi)
        .map_err(|e| draw_error(path, e))?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style((FAMILY, 15))
        .axis_desc_style((FAMILY, 17))
        .x_label_formatter(&|x| tick(*x))
        .y_label_formatter(&|y| tick(*y))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| draw_error(path, e))?;
    for (label, color, points) in curves {
        let color = *color;
        chart
            .draw_series(LineSeries::new(
                points.iter().copied().filter(|p| p.1.is_finite()),
                color.stroke_width(2),
            ))
            .map_err(|e| draw_error(path, e))?
            .label(*label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font((FAMILY, 15))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| draw_error(path, e))?;
    Ok(())
}

/// Write `path` (PNG): a policy's episode against the Eq. 1 law's, three
/// stacked panels over time (s): position (mm), force (N), velocity (mm/s).
/// Each curve starts at the rest state `(0, 0)`.
pub fn episode_figure(
    path: &Path,
    policy: &Rollout,
    policy_label: &str,
    eq1: &Rollout,
) -> Result<()> {
    register_font()?;
    let series = |r: &Rollout, f: fn(&crate::control::StepRecord) -> f64| -> Vec<(f64, f64)> {
        std::iter::once((0.0, 0.0))
            .chain(r.steps.iter().map(|s| (s.t_s, f(s))))
            .collect()
    };
    let t_end = policy
        .steps
        .last()
        .map_or(0.0, |s| s.t_s)
        .max(eq1.steps.last().map_or(0.0, |s| s.t_s))
        .max(1e-3);
    let root = BitMapBackend::new(path, EPISODE_SIZE_PX).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_error(path, e))?;
    let title = format!(
        "{policy_label} vs Eq. 1, x_d = {:.1} mm",
        policy.x_d_m * 1e3
    );
    let (head, body) = root.split_vertically(36);
    head.draw(&Text::new(title, (12, 8), (FAMILY, 24)))
        .map_err(|e| draw_error(path, e))?;
    let panels = body.split_evenly((3, 1));
    let x_range = (0.0, t_end);
    panel(
        &panels[0],
        path,
        ["position", "time (s)", "x (mm)"],
        x_range,
        &[
            (policy_label, POLICY, series(policy, |s| s.x_m * 1e3)),
            ("Eq. 1", EQ1, series(eq1, |s| s.x_m * 1e3)),
        ],
        Some(0.0),
    )?;
    panel(
        &panels[1],
        path,
        ["force", "time (s)", "F (N)"],
        x_range,
        &[
            (policy_label, POLICY, series(policy, |s| s.force_n)),
            ("Eq. 1", EQ1, series(eq1, |s| s.force_n)),
        ],
        Some(0.0),
    )?;
    panel(
        &panels[2],
        path,
        ["velocity", "time (s)", "v (mm/s)"],
        x_range,
        &[
            (policy_label, POLICY, series(policy, |s| s.v_m_s * 1e3)),
            ("Eq. 1", EQ1, series(eq1, |s| s.v_m_s * 1e3)),
        ],
        Some(0.0),
    )?;
    root.present().map_err(|e| draw_error(path, e))?;
    Ok(())
}

/// Write `path` (PNG): the training curve over episodes, the episode reward
/// and its moving average above, the greedy evaluation's `J / J_eq1` below
/// (1.0 is the Eq. 1 law).
pub fn training_figure(path: &Path, points: &[TrainingPoint]) -> Result<()> {
    register_font()?;
    let x_end = points.iter().map(|p| p.episode).max().unwrap_or(0).max(1) as f64;
    let root = BitMapBackend::new(path, TRAINING_SIZE_PX).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_error(path, e))?;
    let (top, bottom) = root.split_vertically((TRAINING_SIZE_PX.1 * 3) / 5);
    let ep = |p: &TrainingPoint| p.episode as f64;
    // Under Eq. 6 a standing step costs thousands: clamp the episode rewards
    // to the 1st percentile (or the average's low) so the curve stays readable
    // and inside its panel.
    let mut sorted: Vec<f64> = points
        .iter()
        .map(|p| p.episode_reward)
        .filter(|r| r.is_finite())
        .collect();
    sorted.sort_by(f64::total_cmp);
    let avg_low = points
        .iter()
        .map(|p| p.average_reward)
        .filter(|r| r.is_finite())
        .fold(f64::INFINITY, f64::min);
    let floor = sorted
        .get(sorted.len() / 100)
        .copied()
        .unwrap_or(f64::NEG_INFINITY)
        .min(avg_low);
    panel(
        &top,
        path,
        ["training reward", "episode", "reward"],
        (0.0, x_end),
        &[
            (
                "episode reward",
                RGBColor(160, 190, 230),
                points
                    .iter()
                    .map(|p| (ep(p), p.episode_reward.max(floor)))
                    .collect(),
            ),
            (
                "average reward",
                POLICY,
                points.iter().map(|p| (ep(p), p.average_reward)).collect(),
            ),
        ],
        None,
    )?;
    let evals: Vec<(f64, f64)> = points
        .iter()
        .filter_map(|p| p.eval_j_ratio.map(|j| (ep(p), j)))
        .collect();
    let unity = vec![(0.0, 1.0), (x_end, 1.0)];
    panel(
        &bottom,
        path,
        ["greedy evaluation", "episode", "J / J_eq1"],
        (0.0, x_end),
        &[
            ("eval J / J_eq1", RGBColor(214, 39, 40), evals),
            ("Eq. 1 law (1.0)", EQ1, unity),
        ],
        None,
    )?;
    root.present().map_err(|e| draw_error(path, e))?;
    Ok(())
}

/// Colours of the clinical figure's controllers, in order.
const CLINICAL_COLOURS: [RGBColor; 6] = [
    RGBColor(0, 0, 0),
    POLICY,
    EQ1,
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
];

/// Write `path` (PNG): clinical episodes of several controllers, three
/// stacked panels over time (min): position with the working window (mm),
/// contact pressure with the limit (mmHg), and the ischaemic load (min of
/// complete ischaemia, re-run from the recorded pressures).
pub fn clinical_figure(
    path: &Path,
    entries: &[(&str, &Rollout)],
    spec: &crate::task::ClinicalSpec,
    pressure_limit_pa: f64,
) -> Result<()> {
    register_font()?;
    let t_end_min = entries
        .iter()
        .filter_map(|(_, r)| r.steps.last().map(|s| s.t_s / 60.0))
        .fold(1e-3, f64::max);
    let root = BitMapBackend::new(path, EPISODE_SIZE_PX).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_error(path, e))?;
    let (head, body) = root.split_vertically(36);
    head.draw(&Text::new(
        format!(
            "clinical retraction: exposure {:.1} mm held {:.0} min",
            spec.exposure_m * 1e3,
            spec.hold_s / 60.0
        ),
        (12, 8),
        (FAMILY, 24),
    ))
    .map_err(|e| draw_error(path, e))?;
    let panels = body.split_evenly((3, 1));
    let colour = |i: usize| CLINICAL_COLOURS[i % CLINICAL_COLOURS.len()];
    let line = |v: f64| vec![(0.0, v), (t_end_min, v)];
    // One curve per controller of a per-step quantity, over minutes.
    let curves = |f: &dyn Fn(&crate::control::StepRecord) -> f64| -> Vec<Curve<'_>> {
        entries
            .iter()
            .enumerate()
            .map(|(i, (label, r))| {
                let pts = r.steps.iter().map(|s| (s.t_s / 60.0, f(s))).collect();
                (*label, colour(i), pts)
            })
            .collect()
    };
    let mut position = curves(&|s| s.x_m * 1e3);
    position.push((
        "working window",
        RGBColor(150, 150, 150),
        line((spec.exposure_m - spec.exposure_tolerance_m) * 1e3),
    ));
    panel(
        &panels[0],
        path,
        ["position", "time (min)", "x (mm)"],
        (0.0, t_end_min),
        &position,
        Some(0.0),
    )?;
    let mut pressure = curves(&|s| crate::tissue::pa_to_mmhg(s.pressure_pa));
    pressure.push((
        "limit",
        RGBColor(150, 150, 150),
        line(crate::tissue::pa_to_mmhg(pressure_limit_pa)),
    ));
    panel(
        &panels[1],
        path,
        ["contact pressure", "time (min)", "P (mmHg)"],
        (0.0, t_end_min),
        &pressure,
        Some(0.0),
    )?;
    let load: Vec<Curve<'_>> = entries
        .iter()
        .enumerate()
        .map(|(i, (label, r))| {
            let states = crate::ischaemia::IschaemiaState::replay(
                &spec.ischaemia,
                r.steps.iter().map(|s| (s.t_s, s.pressure_pa)),
            );
            let pts = r
                .steps
                .iter()
                .zip(&states)
                .map(|(s, st)| (s.t_s / 60.0, st.load()))
                .collect();
            (*label, colour(i), pts)
        })
        .collect();
    panel(
        &panels[2],
        path,
        ["ischaemic load", "time (min)", "load (min)"],
        (0.0, t_end_min),
        &load,
        Some(0.0),
    )?;
    root.present().map_err(|e| draw_error(path, e))?;
    Ok(())
}
