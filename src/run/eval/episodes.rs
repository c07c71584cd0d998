//! The episodes of an evaluation: each of the controller's beside the
//! Eq. 1 law's on the same seed, with the figures only a whole episode
//! gives (the worst cell under the blade, the harm by region, the
//! baselines on the same patient).

use std::time::Instant;

use crate::control::{
    optimum, rollout, ClinicalGeometry, Controller, DpGrid, Eq1, PressureRegulator, Rollout,
    Schedule,
};
use crate::env::{ArmEpisodeStats, Env};

/// One evaluated episode beside the Eq. 1 law on the same environment.
#[derive(Debug, Clone)]
pub struct EvaluatedEpisode {
    /// The controller's episode.
    pub rollout: Rollout,
    /// The Eq. 1 law's episode with the same seed.
    pub eq1: Rollout,
    /// The arm's 3D frames of both episodes, when filmed (recording an arm).
    pub frames: Option<(Vec<crate::record::Frame>, Vec<crate::record::Frame>)>,
    /// Time spent stepping the controller's episode, s.
    pub wall_s: f64,
    /// The DP optimum on this episode's tissue, if asked and applicable.
    pub j_opt: Option<f64>,
    /// The arm's tracking of the controller's episode (arm only).
    pub arm: Option<ArmEpisodeStats>,
    /// Clinical tasks: the best successful `J` of the tuned baselines (Eq. 1,
    /// pressure PI, practice) on the same seed (the same patient).
    pub best_baseline_j: Option<f64>,
    /// Clinical tasks: whether this patient's fully relaxed pressure at the
    /// working window's lower edge is within the limit
    /// ([`crate::tissue::Tissue::relaxed_pressure_pa`]). When it is not, no controller
    /// that only advances can hold the exposure for ever under the limit.
    pub relaxed_openable: Option<bool>,
    /// The controller's episode's worst cell under the blade
    /// ([`crate::pressure_map`]): the map of this episode's tissue at the
    /// default resolution, scaled to the lumped pressure at every step.
    pub worst_cell: crate::pressure_map::WorstCell,
    /// Clinical tasks: the harm of the worst region under the blade (the
    /// blade's mean pressure is the books', in `rollout.clinical`).
    pub region_harm: Option<RegionHarms>,
}

/// An episode's harm under the blade by region ([`crate::ischaemia::worst_region_harm`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RegionHarms {
    /// The worst region (the peak cell's pressure at every step).
    pub worst: crate::ischaemia::RegionHarm,
    /// One cell is the peak at every depth: `worst` is that cell's harm
    /// (otherwise an upper bound over cells).
    pub one_peak_cell: bool,
    /// Surgery: the human criterion on the worst region (its longest low
    /// stretch past the patient's own limit): 0 or 1.
    pub worst_infarct_criterion: Option<f64>,
}

/// The contact map `eval` reports on: the defaults, on the shield's cells
/// when it certifies the peak cell, else on the harm's when the books score
/// the worst region.
pub(super) fn map_config(task: &crate::task::Task) -> crate::pressure_map::MapConfig {
    let default = crate::pressure_map::MapConfig::default();
    let cell_m = task
        .shield
        .peak_cell_m
        .or(task.clinical.and_then(|c| c.harm_cell_m))
        .unwrap_or(default.cell_m);
    crate::pressure_map::MapConfig { cell_m, ..default }
}

/// What the shield certifies: `mean` (the blade's mean pressure) or
/// `peak_cell` (the contact map's, `task.shield.peak_cell_m`).
pub(super) fn shield_certifies(task: &crate::task::Task) -> &'static str {
    if task.shield.peak_cell_m.is_some() {
        "peak_cell"
    } else {
        "mean"
    }
}

/// Depths of the per-episode table of the map's peak-to-mean ratio.
const MAP_TABLE_DEPTHS: usize = 8;

/// The worst cell of `r` on `tissue` with the default map, and on a
/// clinical task the harm by region (`env` after the episode: its books'
/// ischaemia parameters and procedure).
fn episode_worst_cell(
    tissue: &crate::tissue::Tissue,
    r: &Rollout,
    env: &dyn Env,
) -> (crate::pressure_map::WorstCell, Option<RegionHarms>) {
    use crate::ischaemia::worst_region_harm;
    use crate::pressure_map::{worst_cell, RatioTable, WorstCell};
    let max_x = r.steps.iter().map(|s| s.x_m).fold(0.0, f64::max);
    let cfg = map_config(env.task());
    // With the tilt control the episode's own records hold the map at the
    // blade's tilt on the fold (its peak cell at each step's end): the
    // figures are read from them, on a ratio of 1.
    let tilted = r.steps.iter().any(|s| s.peak_cell_pa.is_some());
    let peak_of = |s: &crate::control::StepRecord| s.peak_cell_pa.unwrap_or(s.pressure_pa);
    let table =
        (max_x > 0.0 && !tilted).then(|| RatioTable::new(tissue, &cfg, max_x, MAP_TABLE_DEPTHS));
    let cell = if tilted {
        r.steps
            .iter()
            .filter(|s| s.x_m > 0.0 && s.pressure_pa > 0.0)
            .fold(WorstCell::default(), |w, s| {
                let peak = peak_of(s);
                if peak > w.peak_cell_pa {
                    WorstCell {
                        peak_cell_pa: peak,
                        mean_pa: s.pressure_pa,
                        peak_over_mean: peak / s.pressure_pa,
                        depth_m: s.x_m,
                    }
                } else {
                    w
                }
            })
    } else {
        table.as_ref().map_or_else(Default::default, |t| {
            worst_cell(t, r.steps.iter().map(|s| (s.x_m, s.peak_pressure_pa)))
        })
    };
    let core = env.core();
    let region = core.ischaemia_params().map(|params| {
        let procedure = core.procedure();
        let threshold = core.task().clinical.and_then(|c| c.surgery).map_or(
            crate::task::SurgerySpec::default().rpp_threshold_mmhg,
            |s| s.rpp_threshold_mmhg,
        );
        let arterial_mmhg =
            |t: f64| procedure.map_or(params.mean_arterial_mmhg, |p| p.mean_arterial_mmhg(t));
        // Without the tilt control `peak_of` is the step's pressure.
        let steps = r.steps.iter().map(|s| (s.t_s, s.x_m, peak_of(s)));
        let uniform = RatioTable::uniform(&cfg);
        let table = table.as_ref().unwrap_or(&uniform);
        let worst = worst_region_harm(
            |x_m, p_pa| table.peak_cell_pa(x_m, p_pa),
            &params,
            arterial_mmhg,
            threshold,
            steps,
        );
        RegionHarms {
            worst,
            // A tilted blade's peak moves between cells.
            one_peak_cell: !tilted && table.one_peak_cell(),
            worst_infarct_criterion: procedure
                .map(|p| f64::from(u8::from(worst.longest_low_rpp_s > p.rpp_duration_s))),
        }
    });
    (cell, region)
}

/// One episode of `controller` on `seed`, filmed in 3D when `film` and
/// `env` is the arm co-simulation.
fn run_episode(
    env: &mut dyn Env,
    controller: &mut dyn Controller,
    seed: u64,
    film: bool,
) -> (Rollout, Option<Vec<crate::record::Frame>>) {
    match env.as_arm_mut().filter(|_| film) {
        Some(arm) => {
            let (r, frames) = crate::record::filmed_rollout(arm, controller, seed, None);
            (r, Some(frames))
        }
        None => (rollout(env, controller, seed), None),
    }
}

/// The most episodes one `eval` runs (`--episodes`).
pub const MAX_EPISODES: u64 = 10_000;

/// Episodes of an arm evaluation whose 3D frames a recording keeps (the
/// others are recorded as time series only).
pub const FILMED_EPISODES: u64 = 10;

/// Run `controller` and the Eq. 1 law for `episodes` seeds (in the arm
/// co-simulation the first [`FILMED_EPISODES`] filmed in 3D when `film`).
#[allow(clippy::too_many_arguments)]
pub fn evaluate(
    env: &mut dyn Env,
    controller: &mut dyn Controller,
    first_seed: u64,
    episodes: u64,
    dp_gap: bool,
    clinical_j_opt: Option<f64>,
    area_m2: f64,
    film: bool,
) -> Vec<EvaluatedEpisode> {
    let task = env.task().clone();
    (0..episodes)
        .map(|k| {
            let seed = first_seed.wrapping_add(k);
            let start = Instant::now();
            // Filmed in the arm when recording (the 3D frames of both runs),
            // the first `FILMED_EPISODES` only: frames are kept in memory.
            let film = film && k < FILMED_EPISODES;
            let (r, r_frames) = run_episode(env, controller, seed, film);
            let wall_s = start.elapsed().as_secs_f64();
            let arm = env.arm_stats();
            let (worst_cell, region_harm) = {
                let nominal = env.core().nominal_tissue().clone();
                episode_worst_cell(env.tissue().unwrap_or(&nominal), &r, &*env)
            };
            let (eq1, eq1_frames) = run_episode(env, &mut Eq1::for_task(&task), seed, film);
            let j_opt = if task.clinical.is_some() {
                clinical_j_opt
            } else {
                (dp_gap && env.tissue().is_some_and(|t| t.viscoelastic.is_none())).then(|| {
                    optimum(&task, env.tissue().unwrap(), r.x_d_m, DpGrid::default()).j_opt
                })
            };
            // Only an aggregate reports it: one episode skips the baselines.
            let best_baseline_j = ClinicalGeometry::of(&task, area_m2)
                .filter(|_| episodes > 1)
                .map(|g| {
                    let horizon_s = task.horizon_steps as f64 * task.ts_s;
                    let pi = rollout(env, &mut PressureRegulator::tuned(g), seed);
                    let practice = rollout(env, &mut Schedule::practice_tuned(g, horizon_s), seed);
                    [&eq1, &pi, &practice]
                        .iter()
                        .filter(|b| b.success)
                        .map(|b| b.j)
                        .fold(f64::INFINITY, f64::min)
                });
            let relaxed_openable = task.clinical.as_ref().zip(env.tissue()).map(|(c, t)| {
                t.relaxed_pressure_pa(c.exposure_m - c.exposure_tolerance_m)
                    <= task.pressure_limit_pa
            });
            EvaluatedEpisode {
                rollout: r,
                eq1,
                frames: r_frames.zip(eq1_frames),
                wall_s,
                j_opt,
                arm,
                best_baseline_j,
                relaxed_openable,
                worst_cell,
                region_harm,
            }
        })
        .collect()
}
