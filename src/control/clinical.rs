//! Controllers for the clinical task ([`crate::task::ClinicalSpec`]): the
//! baselines a controls engineer and a surgeon would use, and the release
//! schedule family the reference optimum is searched over.
//!
//! Every controller here reads only what a robot knows: the sensed
//! displacement and force in the observation, and its own clock.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{rollout, Controller, Rollout};
use crate::env::{Env, Obs};
use crate::task::Task;
use crate::tissue::PA_PER_MMHG;

/// An opening pressure at or above this rides the limit (the shield caps
/// each step), Pa: 19.99 mmHg.
const OPEN_AT_THE_LIMIT_PA: f64 = 19.99 * PA_PER_MMHG;

/// What a clinical controller needs from the task: the exposure, the
/// control period and the speed limit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClinicalGeometry {
    /// Working exposure, m.
    pub exposure_m: f64,
    /// Control period, s.
    pub ts_s: f64,
    /// Largest blade speed, m/s.
    pub v_max_m_s: f64,
    /// Blade contact area, m^2 (pressure = force / area).
    pub area_m2: f64,
}

impl ClinicalGeometry {
    /// The geometry of a clinical `task` with blade area `area_m2`; None for
    /// the seed's tasks.
    pub fn of(task: &Task, area_m2: f64) -> Option<Self> {
        task.clinical.map(|c| Self {
            exposure_m: c.exposure_m,
            ts_s: task.ts_s,
            v_max_m_s: task.v_max_m_s,
            area_m2,
        })
    }

    /// The speed that stops the blade at the exposure within one period, m/s.
    fn speed_to_exposure(&self, x_m: f64) -> f64 {
        (self.exposure_m - x_m) / self.ts_s
    }
}

/// PI regulation of the sensed contact pressure to a set point below the
/// limit while opening, then hold at the exposure (what a controls engineer
/// builds first). Never releases.
#[derive(Clone, Debug, PartialEq)]
pub struct PressureRegulator {
    /// Geometry.
    pub geometry: ClinicalGeometry,
    /// Pressure set point, Pa.
    pub setpoint_pa: f64,
    /// Proportional gain, (m/s) per Pa.
    pub kp_m_s_per_pa: f64,
    /// Integral gain, (m/s) per (Pa s).
    pub ki_m_s_per_pa_s: f64,
    integral_pa_s: f64,
}

impl PressureRegulator {
    /// The regulator with the tuned defaults ([`PressureRegulator::TUNED`]).
    pub fn tuned(geometry: ClinicalGeometry) -> Self {
        let (set_mmhg, kp, ki) = Self::TUNED;
        Self::new(geometry, set_mmhg * PA_PER_MMHG, kp, ki)
    }

    /// Set point (mmHg), kp and ki found by `cargo run --release -p
    /// experiments -- clinical_baselines` on the nominal `clinical` tissue
    /// (its sweep grid is in that experiment, every point in
    /// `docs/results/clinical.md`; `tests/spec/clinical.rs` re-checks the best
    /// of a coarse grid).
    pub const TUNED: (f64, f64, f64) = (20.0, 1e-6, 0.0);

    /// A regulator to `setpoint_pa` with gains `kp`, `ki`.
    pub fn new(geometry: ClinicalGeometry, setpoint_pa: f64, kp: f64, ki: f64) -> Self {
        Self {
            geometry,
            setpoint_pa,
            kp_m_s_per_pa: kp,
            ki_m_s_per_pa_s: ki,
            integral_pa_s: 0.0,
        }
    }
}

impl Controller for PressureRegulator {
    fn act(&mut self, obs: &Obs) -> f64 {
        let g = &self.geometry;
        let p = obs.force_n / g.area_m2;
        let e = self.setpoint_pa - p;
        let v_max = g.v_max_m_s;
        let v = self.kp_m_s_per_pa * e + self.ki_m_s_per_pa_s * self.integral_pa_s;
        // Anti-windup: integrate only while the output is not saturated.
        if v.abs() < v_max {
            self.integral_pa_s += e * g.ts_s;
        }
        // Open, never past the exposure; at the exposure hold (no release).
        v.clamp(0.0, v_max)
            .min(g.speed_to_exposure(obs.x_m).max(0.0))
    }
    fn reset(&mut self) {
        self.integral_pa_s = 0.0;
    }
}

/// One release of a [`Schedule`]: at `start_s` into the episode, back the
/// blade off by `depth_m` for `duration_s`, then re-open.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Release {
    /// When the release starts, s from the episode start.
    pub start_s: f64,
    /// How long the blade stays backed off (from the start of the release), s.
    pub duration_s: f64,
}

/// Open by riding a pressure set point, hold at the exposure, release at
/// given times by a given depth, and re-open the same way: the family the
/// reference optimum is searched over. Accepted practice (slow opening,
/// release every 5 min) and the pressure regulator are members of it or
/// close to it.
#[derive(Clone, Debug, PartialEq)]
pub struct Schedule {
    /// Geometry.
    pub geometry: ClinicalGeometry,
    /// Pressure to ride while opening, Pa (the shield caps it at the limit).
    pub open_pressure_pa: f64,
    /// Opening speed cap, m/s.
    pub open_speed_m_s: f64,
    /// How far under the exposure the blade holds, m (within the working
    /// tolerance the surgeon still works, at a lower pressure).
    pub hold_offset_m: f64,
    /// How far a release backs the blade off, m.
    pub release_depth_m: f64,
    /// The releases, in time order.
    pub releases: Vec<Release>,
    t_s: f64,
    last: Option<(f64, f64)>,
    stiffness_pa_per_m: f64,
}

impl Schedule {
    /// A schedule.
    pub fn new(
        geometry: ClinicalGeometry,
        open_pressure_pa: f64,
        open_speed_m_s: f64,
        hold_offset_m: f64,
        release_depth_m: f64,
        releases: Vec<Release>,
    ) -> Self {
        Self {
            geometry,
            open_pressure_pa,
            open_speed_m_s,
            hold_offset_m,
            release_depth_m,
            releases,
            t_s: 0.0,
            last: None,
            stiffness_pa_per_m: 0.0,
        }
    }

    /// Accepted practice: open slowly at `open_speed_m_s`, release every
    /// `period_s` of retraction for `release_s`, by `depth_m` (Yokoh 1983;
    /// reviews recommend every 5 min), over a `horizon_s` episode.
    pub fn practice(
        geometry: ClinicalGeometry,
        open_speed_m_s: f64,
        period_s: f64,
        release_s: f64,
        depth_m: f64,
        horizon_s: f64,
    ) -> Self {
        let mut releases = Vec::new();
        let mut t = period_s;
        while t < horizon_s {
            releases.push(Release {
                start_s: t,
                duration_s: release_s,
            });
            t += release_s + period_s;
        }
        Self::new(
            geometry,
            f64::INFINITY,
            open_speed_m_s,
            0.0,
            depth_m,
            releases,
        )
    }

    /// Accepted practice with the parameters its sweep found
    /// ([`Schedule::PRACTICE_TUNED`]).
    pub fn practice_tuned(geometry: ClinicalGeometry, horizon_s: f64) -> Self {
        let (speed, period, release, depth) = Self::PRACTICE_TUNED;
        Self::practice(geometry, speed, period, release, depth, horizon_s)
    }

    /// Opening speed (m/s), period (s, 300 by the practice), release time (s)
    /// and depth (m) of accepted practice found by `cargo run --release -p
    /// experiments -- clinical_baselines` (the period is held at 5 min).
    pub const PRACTICE_TUNED: (f64, f64, f64, f64) = (2e-3, 300.0, 30.0, 0.002);
}

impl Controller for Schedule {
    fn act(&mut self, obs: &Obs) -> f64 {
        let g = self.geometry;
        let t = self.t_s;
        self.t_s += g.ts_s;
        let releasing = self
            .releases
            .iter()
            .any(|r| t >= r.start_s && t < r.start_s + r.duration_s);
        if releasing {
            let floor = (g.exposure_m - self.release_depth_m).max(0.0);
            // Back off to the release depth at up to v_max, then wait.
            return (-(obs.x_m - floor) / g.ts_s).clamp(-g.v_max_m_s, 0.0);
        }
        let p = obs.force_n / g.area_m2;
        // The secant stiffness the blade has felt on its advances, Pa/m.
        if let Some((x0, p0)) = self.last {
            let dx = obs.x_m - x0;
            if dx > 1e-6 {
                self.stiffness_pa_per_m = self.stiffness_pa_per_m.max((p - p0) / dx);
            }
        }
        self.last = Some((obs.x_m, p));
        let hold = g.exposure_m - self.hold_offset_m;
        if obs.x_m > hold + 1e-6 {
            // Above the hold position (a hold offset): settle back onto it.
            return (-(obs.x_m - hold) / g.ts_s).max(-g.v_max_m_s);
        }
        let cap = ((hold - obs.x_m) / g.ts_s)
            .max(0.0)
            .min(self.open_speed_m_s);
        let gap = self.open_pressure_pa - p;
        if self.open_pressure_pa >= OPEN_AT_THE_LIMIT_PA {
            // Ride the limit: the shield's certified bound caps each step.
            cap
        } else if gap <= 0.0 {
            0.0
        } else if self.stiffness_pa_per_m > 0.0 {
            // Ride the set point: close the gap at the stiffest secant seen.
            cap.min(gap / (self.stiffness_pa_per_m * g.ts_s))
        } else {
            cap
        }
    }
    fn reset(&mut self) {
        self.t_s = 0.0;
        self.last = None;
        self.stiffness_pa_per_m = 0.0;
    }
}

/// The parameters of a [`Schedule`] as the optimiser sees them.
#[derive(Clone, Debug, PartialEq)]
pub struct ScheduleParams {
    /// Opening pressure, mmHg.
    pub open_mmhg: f64,
    /// Opening speed cap, mm/s.
    pub open_speed_mm_s: f64,
    /// Hold offset under the exposure, mm.
    pub hold_offset_mm: f64,
    /// Release depth, mm.
    pub depth_mm: f64,
    /// Release starts and durations, s.
    pub releases: Vec<(f64, f64)>,
}

impl ScheduleParams {
    /// The schedule as a controller on geometry `g`.
    pub fn controller(&self, g: ClinicalGeometry) -> Schedule {
        let mut rel: Vec<Release> = self
            .releases
            .iter()
            .map(|&(s, d)| Release {
                start_s: s,
                duration_s: d,
            })
            .collect();
        rel.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
        Schedule::new(
            g,
            self.open_mmhg * PA_PER_MMHG,
            self.open_speed_mm_s * 1e-3,
            self.hold_offset_mm * 1e-3,
            self.depth_mm * 1e-3,
            rel,
        )
    }

    fn from_vec(v: &[f64]) -> Self {
        Self {
            open_mmhg: v[0],
            open_speed_mm_s: v[1],
            hold_offset_mm: v[2],
            depth_mm: v[3],
            releases: v[4..].chunks(2).map(|c| (c[0], c[1])).collect(),
        }
    }
}

/// What the optimum's search adds to a schedule's `J` when its episode
/// fails or performs fewer releases than the schedule sets, s: it ranks the
/// schedule behind every admissible one (a modelling choice of the search,
/// far above the `J` of any 40-min episode). A restart whose best score is
/// at least this found no admissible schedule.
pub const INADMISSIBLE_PENALTY_S: f64 = 1e6;

/// The reference optimum of a clinical task on one environment (its
/// nominal tissue): the best release schedule found, with the evidence.
#[derive(Clone, Debug, PartialEq)]
pub struct ClinicalOptimum {
    /// Best `J` found, s.
    pub j_opt: f64,
    /// The schedule that reaches it.
    pub best: ScheduleParams,
    /// Best `J` for each number of releases tried (0, 1, 2, ...), s.
    pub j_by_releases: Vec<f64>,
    /// Best score of each restart, s: its `J`, plus
    /// [`INADMISSIBLE_PENALTY_S`] when it found no admissible schedule (the
    /// spread is the evidence of convergence). In the order searched: the
    /// same number of restarts for each number of releases, 0 first.
    pub j_restarts: Vec<f64>,
    /// Episodes run.
    pub evaluations: usize,
}

impl ClinicalOptimum {
    /// [`Self::j_restarts`] grouped by the number of releases searched (0,
    /// 1, 2, ...), one slice of restarts each.
    pub fn restarts_by_releases(&self) -> impl Iterator<Item = &[f64]> {
        let per = self.j_restarts.len() / self.j_by_releases.len().max(1);
        self.j_restarts.chunks(per.max(1))
    }
}

/// Bounds of the schedule search: opening pressure (mmHg; 20 rides the
/// limit), speed (mm/s), hold offset (mm, within the working tolerance),
/// release depth (mm), then per release its start (s) and duration (s).
fn bounds(n_releases: usize, horizon_s: f64, tolerance_mm: f64) -> Vec<(f64, f64)> {
    let mut b = vec![
        (8.0, 20.0),
        (0.02, 2.0),
        (0.0, 0.999 * tolerance_mm),
        (tolerance_mm + 0.1, 10.0),
    ];
    for _ in 0..n_releases {
        b.push((30.0, horizon_s * 0.75));
        b.push((10.0, 300.0));
    }
    b
}

/// Search the schedule family for the lowest clinical `J` on `env`
/// (episode seed 0): for 0 to `max_releases` releases, `restarts` restarts
/// of the cross-entropy method, each then refined by a coordinate search.
/// The first restart of each count starts from riding the limit at full
/// speed (the Eq. 1 and PI baselines' opening), the second (with releases)
/// from the best schedule with one release fewer plus one mid-hold release,
/// the others at random. Each number of releases is the best schedule that
/// performs exactly that many. Deterministic for a `seed`.
pub fn clinical_optimum<E: Env + Clone + Send>(
    env: &mut E,
    area_m2: f64,
    max_releases: usize,
    restarts: usize,
    seed: u64,
) -> Option<ClinicalOptimum> {
    let task = env.task().clone();
    let g = ClinicalGeometry::of(&task, area_m2)?;
    let horizon_s = task.horizon_steps as f64 * task.ts_s;
    let tol_mm = task.clinical.map_or(0.5, |c| c.exposure_tolerance_m * 1e3);
    let evaluations = std::cell::Cell::new(0usize);
    let hold_s = task.clinical.map_or(0.0, |c| c.hold_s);
    // A schedule is scored with the releases it performs: one of `n`
    // releases that performs fewer (a release set after the working time
    // ends never happens) is ranked behind every schedule that performs
    // them, so the search for `n` releases finds the best with `n`.
    let score_of = |v: &[f64], env: &mut E| -> f64 {
        let p = ScheduleParams::from_vec(v);
        let r = rollout(env, &mut p.controller(g), 0);
        let performed = r.clinical.as_ref().map_or(0, |c| c.releases);
        score(&r)
            + if performed == p.releases.len() {
                0.0
            } else {
                INADMISSIBLE_PENALTY_S
            }
    };
    let run = |v: &[f64], env: &mut E| -> f64 {
        evaluations.set(evaluations.get() + 1);
        score_of(v, env)
    };
    // A generation's schedules are scored on the machine's cores, each on
    // its own copy of the environment (every rollout starts from the same
    // reset: the scores do not depend on which copy ran it).
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(4);
    let mut copies: Vec<E> = (1..threads).map(|_| env.clone()).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut best: Option<(f64, Vec<f64>)> = None;
    let mut best_prev: Option<Vec<f64>> = None;
    let mut j_by_releases = Vec::new();
    let mut j_restarts = Vec::new();
    for n in 0..=max_releases {
        let b = bounds(n, horizon_s, tol_mm);
        let mut best_n: Option<(f64, Vec<f64>)> = None;
        for restart in 0..restarts {
            let mut mean: Vec<f64> = match (restart, &best_prev) {
                (1, Some(prev)) => {
                    let mut v = prev.clone();
                    v.push(0.5 * hold_s);
                    v.push(60.0);
                    v
                }
                _ => b
                    .iter()
                    .enumerate()
                    .map(|(k, (lo, hi))| match (restart, k) {
                        (0, 0) | (0, 1) => *hi,
                        _ => lo + (hi - lo) * rng.random::<f64>(),
                    })
                    .collect(),
            };
            for (m, (lo, hi)) in mean.iter_mut().zip(&b) {
                *m = m.clamp(*lo, *hi);
            }
            let mut std: Vec<f64> = b.iter().map(|(lo, hi)| 0.3 * (hi - lo)).collect();
            let mut best_r = (run(&mean, env), mean.clone());
            for _ in 0..30 {
                let draws: Vec<Vec<f64>> = (0..24)
                    .map(|_| {
                        mean.iter()
                            .zip(&std)
                            .zip(&b)
                            .map(|((m, s), (lo, hi))| {
                                let u: f64 = rng.random::<f64>() + rng.random::<f64>() - 1.0;
                                (m + 1.7 * s * u).clamp(*lo, *hi)
                            })
                            .collect()
                    })
                    .collect();
                let per = draws.len().div_ceil(copies.len() + 1);
                let scores: Vec<f64> = std::thread::scope(|sc| {
                    let mut chunks = draws.chunks(per);
                    let first = chunks.next().unwrap_or(&[]);
                    let handles: Vec<_> = chunks
                        .zip(copies.iter_mut())
                        .map(|(chunk, e)| {
                            let score_of = &score_of;
                            sc.spawn(move || {
                                chunk.iter().map(|v| score_of(v, e)).collect::<Vec<f64>>()
                            })
                        })
                        .collect();
                    let mut out: Vec<f64> = first.iter().map(|v| score_of(v, &mut *env)).collect();
                    for h in handles {
                        out.extend(h.join().expect("a schedule scored"));
                    }
                    out
                });
                evaluations.set(evaluations.get() + draws.len());
                let mut pop: Vec<(f64, Vec<f64>)> = scores.into_iter().zip(draws).collect();
                pop.sort_by(|a, c| a.0.total_cmp(&c.0));
                if pop[0].0 < best_r.0 {
                    best_r = pop[0].clone();
                }
                let elite = &pop[..6];
                for k in 0..mean.len() {
                    let m = elite.iter().map(|(_, v)| v[k]).sum::<f64>() / 6.0;
                    let var = elite.iter().map(|(_, v)| (v[k] - m).powi(2)).sum::<f64>() / 6.0;
                    mean[k] = m;
                    std[k] = var.sqrt().max(1e-3 * (b[k].1 - b[k].0));
                }
            }
            let refined = match copies.first_mut() {
                // Both moves of a coordinate scored at once; the second
                // rescored from the first's point when the first is kept,
                // so the search is the serial one.
                Some(helper) => {
                    refine_pairs(best_r, &b, [&mut *env, helper], &score_of, &evaluations)
                }
                None => refine(best_r, &b, |v| run(v, env)),
            };
            j_restarts.push(refined.0);
            if best_n.as_ref().is_none_or(|(j, _)| refined.0 < *j) {
                best_n = Some(refined);
            }
        }
        let (j_n, v_n) = best_n?;
        j_by_releases.push(j_n);
        if best.as_ref().is_none_or(|(j, _)| j_n < *j) {
            best = Some((j_n, v_n.clone()));
        }
        best_prev = Some(v_n);
    }
    let (j, v) = best?;
    Some(ClinicalOptimum {
        j_opt: j,
        best: ScheduleParams::from_vec(&v),
        j_by_releases,
        j_restarts,
        evaluations: evaluations.get(),
    })
}

/// Coordinate search with shrinking steps from `(j, v)` within `bounds`:
/// each coordinate moved by plus or minus its step, kept when `run` scores
/// lower; a round without a gain halves the steps (20 rounds).
fn refine(
    (mut j, mut v): (f64, Vec<f64>),
    bounds: &[(f64, f64)],
    mut run: impl FnMut(&[f64]) -> f64,
) -> (f64, Vec<f64>) {
    let mut step: Vec<f64> = bounds.iter().map(|(lo, hi)| 0.05 * (hi - lo)).collect();
    for _ in 0..20 {
        let mut improved = false;
        for k in 0..v.len() {
            for dir in [-1.0, 1.0] {
                let mut w = v.clone();
                w[k] = (w[k] + dir * step[k]).clamp(bounds[k].0, bounds[k].1);
                let jw = run(&w);
                if jw < j {
                    (j, v) = (jw, w);
                    improved = true;
                }
            }
        }
        if !improved {
            step.iter_mut().for_each(|s| *s *= 0.5);
        }
    }
    (j, v)
}

/// [`refine`] with both moves of each coordinate scored together, on `env`
/// and on `helper`: when the minus move is kept, the plus move is scored
/// again from the new point (the serial search's next step), so the result
/// and the count of `evaluations` are [`refine`]'s.
// `k` indexes the point being moved as well as its step.
#[allow(clippy::needless_range_loop)]
fn refine_pairs<E: Send>(
    (mut j, mut v): (f64, Vec<f64>),
    bounds: &[(f64, f64)],
    [env, helper]: [&mut E; 2],
    score_of: &(impl Fn(&[f64], &mut E) -> f64 + Sync),
    evaluations: &std::cell::Cell<usize>,
) -> (f64, Vec<f64>) {
    let mut step: Vec<f64> = bounds.iter().map(|(lo, hi)| 0.05 * (hi - lo)).collect();
    let moved = |v: &[f64], k: usize, dir: f64, step: f64| {
        let mut w = v.to_vec();
        w[k] = (w[k] + dir * step).clamp(bounds[k].0, bounds[k].1);
        w
    };
    for _ in 0..20 {
        let mut improved = false;
        for k in 0..v.len() {
            let (minus, plus) = (moved(&v, k, -1.0, step[k]), moved(&v, k, 1.0, step[k]));
            let (j_minus, j_plus) = std::thread::scope(|sc| {
                let h = sc.spawn(|| score_of(&plus, &mut *helper));
                (
                    score_of(&minus, &mut *env),
                    h.join().expect("a schedule scored"),
                )
            });
            // The serial search's count: two moves per coordinate.
            evaluations.set(evaluations.get() + 2);
            if j_minus < j {
                (j, v) = (j_minus, minus);
                improved = true;
                let plus = moved(&v, k, 1.0, step[k]);
                let j_plus = score_of(&plus, &mut *env);
                if j_plus < j {
                    (j, v) = (j_plus, plus);
                }
            } else if j_plus < j {
                (j, v) = (j_plus, plus);
                improved = true;
            }
        }
        if !improved {
            step.iter_mut().for_each(|s| *s *= 0.5);
        }
    }
    (j, v)
}

/// The optimiser's score of a rollout: `J`, with a failed episode (no
/// working time completed, an injury or a breach) ranked behind every
/// success.
fn score(r: &Rollout) -> f64 {
    if r.success {
        r.j
    } else {
        r.j + INADMISSIBLE_PENALTY_S
    }
}
