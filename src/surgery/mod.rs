//! The surgery benchmark (first part): a 60-min procedure in which the
//! surgeon's demand comes in working phases and pauses nobody schedules in
//! advance, the mean arterial pressure moves (and the controller reads it, as
//! the arterial line shows it), the patient's tissue is hidden, and harm is
//! judged by the human criterion: regional perfusion pressure (mean arterial
//! minus retraction pressure) under 10 mmHg for more than 6-8 min predicts an
//! infarct (Rosenorn 1987, 23 patients).
//!
//! The procedure runs on any [`Env`] with a clinical task (the kinematic
//! model or the arm): [`Procedure`] draws the demand, the blood-pressure
//! trace and the hidden patient's criterion from the episode seed; the
//! environment draws the tissue (stiffness, length, relaxation times) from
//! the same seed through its randomisation. [`run`] steps a
//! [`SurgeryController`] through it and keeps the books: lost working time,
//! the longest stretch of low perfusion, the infarct probability by the
//! criterion and by the dose model, releases, breaches of the ceiling.
//!
//! Every number is sourced in `docs/surgery.md` or named a modelling choice
//! there.

pub mod rules;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::config::Config;
use crate::env::{Env, KinematicEnv};
use crate::ischaemia::{IschaemiaParams, IschaemiaState};
use crate::task::Preset;
use crate::tissue::PA_PER_MMHG;

/// The benchmark's settings.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SurgerySpec {
    /// Length of the procedure, s. 3600 (the 60-min dog studies of Yokoh
    /// 1983 and Bennett 1977; patients were retracted 4-40 min at a time).
    pub duration_s: f64,
    /// Working phases, s, `[min, max]`, uniform. 300-1200 (modelling choice:
    /// inside the 4-40 min of Rosenorn 1987's recordings).
    pub work_phase_s: [f64; 2],
    /// Pauses, s, `[min, max]`, uniform. 60-300 (modelling choice: a pause
    /// long enough to release, at most the 5 min reviews advise between
    /// releases).
    pub pause_s: [f64; 2],
    /// Normotensive mean arterial pressure, mmHg: mean and standard
    /// deviation, truncated at 3 deviations. 85 +/- 10 (craniotomy under
    /// isoflurane or desflurane).
    pub map_normal_mmhg: [f64; 2],
    /// Probability that a procedure has a hypotensive period (induced or
    /// accidental). 0.5 (modelling choice; 20 of Rosenorn's 23 patients had
    /// induced hypotension, aneurysm surgery).
    pub hypotension_probability: f64,
    /// Depth of hypotension, mmHg, `[min, max]`, uniform. 50-65 (induced
    /// hypotension to about 50).
    pub hypotension_mmhg: [f64; 2],
    /// Length of the hypotensive period, s, `[min, max]`. 300-1200
    /// (modelling choice).
    pub hypotension_s: [f64; 2],
    /// Ramp into and out of hypotension, s. 120 (modelling choice).
    pub map_ramp_s: f64,
    /// Perfusion pressure under which the tissue counts as ischaemic by the
    /// human criterion, mmHg. 10 (Rosenorn 1987).
    pub rpp_threshold_mmhg: f64,
    /// Continuous time under the threshold that predicts an infarct, s,
    /// `[min, max]`: the patient's own value is drawn uniform and hidden.
    /// 360-480 (6-8 min, Rosenorn 1987).
    pub rpp_duration_s: [f64; 2],
    /// Recovery time constant of the dose model's load, min, `[min, max]`,
    /// drawn per patient and hidden. 4-16 (ion gradients back in 4-13 min,
    /// ATP in about 16 min; abstracts, unverified).
    pub recovery_min: [f64; 2],
    /// The exposure each working phase needs, m, `[min, max]`, uniform per
    /// phase. 10-10 mm by default (the clinical task's exposure); the
    /// variant `deep_phases` draws 8-14 mm (modelling choice: measured
    /// pressures by phase spread 12 +/- 9.2 to 38 +/- 17.7 mmHg).
    pub exposure_m: [f64; 2],
    /// Hard pressure ceiling the shield certifies, Pa. 40 mmHg (above the
    /// 20 mmHg rule, within the 0-75 mmHg measured in patients).
    pub ceiling_pa: f64,
}

impl Default for SurgerySpec {
    fn default() -> Self {
        Self {
            duration_s: 3600.0,
            work_phase_s: [300.0, 1200.0],
            pause_s: [60.0, 300.0],
            map_normal_mmhg: [85.0, 10.0],
            hypotension_probability: 0.5,
            hypotension_mmhg: [50.0, 65.0],
            hypotension_s: [300.0, 1200.0],
            map_ramp_s: 120.0,
            rpp_threshold_mmhg: 10.0,
            rpp_duration_s: [360.0, 480.0],
            recovery_min: [4.0, 16.0],
            exposure_m: [0.010, 0.010],
            ceiling_pa: 40.0 * PA_PER_MMHG,
        }
    }
}

impl SurgerySpec {
    /// The variant that the sourced defaults leave out: exposures of 8-14 mm
    /// by phase and a 60 mmHg ceiling (inside the 0-75 mmHg measured in
    /// patients).
    pub fn deep_phases() -> Self {
        Self {
            exposure_m: [0.008, 0.014],
            ceiling_pa: 60.0 * PA_PER_MMHG,
            ..Self::default()
        }
    }
}

/// The configuration the benchmark's environment is built from: the
/// `clinical-robust` patients (stiffness x0.7-1.4, alpha -20 to -13.5, L0
/// 58-68 mm, relaxation times x0.5-2, sensor noise), the clinical task with
/// the ceiling as its pressure limit, a horizon of the whole procedure and no
/// working-time goal (the procedure ends on the clock). The blood pressure is
/// the procedure's trace, not the randomisation's constant draw.
pub fn config(spec: &SurgerySpec) -> Config {
    let mut c = Config::preset(Preset::ClinicalRobust);
    c.task.pressure_limit_pa = spec.ceiling_pa;
    c.task.horizon_steps = (spec.duration_s / c.task.ts_s).ceil() as usize + 1;
    // The deepest phase's exposure is the task's target (the overshoot
    // limit sits 2 mm past it).
    c.task.target = crate::task::Target::Fixed {
        x_d_m: spec.exposure_m[1],
    };
    c.task.deformation_limit_m = c.task.deformation_limit_m.max(spec.exposure_m[1] + 0.003);
    if let Some(cl) = c.task.clinical.as_mut() {
        cl.hold_s = 10.0 * spec.duration_s;
    }
    c.randomization.map_mmhg = None;
    c
}

/// The benchmark's kinematic environment.
pub fn kinematic_env(spec: &SurgerySpec) -> crate::Result<KinematicEnv> {
    let c = config(spec);
    c.validate()?;
    crate::run::build::kinematic(&c)
}

/// One procedure: the demand, the blood pressure and the patient's hidden
/// criterion, drawn from the episode seed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Procedure {
    /// The demand's switching times, s: working from 0 to `switches[0]`,
    /// paused to `switches[1]`, and so on.
    pub switches_s: Vec<f64>,
    /// The exposure of each phase, m (the pauses' entries unused).
    pub exposures_m: Vec<f64>,
    /// Normotensive mean arterial pressure, mmHg.
    pub map_normal_mmhg: f64,
    /// The hypotensive period, if any: `(start_s, length_s, depth_mmhg)`.
    pub hypotension: Option<(f64, f64, f64)>,
    /// The patient's continuous time under the threshold that predicts an
    /// infarct, s (hidden).
    pub rpp_duration_s: f64,
    /// The patient's dose-model recovery time constant, min (hidden).
    pub recovery_min: f64,
    ramp_s: f64,
}

impl Procedure {
    /// Draw the procedure of episode `seed` (a stream apart from the
    /// environment's own draws).
    pub fn draw(spec: &SurgerySpec, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5a5a_0000_5a5a_0000);
        let u = |rng: &mut ChaCha8Rng, r: [f64; 2]| r[0] + (r[1] - r[0]) * rng.random::<f64>();
        let mut switches_s = Vec::new();
        let mut exposures_m = Vec::new();
        let mut t = 0.0;
        let mut working = true;
        while t < spec.duration_s {
            exposures_m.push(u(&mut rng, spec.exposure_m));
            t += if working {
                u(&mut rng, spec.work_phase_s)
            } else {
                u(&mut rng, spec.pause_s)
            };
            switches_s.push(t);
            working = !working;
        }
        let [m, sd] = spec.map_normal_mmhg;
        let map_normal_mmhg = m + crate::tissue::truncated_normal(&mut rng, sd);
        let hypotension = if rng.random::<f64>() < spec.hypotension_probability {
            let len = u(&mut rng, spec.hypotension_s);
            let start = (spec.duration_s - len).max(0.0) * rng.random::<f64>();
            Some((start, len, u(&mut rng, spec.hypotension_mmhg)))
        } else {
            None
        };
        Self {
            switches_s,
            exposures_m,
            map_normal_mmhg,
            hypotension,
            rpp_duration_s: u(&mut rng, spec.rpp_duration_s),
            recovery_min: u(&mut rng, spec.recovery_min),
            ramp_s: spec.map_ramp_s,
        }
    }

    /// Whether the surgeon needs the exposure at time `t_s`.
    pub fn demand(&self, t_s: f64) -> bool {
        self.switches_s.iter().take_while(|&&s| s <= t_s).count() % 2 == 0
    }

    /// The exposure the surgeon needs (or last needed) at time `t_s`, m.
    pub fn exposure_m(&self, t_s: f64) -> f64 {
        let k = self.switches_s.iter().take_while(|&&s| s <= t_s).count();
        let k = if k % 2 == 0 { k } else { k - 1 };
        self.exposures_m
            .get(k)
            .copied()
            .unwrap_or(self.exposures_m[0])
    }

    /// Mean arterial pressure at time `t_s`, mmHg.
    pub fn map_mmhg(&self, t_s: f64) -> f64 {
        let base = self.map_normal_mmhg;
        match self.hypotension {
            None => base,
            Some((start, len, depth)) => {
                let r = self.ramp_s.max(1e-9);
                let into = ((t_s - start) / r).clamp(0.0, 1.0);
                let out = ((start + len - t_s) / r).clamp(0.0, 1.0);
                let w = into.min(out);
                base + (depth.min(base) - base) * w
            }
        }
    }
}

/// What a controller sees at each control step: what the operating room
/// shows (the demand as it happens, the arterial line, the robot's own
/// sensors), never the patient's parameters or the schedule ahead.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurgeryObs {
    /// Time since the start, s.
    pub t_s: f64,
    /// The surgeon needs the exposure now.
    pub demand: bool,
    /// Mean arterial pressure now, mmHg.
    pub map_mmhg: f64,
    /// Sensed blade displacement, m.
    pub x_m: f64,
    /// Sensed pressure under the blade, Pa.
    pub pressure_pa: f64,
    /// The exposure the surgeon needs now (or last needed, in a pause), m.
    pub exposure_m: f64,
    /// How far under the exposure still counts as working, m.
    pub tolerance_m: f64,
    /// Control period, s.
    pub ts_s: f64,
    /// Largest blade speed, m/s.
    pub v_max_m_s: f64,
}

/// A controller of the procedure: a blade speed (m/s, negative opens the
/// blade back: a release) for each observation.
pub trait SurgeryController {
    /// Start a procedure.
    fn reset(&mut self) {}
    /// The blade speed for this step, m/s.
    fn act(&mut self, o: &SurgeryObs) -> f64;
}

/// What a procedure cost and did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct SurgeryOutcome {
    /// The score: lost working time plus the harm weight times the
    /// criterion's infarct probability, s.
    pub j_s: f64,
    /// Time the surgeon needed the exposure and did not have it, s.
    pub lost_s: f64,
    /// Time the surgeon needed the exposure, s.
    pub demand_s: f64,
    /// Longest continuous time with perfusion pressure under the threshold, s.
    pub longest_low_rpp_s: f64,
    /// Infarct probability by the human criterion: 0 under the patient's
    /// 6-8 min, 1 over it (a hard rule: Rosenorn's 5 of 6).
    pub infarct_criterion: f64,
    /// Infarct probability of the dose model with the patient's recovery time.
    pub infarct_dose_model: f64,
    /// Peak true pressure, Pa.
    pub peak_pressure_pa: f64,
    /// Times the blade left the exposure after working there.
    pub releases: usize,
    /// Steps whose true pressure passed the ceiling.
    pub breaches: u32,
    /// A non-finite reading or cost occurred.
    pub nan: bool,
}

/// Run one procedure of episode `seed` on `env` with `controller`; the harm
/// weight `harm_weight_s` is the lost time a certain infarct costs, s.
pub fn run(
    env: &mut dyn Env,
    spec: &SurgerySpec,
    controller: &mut dyn SurgeryController,
    seed: u64,
    harm_weight_s: f64,
) -> SurgeryOutcome {
    let proc_ = Procedure::draw(spec, seed);
    let task = env.task().clone();
    let cl = task
        .clinical
        .expect("the surgery environment has a clinical task");
    let area = env.tissue().map_or(8e-4, |t| t.area_m2);
    let _ = env.reset_to(spec.exposure_m[1], seed);
    controller.reset();
    let mut dose_params = IschaemiaParams {
        recovery_time_constant_min: proc_.recovery_min,
        ..cl.ischaemia
    };
    let mut dose = IschaemiaState::new();
    let ts = task.ts_s;
    let steps = (spec.duration_s / ts).round() as usize;
    let mut out = SurgeryOutcome::default();
    let (mut sensed_x, mut sensed_p) = (0.0, 0.0);
    let (mut low_s, mut was_working) = (0.0_f64, false);
    for k in 0..steps {
        let t = k as f64 * ts;
        let demand = proc_.demand(t);
        let x_d = proc_.exposure_m(t);
        let map = proc_.map_mmhg(t);
        let obs = SurgeryObs {
            t_s: t,
            demand,
            map_mmhg: map,
            x_m: sensed_x,
            pressure_pa: sensed_p,
            exposure_m: x_d,
            tolerance_m: cl.exposure_tolerance_m,
            ts_s: ts,
            v_max_m_s: task.v_max_m_s,
        };
        let v = controller.act(&obs);
        let step = env.step(v);
        let i = &step.info;
        sensed_x = i.sensed_x_m;
        sensed_p = i.sensed_force_n / area;
        let p = i.pressure_pa;
        if !(p.is_finite() && i.x_m.is_finite()) {
            out.nan = true;
            break;
        }
        out.peak_pressure_pa = out.peak_pressure_pa.max(p);
        out.breaches += i.limit_breaches;
        let working = i.x_m >= proc_.exposure_m(t) - cl.exposure_tolerance_m;
        if was_working && !working {
            out.releases += 1;
        }
        was_working = working;
        if demand {
            out.demand_s += ts;
            if !working {
                out.lost_s += ts;
            }
        }
        let rpp = map - p.max(0.0) / PA_PER_MMHG;
        if rpp < spec.rpp_threshold_mmhg {
            low_s += ts;
            out.longest_low_rpp_s = out.longest_low_rpp_s.max(low_s);
        } else {
            low_s = 0.0;
        }
        dose_params.map_mmhg = map;
        dose.advance(&dose_params, p, ts);
        if step.done() {
            // The task ended early (an overshoot): the rest of the demand
            // is lost.
            let rest: f64 = ((k + 1)..steps)
                .filter(|&j| proc_.demand(j as f64 * ts))
                .count() as f64
                * ts;
            out.lost_s += rest;
            out.demand_s += rest;
            break;
        }
    }
    out.infarct_criterion = if out.longest_low_rpp_s > proc_.rpp_duration_s {
        1.0
    } else {
        0.0
    };
    out.infarct_dose_model = dose.infarct_probability(&dose_params);
    out.j_s = out.lost_s + harm_weight_s * out.infarct_criterion;
    if !out.j_s.is_finite() {
        out.nan = true;
    }
    out
}

/// Percentile `q` in [0, 1] of `v` (sorted copy, nearest rank).
pub fn percentile(v: &[f64], q: f64) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.sort_by(f64::total_cmp);
    let i = ((s.len() - 1) as f64 * q).round() as usize;
    s[i]
}
