//! The clinical task's episode books: time, working time, releases and
//! the ischaemia under the blade; on the surgery benchmark also the
//! procedure (demand, blood pressure) and the human criterion of harm.

use serde::Serialize;

use crate::task::{Procedure, SurgerySpec};

/// The clinical task's books: time, working time, releases, and the
/// ischaemia of the tissue under the blade (the truth for the cost, and the
/// controller's own estimate from the sensed pressure for its observation).
#[derive(Clone, Debug, PartialEq)]
pub(super) struct ClinicalBook {
    pub(super) spec: crate::task::ClinicalSpec,
    pub(super) truth: crate::ischaemia::IschaemiaState,
    pub(super) estimate: crate::ischaemia::IschaemiaState,
    pub(super) time_s: f64,
    pub(super) work_s: f64,
    pub(super) since_release_s: f64,
    pub(super) releases: usize,
    pub(super) working: bool,
    pub(super) probability: f64,
    /// The surgery benchmark's books (None on the clinical presets).
    pub(super) surgery: Option<SurgeryBook>,
}

/// The surgery benchmark's part of the books.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct SurgeryBook {
    pub(super) spec: SurgerySpec,
    pub(super) procedure: Procedure,
    /// Time the surgeon needed the exposure, s.
    pub(super) demand_s: f64,
    /// Of it, time without the exposure, s.
    pub(super) lost_s: f64,
    /// The stretches of perfusion under the threshold.
    pub(super) low: crate::ischaemia::LowPerfusion,
    /// The criterion's infarct: 0 or 1.
    pub(super) criterion: f64,
    /// Re-retractions so far: re-openings of the working window after the
    /// blade came back past [`RE_RETRACTION_DEPTH_FRACTION`] of the
    /// exposure (the tissue relaxes more slowly after each: Hongo 1987).
    pub(super) re_retractions: usize,
    /// The blade has worked and since withdrawn that far.
    pub(super) withdrawn: bool,
    /// The blade has reached the working window at least once.
    pub(super) has_worked: bool,
    /// The literature's books (`surgery-v2`): the harm models, the flow
    /// monitor and the force sensor's drift.
    pub(super) literature: Option<LiteratureBook>,
}

/// The books of the literature's hidden state
/// ([`crate::task::LiteratureSpec`]).
#[derive(Clone, Debug, PartialEq)]
pub(super) struct LiteratureBook {
    spec: crate::task::LiteratureSpec,
    /// The `perfusion` model's state (its defaults at the procedure's MAP).
    perfusion: crate::ischaemia::IschaemiaState,
    /// The `pressure-dose` model's dose so far, mmHg min.
    dose_mmhg_min: f64,
    /// The `laha` model's exposure so far, min.
    laha_min: f64,
    /// The flow monitor's last reading (1 before the first).
    pub(super) flow_reading: f64,
    /// Time to the monitor's next reading, s.
    flow_next_s: f64,
    /// The force sensor's zero drift now, N.
    pub(super) force_bias_n: f64,
    rng: rand_chacha::ChaCha8Rng,
}

impl LiteratureBook {
    fn new(spec: crate::task::LiteratureSpec, seed: u64) -> Self {
        Self {
            spec,
            perfusion: crate::ischaemia::IschaemiaState::new(),
            dose_mmhg_min: 0.0,
            laha_min: 0.0,
            flow_reading: 1.0,
            flow_next_s: spec.flow_sample_s,
            force_bias_n: 0.0,
            rng: rand::SeedableRng::seed_from_u64(seed ^ 0x5e45_0e40_0000_0040),
        }
    }

    /// Advance the harm models and the flow monitor one step of `ts_s` at
    /// the pressure the tissue reads (`harm_pa`, Pa) and the mean arterial
    /// pressure `mean_arterial_mmhg` (mmHg).
    fn advance(&mut self, harm_pa: f64, mean_arterial_mmhg: f64, ts_s: f64) {
        use crate::ischaemia::models::{LahaParams, PressureDoseParams};
        let params = crate::ischaemia::IschaemiaParams {
            mean_arterial_mmhg,
            ..crate::ischaemia::IschaemiaParams::default()
        };
        self.perfusion.advance(&params, harm_pa, ts_s);
        self.dose_mmhg_min += PressureDoseParams::default().dose_mmhg_min(&[harm_pa], ts_s);
        self.laha_min += LahaParams::default().exposure_min(&[harm_pa], mean_arterial_mmhg, ts_s);
        if self.spec.flow_sample_s > 0.0 {
            self.flow_next_s -= ts_s;
            if self.flow_next_s <= 1e-9 {
                self.flow_next_s += self.spec.flow_sample_s;
                let f = crate::ischaemia::flow_fraction(&params, harm_pa);
                let e = crate::tissue::truncated_normal(&mut self.rng, self.spec.flow_noise_sd);
                self.flow_reading = (f * (1.0 + e)).max(0.0);
            }
        }
    }

    /// The force sensor's error this step, N: its drift walks (clipped to
    /// its bound) and is re-zeroed when the blade is free (`true_force_n`
    /// is 0), plus the noise.
    pub(super) fn force_error_n(&mut self, true_force_n: f64, ts_s: f64) -> f64 {
        let s = &self.spec;
        if true_force_n <= 0.0 {
            self.force_bias_n = 0.0;
        } else {
            let step = s.force_drift_n_per_sqrt_min * (ts_s / 60.0).sqrt();
            let z = crate::tissue::truncated_normal(&mut self.rng, 1.0);
            self.force_bias_n =
                (self.force_bias_n + step * z).clamp(-s.force_drift_max_n, s.force_drift_max_n);
        }
        self.force_bias_n + crate::tissue::truncated_normal(&mut self.rng, s.force_noise_sd_n)
    }

    /// The infarct probability of each harm model of
    /// [`crate::ischaemia::models::HarmModel::ALL`], in its order.
    fn harm(&self, mean_arterial_mmhg: f64) -> [f64; 3] {
        use crate::ischaemia::models::{LahaParams, PressureDoseParams};
        let params = crate::ischaemia::IschaemiaParams {
            mean_arterial_mmhg,
            ..crate::ischaemia::IschaemiaParams::default()
        };
        [
            self.perfusion.infarct_probability(&params),
            PressureDoseParams::default().infarct_probability(self.dose_mmhg_min),
            LahaParams::default().infarct_probability(self.laha_min),
        ]
    }
}

/// How far back a release must take the blade, as a fraction of the
/// phase's exposure, for its re-opening to count as a re-retraction of the
/// same area: back under half the exposure. A modelling choice: Hongo 1987
/// repeated whole retractions; a blade that backs off a fraction of a
/// millimetre at its pressure cap has not released the area.
pub const RE_RETRACTION_DEPTH_FRACTION: f64 = 0.5;

impl SurgeryBook {
    /// The surgeon needs the exposure, the mean arterial pressure (mmHg) and
    /// the exposure (m) at time `t_s`.
    pub(super) fn now(&self, t_s: f64) -> (bool, f64, f64) {
        let p = &self.procedure;
        (p.demand(t_s), p.mean_arterial_mmhg(t_s), p.exposure_m(t_s))
    }
}

impl ClinicalBook {
    pub(super) fn new(spec: crate::task::ClinicalSpec) -> Self {
        Self {
            spec,
            truth: crate::ischaemia::IschaemiaState::new(),
            estimate: crate::ischaemia::IschaemiaState::new(),
            time_s: 0.0,
            work_s: 0.0,
            since_release_s: 0.0,
            releases: 0,
            working: false,
            probability: 0.0,
            surgery: None,
        }
    }

    /// On the surgery benchmark, draw episode `seed`'s procedure (and the
    /// patient's hidden recovery time); nothing otherwise.
    pub(super) fn draw_procedure(&mut self, seed: u64) {
        if let Some(spec) = self.spec.surgery {
            let procedure = Procedure::draw(&spec, seed);
            self.spec.ischaemia.recovery_time_constant_min = procedure.recovery_min;
            self.spec.ischaemia.mean_arterial_mmhg = procedure.mean_arterial_mmhg(0.0);
            self.surgery = Some(SurgeryBook {
                spec,
                procedure,
                demand_s: 0.0,
                lost_s: 0.0,
                low: crate::ischaemia::LowPerfusion::default(),
                criterion: 0.0,
                re_retractions: 0,
                withdrawn: false,
                has_worked: false,
                literature: spec.literature.map(|l| LiteratureBook::new(l, seed)),
            });
        }
    }

    /// Advance one step to true displacement `x_m` and pressures (true and
    /// sensed, Pa); the step's cost: lost time plus the harm's increment.
    pub(super) fn advance(&mut self, x_m: f64, true_pa: f64, sensed_pa: f64, ts_s: f64) -> f64 {
        let now = self.surgery.as_ref().map(|s| s.now(self.time_s));
        if let Some((_, map, _)) = now {
            self.spec.ischaemia.mean_arterial_mmhg = map;
        }
        // The patient's hidden sensitivity scales the pressure every harm
        // model reads (1 without the literature's hidden state).
        let true_pa = match self.surgery.as_ref().and_then(|s| s.procedure.literature) {
            Some(l) => l.sensitivity * true_pa,
            None => true_pa,
        };
        let p = &self.spec.ischaemia;
        self.truth.advance(p, true_pa, ts_s);
        self.estimate.advance(p, sensed_pa, ts_s);
        self.time_s += ts_s;
        let exposure = now.map_or(self.spec.exposure_m, |n| n.2);
        let working = x_m >= exposure - self.spec.exposure_tolerance_m;
        if self.working && !working {
            self.releases += 1;
            self.since_release_s = 0.0;
        } else {
            self.since_release_s += ts_s;
        }
        self.working = working;
        if working {
            self.work_s += ts_s;
        }
        let probability = self.truth.infarct_probability(p);
        let (Some(s), Some((demand, map, _))) = (&mut self.surgery, now) else {
            let harm = self.spec.harm_weight_s * (probability - self.probability);
            self.probability = probability;
            return if working { harm } else { ts_s + harm };
        };
        self.probability = probability;
        if let Some((_, _, exposure_m)) = now {
            if working {
                if s.withdrawn {
                    s.re_retractions += 1;
                }
                s.withdrawn = false;
                s.has_worked = true;
            } else if s.has_worked && x_m < RE_RETRACTION_DEPTH_FRACTION * exposure_m {
                s.withdrawn = true;
            }
        }
        // Human criterion: the longest stretch of perfusion pressure under
        // the threshold; past the patient's own limit, one infarct.
        s.low.advance(map, true_pa, s.spec.rpp_threshold_mmhg, ts_s);
        if let Some(l) = &mut s.literature {
            l.advance(true_pa, map, ts_s);
        }
        let mut cost = 0.0;
        if s.criterion == 0.0 && s.low.longest_s > s.procedure.rpp_duration_s {
            s.criterion = 1.0;
            cost += self.spec.harm_weight_s;
        }
        if demand {
            s.demand_s += ts_s;
            if !working {
                s.lost_s += ts_s;
                cost += ts_s;
            }
        }
        cost
    }

    /// The working time lost if the episode ends now with `steps_left`
    /// steps of `ts_s` (s) to go: all of them on the clinical task, the
    /// demand among them on the surgery benchmark.
    pub(super) fn loss_if_ended(&self, steps_left: usize, ts_s: f64) -> f64 {
        match &self.surgery {
            None => steps_left as f64 * ts_s,
            Some(s) => {
                (0..steps_left)
                    .map(|k| self.time_s + k as f64 * ts_s)
                    .filter(|&t| t < s.procedure.duration_s && s.procedure.demand(t))
                    .count() as f64
                    * ts_s
            }
        }
    }

    pub(super) fn done(&self) -> bool {
        match &self.surgery {
            None => self.work_s >= self.spec.hold_s - 1e-9,
            Some(s) => self.time_s >= s.procedure.duration_s - 1e-9,
        }
    }

    pub(super) fn outcome(&self) -> ClinicalOutcome {
        let p = &self.spec.ischaemia;
        let s = self.surgery.as_ref();
        ClinicalOutcome {
            completed: self.done(),
            work_s: self.work_s,
            lost_time_s: s.map_or(self.time_s - self.work_s, |s| s.lost_s),
            releases: self.releases,
            ischaemic_dose_min: self.truth.dose(),
            peak_load_min: self.truth.peak_load(),
            infarct_probability: self.probability,
            injury: self.truth.injury(p),
            demand_s: s.map_or(self.spec.hold_s, |s| s.demand_s),
            longest_low_rpp_s: s.map_or(0.0, |s| s.low.longest_s),
            infarct_criterion: s.map_or(0.0, |s| s.criterion),
            harm_models: s.and_then(|s| {
                let map = s.procedure.mean_arterial_mmhg(self.time_s);
                s.literature.as_ref().map(|l| l.harm(map))
            }),
        }
    }
}

/// What a clinical episode did to the surgeon's time and to the tissue.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ClinicalOutcome {
    /// The required working time was reached (surgery: the procedure ran to
    /// its end).
    pub completed: bool,
    /// Working time at the exposure, s.
    pub work_s: f64,
    /// Time not working (before the first exposure and during releases), s;
    /// on the surgery benchmark, time the surgeon needed the exposure and
    /// did not have it.
    pub lost_time_s: f64,
    /// Times the blade left the exposure after working there.
    pub releases: usize,
    /// Cumulative ischaemic dose, min of complete-ischaemia equivalent
    /// ([`crate::ischaemia::IschaemiaState::dose`]).
    pub ischaemic_dose_min: f64,
    /// Largest ischaemic load, min ([`crate::ischaemia::IschaemiaState::peak_load`]).
    pub peak_load_min: f64,
    /// Infarct probability of the peak load (the dose model).
    pub infarct_probability: f64,
    /// An infarct is more likely than not (the dose model).
    pub injury: bool,
    /// Time the surgeon needed the exposure, s (the clinical task: the
    /// working time asked for).
    pub demand_s: f64,
    /// Surgery: the longest continuous time with regional perfusion
    /// pressure under the threshold (10 mmHg), s.
    pub longest_low_rpp_s: f64,
    /// Surgery: the human criterion's infarct, 0 or 1 (the longest low
    /// stretch passed the patient's 6-8 min).
    pub infarct_criterion: f64,
    /// Surgery with the literature's hidden state: the infarct probability
    /// of each harm model of [`crate::ischaemia::models::HarmModel::ALL`]
    /// (`perfusion`, `pressure-dose`, `laha`), on the blade's mean pressure
    /// times the patient's sensitivity.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub harm_models: Option<[f64; 3]>,
}
