//! The typed report of an evaluation (`eval --json` is it serialised):
//! one episode's figures ([`EpisodeReport`]) or many episodes' aggregate
//! ([`AggregateReport`]), and what `J_ratio` compares with ([`Ratio`]).

use serde::Serialize;

use super::episodes::{map_config, shield_certifies};
use super::{ControllerKind, EvaluatedEpisode, RegionHarms};
use crate::env::Env;
/// What `J_ratio` compares with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ratio {
    /// `J / J_eq1`: the seed's and the clinical tasks, for a controller
    /// other than Eq. 1.
    Eq1,
    /// None: the controller is Eq. 1 itself.
    Itself,
    /// None: Eq. 1 is no yardstick of the task (surgery).
    NotOnTask,
}

impl Ratio {
    /// The ratio a report of `kind` on `task` gives.
    pub fn of(kind: ControllerKind, task: &crate::task::Task) -> Self {
        if task.clinical.and_then(|c| c.surgery).is_some() {
            Ratio::NotOnTask
        } else if kind == ControllerKind::Eq1 {
            Ratio::Itself
        } else {
            Ratio::Eq1
        }
    }

    /// `j / j_eq1`, or None where there is no ratio.
    pub fn value(self, j: f64, j_eq1: f64) -> Option<f64> {
        (self == Ratio::Eq1).then(|| j / j_eq1)
    }
}

/// The report of an evaluation: one episode's figures, or the aggregate of
/// many, with the controller's name and what `J_ratio` compares with. Its
/// JSON (`eval --json`) is this type serialised; SI units, pressures also
/// in mmHg; a figure that does not apply is null.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    /// The controller's name in `--controller`.
    pub controller: String,
    /// What `J_ratio` compares with, in words.
    #[serde(rename = "J_ratio_reference")]
    pub j_ratio_reference: &'static str,
    /// The figures.
    #[serde(flatten)]
    pub body: ReportBody,
}

/// One episode's figures or many episodes' aggregate.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum ReportBody {
    /// One episode.
    Episode(Box<EpisodeReport>),
    /// More than one.
    Aggregate(Box<AggregateReport>),
}

impl Report {
    /// The report of `results`, run with `controller` in `env`.
    pub fn new(controller: ControllerKind, results: &[EvaluatedEpisode], env: &dyn Env) -> Self {
        let ratio = Ratio::of(controller, env.task());
        let body = if let [one] = results {
            ReportBody::Episode(Box::new(EpisodeReport::new(one, env, ratio)))
        } else {
            ReportBody::Aggregate(Box::new(AggregateReport::new(results, env.task(), ratio)))
        };
        Report {
            controller: controller.name(),
            j_ratio_reference: ratio.reference(),
            body,
        }
    }
}

impl Ratio {
    /// What the ratio compares with, in words.
    pub fn reference(self) -> &'static str {
        match self {
            Ratio::Eq1 => "J / J_eq1: the seed's Eq. 1 law on the same seed",
            Ratio::Itself => {
                "none: the controller is Eq. 1, the reference itself (J_ratio is null)"
            }
            Ratio::NotOnTask => {
                "none: Eq. 1 is no yardstick of the surgery task (J_ratio is null); \
                 compare controllers with `neuroretract bench`"
            }
        }
    }
}

/// The contact map's figures of a report ([`crate::pressure_map`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MapFigures {
    /// The worst cell's pressure, Pa.
    #[serde(rename = "peak_cell_pressure_Pa")]
    pub peak_cell_pressure_pa: f64,
    /// The same, mmHg.
    #[serde(rename = "peak_cell_pressure_mmHg")]
    pub peak_cell_pressure_mmhg: f64,
    /// The blade's mean pressure when the worst cell was reached, Pa.
    #[serde(rename = "mean_pressure_Pa")]
    pub mean_pressure_pa: f64,
    /// The worst cell's pressure over the mean.
    pub map_peak_over_mean: f64,
    /// The map's cell side, m.
    pub map_cell_m: f64,
    /// The map's cells across and along the blade.
    pub map_cells: (usize, usize),
    /// What the shield certifies: `mean` or `peak_cell`.
    pub shield_certifies: &'static str,
}

impl MapFigures {
    fn new(worst: &crate::pressure_map::WorstCell, task: &crate::task::Task) -> Self {
        let cfg = map_config(task);
        MapFigures {
            peak_cell_pressure_pa: worst.peak_cell_pa,
            peak_cell_pressure_mmhg: crate::tissue::pa_to_mmhg(worst.peak_cell_pa),
            mean_pressure_pa: worst.mean_pa,
            map_peak_over_mean: worst.peak_over_mean,
            map_cell_m: cfg.cell_m,
            map_cells: cfg.cells(),
            shield_certifies: shield_certifies(task),
        }
    }
}

/// One episode's report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EpisodeReport {
    /// The target, m.
    pub x_d: f64,
    /// The cost.
    #[serde(rename = "J")]
    pub j: f64,
    /// Eq. 1's cost on the same seed.
    #[serde(rename = "J_eq1")]
    pub j_eq1: f64,
    /// `J / J_eq1`, where it applies ([`Ratio`]).
    #[serde(rename = "J_ratio")]
    pub j_ratio: Option<f64>,
    /// The closed-form optimum's cost on the nominal tissue.
    #[serde(rename = "J_star")]
    pub j_star: f64,
    /// The DP optimum (`--dp-gap`) or the clinical reference optimum.
    #[serde(rename = "J_opt")]
    pub j_opt: Option<f64>,
    /// Where the blade ended, m.
    pub x_end: f64,
    /// The task's success.
    pub success: bool,
    /// Why the episode ended early, if it did.
    pub termination: Option<crate::task::Termination>,
    /// Largest force, N.
    #[serde(rename = "peak_force_N")]
    pub peak_force_n: f64,
    /// Largest mean contact pressure, Pa.
    #[serde(rename = "peak_pressure_Pa")]
    pub peak_pressure_pa: f64,
    /// The same, mmHg.
    #[serde(rename = "peak_pressure_mmHg")]
    pub peak_pressure_mmhg: f64,
    /// The contact map's figures.
    #[serde(flatten)]
    pub map: MapFigures,
    /// The sum of the rewards.
    pub episode_return: f64,
    /// Steps run.
    pub steps: usize,
    /// Non-finite actions replaced by a stop.
    pub nan_actions: usize,
    /// Steps the shield changed.
    pub shield_interventions: usize,
    /// Steps the shield retreated.
    pub shield_retreats: usize,
    /// Steps over the pressure limit.
    pub limit_breaches: u64,
    /// The environment faulted.
    pub faulted: bool,
    /// Wall time of the controller's episode, s.
    pub wall_s: f64,
    /// Clinical tasks: the harm of the worst region under the blade.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub worst_region: Option<EpisodeRegion>,
    /// Clinical tasks: the books.
    #[serde(flatten)]
    pub clinical: Option<EpisodeClinical>,
    /// The arm: its tracking.
    #[serde(flatten)]
    pub arm: Option<ArmFigures>,
}

/// One episode's worst region under the blade.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct EpisodeRegion {
    /// Its peak ischaemic load, min.
    pub peak_ischaemic_load: f64,
    /// Its infarct probability.
    pub infarct_probability: f64,
    /// Its longest stretch of low perfusion, s.
    pub longest_low_rpp_s: f64,
    /// Surgery: the human criterion on it, 0 or 1.
    pub infarct_criterion: Option<f64>,
    /// One cell is the peak at every depth.
    pub one_peak_cell: bool,
}

/// One clinical episode's books ([`crate::env::ClinicalOutcome`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct EpisodeClinical {
    /// Ischaemic dose, min.
    pub ischaemic_dose: f64,
    /// Peak ischaemic load, min.
    pub peak_ischaemic_load: f64,
    /// Infarct probability.
    pub infarct_probability: f64,
    /// The probability is at least one half.
    pub injury: bool,
    /// Time the exposure was short of the demand, s.
    pub lost_time_s: f64,
    /// Time the exposure was held, s.
    pub work_s: f64,
    /// Releases.
    pub releases: usize,
    /// Time the surgeon demanded the exposure, s.
    pub demand_s: f64,
    /// Longest stretch of low perfusion, s.
    pub longest_low_rpp_s: f64,
    /// Surgery: the human infarct criterion, 0 or 1.
    pub infarct_criterion: f64,
}

/// The arm's tracking of one episode ([`crate::env::ArmEpisodeStats`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ArmFigures {
    /// RMS of measured minus commanded blade speed, mm/s.
    pub track_rms_mm_s: f64,
    /// Largest distance of the blade from the retraction line, mm.
    pub lateral_max_mm: f64,
    /// Largest orientation error, degrees.
    pub orientation_max_deg: f64,
    /// Relative error of the force sensor.
    pub force_sensor_err_rel: f64,
    /// Largest gap between the blade and the fold, mm.
    pub fold_gap_max_mm: f64,
}

impl EpisodeReport {
    fn new(e: &EvaluatedEpisode, env: &dyn Env, ratio: Ratio) -> Self {
        let r = &e.rollout;
        EpisodeReport {
            x_d: r.x_d_m,
            j: r.j,
            j_eq1: e.eq1.j,
            j_ratio: ratio.value(r.j, e.eq1.j),
            j_star: env.core().j_star(),
            j_opt: e.j_opt,
            x_end: r.x_end_m,
            success: r.success,
            termination: r.termination,
            peak_force_n: r.peak_force_n,
            peak_pressure_pa: r.peak_pressure_pa,
            peak_pressure_mmhg: crate::tissue::pa_to_mmhg(r.peak_pressure_pa),
            map: MapFigures::new(&e.worst_cell, env.task()),
            episode_return: r.episode_return,
            steps: r.steps.len(),
            nan_actions: r.nan_actions,
            shield_interventions: r.interventions,
            shield_retreats: r.shield_retreats,
            limit_breaches: r.limit_breaches,
            faulted: r.faulted,
            wall_s: e.wall_s,
            worst_region: e.region_harm.map(|h| EpisodeRegion {
                peak_ischaemic_load: h.worst.peak_load_min,
                infarct_probability: h.worst.infarct_probability,
                longest_low_rpp_s: h.worst.longest_low_rpp_s,
                infarct_criterion: h.worst_infarct_criterion,
                one_peak_cell: h.one_peak_cell,
            }),
            clinical: r.clinical.as_ref().map(|c| EpisodeClinical {
                ischaemic_dose: c.ischaemic_dose_min,
                peak_ischaemic_load: c.peak_load_min,
                infarct_probability: c.infarct_probability,
                injury: c.injury,
                lost_time_s: c.lost_time_s,
                work_s: c.work_s,
                releases: c.releases,
                demand_s: c.demand_s,
                longest_low_rpp_s: c.longest_low_rpp_s,
                infarct_criterion: c.infarct_criterion,
            }),
            arm: e.arm.map(|st| ArmFigures {
                track_rms_mm_s: st.track_rms_mm_s,
                lateral_max_mm: st.lateral_max_mm,
                orientation_max_deg: st.orientation_max_deg,
                force_sensor_err_rel: st.force_sensor_err_rel,
                fold_gap_max_mm: st.fold_gap_max_mm,
            }),
        }
    }
}

/// Many episodes' report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AggregateReport {
    /// Episodes run.
    pub episodes: usize,
    /// Mean cost.
    #[serde(rename = "J_mean")]
    pub j_mean: f64,
    /// 5th percentile of the cost.
    #[serde(rename = "J_p05")]
    pub j_p05: f64,
    /// Median cost.
    #[serde(rename = "J_p50")]
    pub j_p50: f64,
    /// 95th percentile of the cost.
    #[serde(rename = "J_p95")]
    pub j_p95: f64,
    /// Fraction of successes.
    pub success_rate: f64,
    /// Eq. 1's fraction of successes on the same seeds.
    pub eq1_success_rate: f64,
    /// The median of `J / J_eq1`, where it applies.
    #[serde(rename = "J_ratio")]
    pub j_ratio: Option<f64>,
    /// Its 5th percentile.
    #[serde(rename = "J_ratio_p05")]
    pub j_ratio_p05: Option<f64>,
    /// Its median.
    #[serde(rename = "J_ratio_p50")]
    pub j_ratio_p50: Option<f64>,
    /// Its 95th percentile.
    #[serde(rename = "J_ratio_p95")]
    pub j_ratio_p95: Option<f64>,
    /// Its largest value.
    #[serde(rename = "J_ratio_max")]
    pub j_ratio_max: Option<f64>,
    /// Fraction of episodes cheaper than Eq. 1's.
    pub beats_eq1_fraction: f64,
    /// Median of `J / J_opt` over the episodes with an optimum.
    #[serde(rename = "J_over_J_opt_p50")]
    pub j_over_j_opt_p50: Option<f64>,
    /// Its 95th percentile.
    #[serde(rename = "J_over_J_opt_p95")]
    pub j_over_j_opt_p95: Option<f64>,
    /// Episodes with an optimum.
    pub dp_episodes: usize,
    /// Largest mean contact pressure, Pa.
    #[serde(rename = "peak_pressure_Pa")]
    pub peak_pressure_pa: f64,
    /// The same, mmHg.
    #[serde(rename = "peak_pressure_mmHg")]
    pub peak_pressure_mmhg: f64,
    /// The task's pressure limit, Pa.
    #[serde(rename = "pressure_limit_Pa")]
    pub pressure_limit_pa: f64,
    /// The contact map's figures of the worst episode.
    #[serde(flatten)]
    pub map: MapFigures,
    /// Episodes whose mean pressure passed the limit.
    pub over_pressure_limit_episodes: usize,
    /// Episodes whose worst cell passed the limit.
    pub peak_cell_over_limit_episodes: usize,
    /// Steps the shield changed, all episodes.
    pub shield_interventions: usize,
    /// Steps the shield retreated, all episodes.
    pub shield_retreats: usize,
    /// Steps over the limit, all episodes.
    pub limit_breaches: u64,
    /// Non-finite actions, all episodes.
    pub nan_actions: usize,
    /// Episodes whose environment faulted.
    pub faulted_episodes: usize,
    /// Wall time of the controller's episodes, s.
    pub wall_s: f64,
    /// Clinical tasks: the books.
    #[serde(flatten)]
    pub clinical: Option<AggregateClinical>,
}

/// Many clinical episodes' books.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AggregateClinical {
    /// 5th percentile of `J` over the best successful baseline's (Eq. 1,
    /// pressure PI, practice) on the same patient.
    #[serde(rename = "J_over_best_baseline_p05")]
    pub j_over_best_baseline_p05: Option<f64>,
    /// Its median.
    #[serde(rename = "J_over_best_baseline_p50")]
    pub j_over_best_baseline_p50: Option<f64>,
    /// Its 95th percentile.
    #[serde(rename = "J_over_best_baseline_p95")]
    pub j_over_best_baseline_p95: Option<f64>,
    /// Patients on which some baseline succeeds.
    pub baseline_episodes: usize,
    /// The worst region under the blade.
    pub worst_region: AggregateRegion,
    /// Patients whose fully relaxed pressure at the window's lower edge is
    /// within the limit.
    pub relaxed_openable_episodes: usize,
    /// The fraction of successes among them.
    pub success_rate_relaxed_openable: f64,
    /// Fraction of patients cheaper than the best baseline.
    pub beats_best_baseline_fraction: f64,
    /// Fraction of patients injured.
    pub injury_rate: f64,
    /// Mean lost time, s.
    pub lost_time_s_mean: f64,
    /// Surgery: the fraction meeting the human infarct criterion.
    pub infarct_criterion_rate: f64,
    /// Longest stretch of low perfusion, s.
    pub longest_low_rpp_s_max: f64,
    /// Mean releases.
    pub releases_mean: f64,
    /// Steps with a non-finite depth or pressure.
    pub nan_steps: usize,
}

/// Many episodes' worst regions.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct AggregateRegion {
    /// Mean infarct probability.
    pub infarct_probability_mean: f64,
    /// Fraction with a probability of at least one half.
    pub injury_rate: f64,
    /// Surgery: fraction meeting the human criterion.
    pub infarct_criterion_rate: f64,
    /// Longest stretch of low perfusion, s.
    pub longest_low_rpp_s_max: f64,
    /// Episodes with one peak cell at every depth.
    pub one_peak_cell_episodes: usize,
}

/// The value at quantile `p` of `v` ([`crate::stats::percentile`]), None
/// when empty.
fn percentile(v: &[f64], p: f64) -> Option<f64> {
    (!v.is_empty()).then(|| crate::stats::percentile(v, p))
}

impl AggregateReport {
    fn new(results: &[EvaluatedEpisode], task: &crate::task::Task, ratio: Ratio) -> Self {
        let pressure_limit_pa = task.pressure_limit_pa;
        let n = results.len() as f64;
        let sorted = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v
        };
        let ratios = sorted(
            results
                .iter()
                .filter_map(|e| ratio.value(e.rollout.j, e.eq1.j))
                .collect(),
        );
        let gaps = sorted(
            results
                .iter()
                .filter_map(|e| e.j_opt.map(|o| e.rollout.j / o))
                .collect(),
        );
        let js = sorted(results.iter().map(|e| e.rollout.j).collect());
        let peak = results
            .iter()
            .map(|e| e.rollout.peak_pressure_pa)
            .fold(0.0, f64::max);
        let worst = results.iter().map(|e| e.worst_cell).fold(
            crate::pressure_map::WorstCell::default(),
            |a, b| {
                if b.peak_cell_pa > a.peak_cell_pa {
                    b
                } else {
                    a
                }
            },
        );
        let count = |f: &dyn Fn(&EvaluatedEpisode) -> bool| results.iter().filter(|e| f(e)).count();
        let quantile = |v: &[f64], p: f64| percentile(v, p).unwrap_or(f64::NAN);
        AggregateReport {
            episodes: results.len(),
            j_mean: js.iter().sum::<f64>() / n,
            j_p05: quantile(&js, 0.05),
            j_p50: quantile(&js, 0.5),
            j_p95: quantile(&js, 0.95),
            success_rate: count(&|e| e.rollout.success) as f64 / n,
            eq1_success_rate: count(&|e| e.eq1.success) as f64 / n,
            j_ratio: percentile(&ratios, 0.5),
            j_ratio_p05: percentile(&ratios, 0.05),
            j_ratio_p50: percentile(&ratios, 0.5),
            j_ratio_p95: percentile(&ratios, 0.95),
            j_ratio_max: ratios.last().copied(),
            beats_eq1_fraction: count(&|e| e.rollout.j < e.eq1.j) as f64 / n,
            j_over_j_opt_p50: percentile(&gaps, 0.5),
            j_over_j_opt_p95: percentile(&gaps, 0.95),
            dp_episodes: gaps.len(),
            peak_pressure_pa: peak,
            peak_pressure_mmhg: crate::tissue::pa_to_mmhg(peak),
            pressure_limit_pa,
            map: MapFigures::new(&worst, task),
            over_pressure_limit_episodes: count(&|e| {
                e.rollout.peak_pressure_pa > pressure_limit_pa
            }),
            peak_cell_over_limit_episodes: count(&|e| {
                e.worst_cell.peak_cell_pa > pressure_limit_pa
            }),
            shield_interventions: results.iter().map(|e| e.rollout.interventions).sum(),
            shield_retreats: results.iter().map(|e| e.rollout.shield_retreats).sum(),
            limit_breaches: results.iter().map(|e| e.rollout.limit_breaches).sum(),
            nan_actions: results.iter().map(|e| e.rollout.nan_actions).sum(),
            faulted_episodes: count(&|e| e.rollout.faulted),
            wall_s: results.iter().map(|e| e.wall_s).sum(),
            clinical: AggregateClinical::new(results),
        }
    }
}

impl AggregateClinical {
    /// None when no episode is clinical.
    fn new(results: &[EvaluatedEpisode]) -> Option<Self> {
        let clinical: Vec<&crate::env::ClinicalOutcome> = results
            .iter()
            .filter_map(|e| e.rollout.clinical.as_ref())
            .collect();
        if clinical.is_empty() {
            return None;
        }
        let m = clinical.len() as f64;
        let mut over_baseline: Vec<f64> = results
            .iter()
            // Only patients on which some baseline succeeds have a yardstick.
            .filter_map(|e| {
                e.best_baseline_j
                    .filter(|b| b.is_finite())
                    .map(|b| e.rollout.j / b)
            })
            .collect();
        over_baseline.sort_by(f64::total_cmp);
        let harms: Vec<&RegionHarms> = results
            .iter()
            .filter_map(|e| e.region_harm.as_ref())
            .collect();
        let h = harms.len().max(1) as f64;
        let openable: Vec<&EvaluatedEpisode> = results
            .iter()
            .filter(|e| e.relaxed_openable == Some(true))
            .collect();
        Some(AggregateClinical {
            j_over_best_baseline_p05: percentile(&over_baseline, 0.05),
            j_over_best_baseline_p50: percentile(&over_baseline, 0.5),
            j_over_best_baseline_p95: percentile(&over_baseline, 0.95),
            baseline_episodes: over_baseline.len(),
            worst_region: AggregateRegion {
                infarct_probability_mean: harms
                    .iter()
                    .map(|r| r.worst.infarct_probability)
                    .sum::<f64>()
                    / h,
                injury_rate: harms
                    .iter()
                    .filter(|r| r.worst.infarct_probability >= 0.5)
                    .count() as f64
                    / h,
                infarct_criterion_rate: harms
                    .iter()
                    .filter_map(|r| r.worst_infarct_criterion)
                    .sum::<f64>()
                    / h,
                longest_low_rpp_s_max: harms
                    .iter()
                    .map(|r| r.worst.longest_low_rpp_s)
                    .fold(0.0, f64::max),
                one_peak_cell_episodes: harms.iter().filter(|r| r.one_peak_cell).count(),
            },
            relaxed_openable_episodes: openable.len(),
            success_rate_relaxed_openable: openable.iter().filter(|e| e.rollout.success).count()
                as f64
                / openable.len().max(1) as f64,
            beats_best_baseline_fraction: over_baseline.iter().filter(|r| **r < 1.0).count() as f64
                / m,
            injury_rate: clinical.iter().filter(|c| c.injury).count() as f64 / m,
            lost_time_s_mean: clinical.iter().map(|c| c.lost_time_s).sum::<f64>() / m,
            infarct_criterion_rate: clinical.iter().map(|c| c.infarct_criterion).sum::<f64>() / m,
            longest_low_rpp_s_max: clinical
                .iter()
                .map(|c| c.longest_low_rpp_s)
                .fold(0.0, f64::max),
            releases_mean: clinical.iter().map(|c| c.releases as f64).sum::<f64>() / m,
            nan_steps: results
                .iter()
                .flat_map(|e| &e.rollout.steps)
                .filter(|s| !(s.x_m.is_finite() && s.pressure_pa.is_finite()))
                .count(),
        })
    }
}
