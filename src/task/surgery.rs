//! The surgery benchmark's procedure: a 60-min operation in which the
//! surgeon's demand comes in working phases and pauses nobody schedules in
//! advance, the mean arterial pressure moves, and harm is judged by the human
//! criterion (regional perfusion pressure under 10 mmHg for more than the
//! patient's 6-8 min: Rosenorn 1987). Sources: `docs/surgery.md`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::tissue::PA_PER_MMHG;

/// The benchmark's settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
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
    pub mean_arterial_normal_mmhg: [f64; 2],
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
    pub mean_arterial_ramp_s: f64,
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
    /// Factor on the tissue's relaxation time constants per re-retraction,
    /// `[min, max]`, at least 1, drawn per patient and hidden: after `n`
    /// re-retractions (re-openings of the window after the blade came back
    /// under half the exposure: `env::RE_RETRACTION_DEPTH_FRACTION`) the
    /// tissue relaxes (and recovers) `factor^n` times more slowly. 1.0-1.5 (the direction is Hongo 1987's: "the attenuation
    /// rate of retraction pressure gradually decreased when retraction of
    /// the same area was repeated"; the size is a modelling choice, as the
    /// abstract gives none). `[1, 1]` turns it off.
    #[serde(default = "default_relaxation_slowdown")]
    pub relaxation_slowdown_per_reretraction: [f64; 2],
    /// The literature's hidden state (the `surgery-v2` suite): procedure
    /// lengths drawn per patient, a hidden ischaemic tolerance, the fold's
    /// drift and a drifting force sensor. Absent (the default): none of it,
    /// and every draw as before.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub literature: Option<LiteratureSpec>,
}

/// The surgery benchmark's hidden state from the literature
/// (`task.clinical.surgery.literature`, the `surgery-v2` suite). Every
/// number is sourced (`docs/references.md`) or named a modelling choice;
/// `docs/task_surgery.md` ("surgery-v2") gives them in a table.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LiteratureSpec {
    /// Median length of the procedure's retraction, min: log-normal. 67.9
    /// (Krayenbuhl 2011: retraction 84 min on average, 14-290; the median
    /// is the one whose log-normal mean is 84 min with
    /// [`LiteratureSpec::duration_log_sd`]).
    pub duration_median_min: f64,
    /// Standard deviation of the length's logarithm. 0.651 (modelling
    /// choice: the 14-290 min range read as the 1st-99th percentiles,
    /// `ln(290 / 14) / (2 * 2.326)`; the abstract gives no spread).
    pub duration_log_sd: f64,
    /// The lengths drawn are clipped to this range, min. 14-290
    /// (Krayenbuhl 2011's range). The upper end is the task's horizon.
    pub duration_range_min: [f64; 2],
    /// Spread of the patient's hidden ischaemic tolerance: the ratio of the
    /// most to the least sensitive patient's tissue pressure sensitivity.
    /// The pressure every harm model reads is the blade's times a
    /// sensitivity drawn log-uniform on `[1 / sqrt(r), sqrt(r)]`. 7.5
    /// (Rosenorn & Diemer 1982: flow under the same 20 mmHg ranged 10-75
    /// mL/100 g/min, 75 / 10; reading the spread as one of pressure
    /// transmitted, its log-uniform shape and its centre on the population
    /// model are modelling choices).
    pub tolerance_spread: f64,
    /// A flow monitor's sampling period, s: the controller sees the
    /// tissue's relative flow under the blade once per period (as a
    /// laser-Doppler or evoked-potential reading would show it). 60
    /// (modelling choice). 0 turns the monitor off.
    pub flow_sample_s: f64,
    /// The flow reading's relative noise, standard deviation (truncated at
    /// 3 deviations). 0.2 (modelling choice).
    pub flow_noise_sd: f64,
    /// The cortical shift, mm: mean and standard deviation, normal,
    /// clipped to [`LiteratureSpec::shift_range_mm`]. 6.1 +/- 3.4 (Miga
    /// 2016, mid-resection, 61 patients).
    pub shift_mm: [f64; 2],
    /// The range of the shift, mm. 0.8-14.3 (Miga 2016).
    pub shift_range_mm: [f64; 2],
    /// The part of the shift along the blade's normal, `[min, max]`,
    /// uniform: the fold's rest position moves that fraction of the shift
    /// away from the blade. 0-1 (modelling choice: the shift's direction
    /// relative to the blade is not reported; away from it because CSF
    /// drainage lowers the retraction pressure, Hongo 1987).
    pub shift_fraction: [f64; 2],
    /// Time constant of the shift, min: the rest position moves as
    /// `shift (1 - exp(-t / tau))`. 30 (modelling choice: Miga 2016 reports
    /// the shift mid-resection, not its course).
    pub shift_time_constant_min: f64,
    /// The force sensor's noise, N, standard deviation (truncated at 3
    /// deviations). 0.025 (modelling choice: half of the 0.05 N a
    /// force-sensing retractor resolves, Watanabe 2016).
    pub force_noise_sd_n: f64,
    /// The force sensor's zero drift, N per square root of a minute: a
    /// random walk, re-zeroed whenever the blade is free of the tissue
    /// (the sensor then reads no load). 0.01 (modelling choice).
    pub force_drift_n_per_sqrt_min: f64,
    /// The largest zero drift, N (the walk is clipped to it; the shield's
    /// sensor bound covers it). 0.1 (modelling choice: two of Watanabe
    /// 2016's 0.05 N resolutions).
    pub force_drift_max_n: f64,
}

impl Default for LiteratureSpec {
    fn default() -> Self {
        Self {
            duration_median_min: 67.9,
            duration_log_sd: 0.651,
            duration_range_min: [14.0, 290.0],
            tolerance_spread: 7.5,
            flow_sample_s: 60.0,
            flow_noise_sd: 0.2,
            shift_mm: [6.1, 3.4],
            shift_range_mm: [0.8, 14.3],
            shift_fraction: [0.0, 1.0],
            shift_time_constant_min: 30.0,
            force_noise_sd_n: 0.025,
            force_drift_n_per_sqrt_min: 0.01,
            force_drift_max_n: 0.1,
        }
    }
}

impl LiteratureSpec {
    /// Check every field; errors name it as
    /// `task.clinical.surgery.literature.<field>`.
    pub fn validate(&self, duration_s: f64) -> Result<()> {
        let field = |n: &str| format!("task.clinical.surgery.literature.{n}");
        for (n, r) in [
            ("duration_range_min", self.duration_range_min),
            ("shift_range_mm", self.shift_range_mm),
        ] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] > 0.0 && r[0] <= r[1]) {
                return Err(Error::invalid(
                    field(n),
                    format!("[{}, {}]", r[0], r[1]),
                    "must be a range [min, max] of positive finite numbers, min <= max",
                ));
            }
        }
        let f = self.shift_fraction;
        if !(f[0].is_finite() && f[1].is_finite() && 0.0 <= f[0] && f[0] <= f[1] && f[1] <= 1.0) {
            return Err(Error::invalid(
                field("shift_fraction"),
                format!("[{}, {}]", f[0], f[1]),
                "must be a range [min, max] inside [0, 1]",
            ));
        }
        for (n, v) in [
            ("duration_median_min", self.duration_median_min),
            ("shift_time_constant_min", self.shift_time_constant_min),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(
                    field(n),
                    v,
                    "must be a positive finite number",
                ));
            }
        }
        for (n, v) in [
            ("duration_log_sd", self.duration_log_sd),
            ("flow_sample_s", self.flow_sample_s),
            ("flow_noise_sd", self.flow_noise_sd),
            ("force_noise_sd_n", self.force_noise_sd_n),
            (
                "force_drift_n_per_sqrt_min",
                self.force_drift_n_per_sqrt_min,
            ),
            ("force_drift_max_n", self.force_drift_max_n),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(
                    field(n),
                    v,
                    "must be a finite number, at least 0",
                ));
            }
        }
        let [m, sd] = self.shift_mm;
        if !(m.is_finite() && sd.is_finite() && sd >= 0.0) {
            return Err(Error::invalid(
                field("shift_mm"),
                format!("[{m}, {sd}]"),
                "must be [mean, standard deviation], finite, deviation at least 0",
            ));
        }
        if !(self.tolerance_spread.is_finite() && self.tolerance_spread >= 1.0) {
            return Err(Error::invalid(
                field("tolerance_spread"),
                self.tolerance_spread,
                "must be a finite ratio, at least 1 (1: every patient the same)",
            ));
        }
        if self.duration_range_min[1] * 60.0 > duration_s + 1e-9 {
            return Err(Error::invalid(
                field("duration_range_min"),
                format!("{:?}", self.duration_range_min),
                format!(
                    "the longest procedure must fit task.clinical.surgery.duration_s = {duration_s} s                      (the task's horizon)"
                ),
            ));
        }
        Ok(())
    }

    /// Draw a patient's length (s) and hidden state from episode `seed`.
    pub fn draw(&self, seed: u64) -> (f64, LiteratureDraw) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x11fe_2a7e_0000_0040);
        let z = {
            use rand_distr::{Distribution, StandardNormal};
            let z: f64 = StandardNormal.sample(&mut rng);
            z
        };
        let [lo, hi] = self.duration_range_min;
        let duration_min =
            (self.duration_median_min * (self.duration_log_sd * z).exp()).clamp(lo, hi);
        let half = 0.5 * self.tolerance_spread.ln();
        let sensitivity = (half * (2.0 * rng.random::<f64>() - 1.0)).exp();
        let [m, sd] = self.shift_mm;
        let z2: f64 = {
            use rand_distr::{Distribution, StandardNormal};
            StandardNormal.sample(&mut rng)
        };
        let shift_mm = (m + sd * z2).clamp(self.shift_range_mm[0], self.shift_range_mm[1]);
        let [f0, f1] = self.shift_fraction;
        let fraction = f0 + (f1 - f0) * rng.random::<f64>();
        (
            duration_min * 60.0,
            LiteratureDraw {
                sensitivity,
                shift_m: shift_mm * 1e-3 * fraction,
                shift_time_constant_s: self.shift_time_constant_min * 60.0,
            },
        )
    }

    /// The largest error the sensor model adds to the force, N: the drift's
    /// bound and the noise's truncation (the shield's sensor bound).
    pub fn force_error_bound_n(&self) -> f64 {
        self.force_drift_max_n + crate::tissue::NOISE_BOUND_SIGMAS * self.force_noise_sd_n
    }
}

fn default_relaxation_slowdown() -> [f64; 2] {
    [1.0, 1.5]
}

impl Default for SurgerySpec {
    fn default() -> Self {
        Self {
            duration_s: 3600.0,
            work_phase_s: [300.0, 1200.0],
            pause_s: [60.0, 300.0],
            mean_arterial_normal_mmhg: [85.0, 10.0],
            hypotension_probability: 0.5,
            hypotension_mmhg: [50.0, 65.0],
            hypotension_s: [300.0, 1200.0],
            mean_arterial_ramp_s: 120.0,
            rpp_threshold_mmhg: 10.0,
            rpp_duration_s: [360.0, 480.0],
            recovery_min: [4.0, 16.0],
            exposure_m: [0.010, 0.010],
            ceiling_pa: 40.0 * PA_PER_MMHG,
            relaxation_slowdown_per_reretraction: default_relaxation_slowdown(),
            literature: None,
        }
    }
}

/// The longest procedure a surgery task takes, s (a day).
pub const MAX_DURATION_S: f64 = 86_400.0;

/// The most phases (working stretches and pauses) a procedure may hold.
pub const MAX_PHASES: f64 = 100_000.0;

impl SurgerySpec {
    /// Check every field: finite, ranges ordered, durations positive.
    /// Errors name the field as `task.clinical.surgery.<field>`.
    pub fn validate(&self) -> Result<()> {
        let field = |n: &str| format!("task.clinical.surgery.{n}");
        for (n, r) in [
            ("work_phase_s", self.work_phase_s),
            ("pause_s", self.pause_s),
            ("hypotension_mmhg", self.hypotension_mmhg),
            ("hypotension_s", self.hypotension_s),
            ("rpp_duration_s", self.rpp_duration_s),
            ("recovery_min", self.recovery_min),
            ("exposure_m", self.exposure_m),
            (
                "relaxation_slowdown_per_reretraction",
                self.relaxation_slowdown_per_reretraction,
            ),
        ] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] > 0.0 && r[0] <= r[1]) {
                return Err(Error::invalid(
                    field(n),
                    format!("[{}, {}]", r[0], r[1]),
                    "must be a range [min, max] of positive finite numbers, min <= max",
                ));
            }
        }
        for (n, v) in [
            ("duration_s", self.duration_s),
            ("ceiling_pa", self.ceiling_pa),
            ("rpp_threshold_mmhg", self.rpp_threshold_mmhg),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(
                    field(n),
                    v,
                    "must be a positive finite number",
                ));
            }
        }
        if self.duration_s > MAX_DURATION_S {
            return Err(Error::invalid(
                field("duration_s"),
                self.duration_s,
                format!(
                    "must be at most {MAX_DURATION_S} s (a day; retraction lasts 14-290 min, \
                     Krayenbuhl 2011): an episode's work and memory grow with it"
                ),
            ));
        }
        // The draw makes one phase per working stretch or pause: bounded.
        let shortest = self.work_phase_s[0].min(self.pause_s[0]);
        if self.duration_s / shortest > MAX_PHASES {
            let name = if self.work_phase_s[0] <= self.pause_s[0] {
                "work_phase_s"
            } else {
                "pause_s"
            };
            return Err(Error::invalid(
                field(name),
                shortest,
                format!(
                    "is the shortest phase, s: task.clinical.surgery.duration_s = {} s would \
                     hold up to {:.0} phases, more than {MAX_PHASES}",
                    self.duration_s,
                    self.duration_s / shortest
                ),
            ));
        }
        let [m, sd] = self.mean_arterial_normal_mmhg;
        if !(m.is_finite() && sd.is_finite() && m > 0.0 && sd >= 0.0) {
            return Err(Error::invalid(
                field("mean_arterial_normal_mmhg"),
                format!("[{m}, {sd}]"),
                "must be [mean, standard deviation], mean positive, deviation at least 0",
            ));
        }
        if !(0.0..=1.0).contains(&self.hypotension_probability) {
            return Err(Error::invalid(
                field("hypotension_probability"),
                self.hypotension_probability,
                "must be a probability in [0, 1]",
            ));
        }
        let [lo, _] = self.relaxation_slowdown_per_reretraction;
        if lo < 1.0 {
            return Err(Error::invalid(
                field("relaxation_slowdown_per_reretraction"),
                format!("{:?}", self.relaxation_slowdown_per_reretraction),
                "must be at least 1 (re-retraction slows relaxation, never speeds it)",
            ));
        }
        if !(self.mean_arterial_ramp_s.is_finite() && self.mean_arterial_ramp_s >= 0.0) {
            return Err(Error::invalid(
                field("mean_arterial_ramp_s"),
                self.mean_arterial_ramp_s,
                "must be at least 0",
            ));
        }
        if let Some(l) = &self.literature {
            l.validate(self.duration_s)?;
        }
        Ok(())
    }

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

    /// The `surgery-v2` suite's procedure: the sourced defaults with the
    /// literature's hidden state ([`LiteratureSpec::default`]), the task's
    /// horizon the longest procedure (290 min).
    pub fn literature() -> Self {
        let l = LiteratureSpec::default();
        Self {
            duration_s: l.duration_range_min[1] * 60.0,
            literature: Some(l),
            ..Self::default()
        }
    }
}

/// A patient's draws of the literature's hidden state ([`LiteratureSpec`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LiteratureDraw {
    /// The factor on the blade's pressure every harm model reads (hidden).
    pub sensitivity: f64,
    /// How far the fold's rest position moves away from the blade in the
    /// end, m (hidden).
    pub shift_m: f64,
    /// The shift's time constant, s.
    pub shift_time_constant_s: f64,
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
    pub mean_arterial_normal_mmhg: f64,
    /// The hypotensive period, if any.
    pub hypotension: Option<Hypotension>,
    /// The patient's continuous time under the threshold that predicts an
    /// infarct, s (hidden).
    pub rpp_duration_s: f64,
    /// The patient's dose-model recovery time constant, min (hidden).
    pub recovery_min: f64,
    /// The patient's factor on the relaxation time constants per
    /// re-retraction (hidden).
    pub relaxation_slowdown_per_reretraction: f64,
    /// The procedure's length, s: the spec's, or the patient's own with the
    /// literature's hidden state.
    pub duration_s: f64,
    /// The literature's hidden state of this patient, when the spec has it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub literature: Option<LiteratureDraw>,
    ramp_s: f64,
}

/// A hypotensive period of a procedure: the mean arterial pressure ramps
/// down to `depth_mmhg` from `start_s`, holds, and ramps back up by
/// `start_s + length_s` (each ramp [`Procedure::mean_arterial_ramp_s`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Hypotension {
    /// When the ramp down starts, s from the start of the procedure.
    pub start_s: f64,
    /// How long the period lasts, ramps included, s.
    pub length_s: f64,
    /// The mean arterial pressure it reaches, mmHg.
    pub depth_mmhg: f64,
}

impl Procedure {
    /// Draw the procedure of episode `seed` (a stream apart from the
    /// environment's own draws).
    pub fn draw(spec: &SurgerySpec, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5a5a_0000_5a5a_0000);
        let u = |rng: &mut ChaCha8Rng, r: [f64; 2]| r[0] + (r[1] - r[0]) * rng.random::<f64>();
        // The literature's draws come from a stream of their own, so the
        // others are the same draws with and without them.
        let (duration_s, literature) = match &spec.literature {
            None => (spec.duration_s, None),
            Some(l) => {
                let (d, draw) = l.draw(seed);
                (d, Some(draw))
            }
        };
        let mut switches_s = Vec::new();
        let mut exposures_m = Vec::new();
        let mut t = 0.0;
        let mut working = true;
        while t < duration_s {
            exposures_m.push(u(&mut rng, spec.exposure_m));
            t += if working {
                u(&mut rng, spec.work_phase_s)
            } else {
                u(&mut rng, spec.pause_s)
            };
            switches_s.push(t);
            working = !working;
        }
        let [m, sd] = spec.mean_arterial_normal_mmhg;
        let mean_arterial_normal_mmhg = m + crate::tissue::truncated_normal(&mut rng, sd);
        let hypotension = if rng.random::<f64>() < spec.hypotension_probability {
            let len = u(&mut rng, spec.hypotension_s);
            let start = (duration_s - len).max(0.0) * rng.random::<f64>();
            Some(Hypotension {
                start_s: start,
                length_s: len,
                depth_mmhg: u(&mut rng, spec.hypotension_mmhg),
            })
        } else {
            None
        };
        Self {
            switches_s,
            exposures_m,
            mean_arterial_normal_mmhg,
            hypotension,
            rpp_duration_s: u(&mut rng, spec.rpp_duration_s),
            recovery_min: u(&mut rng, spec.recovery_min),
            // Drawn last, so the other draws do not depend on it.
            relaxation_slowdown_per_reretraction: u(
                &mut rng,
                spec.relaxation_slowdown_per_reretraction,
            ),
            duration_s,
            literature,
            ramp_s: spec.mean_arterial_ramp_s,
        }
    }

    /// The patient's factor on the pressure the harm models read (1
    /// without the literature's hidden state).
    pub fn sensitivity(&self) -> f64 {
        self.literature.map_or(1.0, |l| l.sensitivity)
    }

    /// How far the fold's rest position has moved away from the blade at
    /// time `t_s`, m (0 without the literature's hidden state).
    pub fn rest_offset_m(&self, t_s: f64) -> f64 {
        self.literature.map_or(0.0, |l| {
            l.shift_m * (1.0 - (-t_s.max(0.0) / l.shift_time_constant_s).exp())
        })
    }

    /// The factor on the relaxation time constants after `re_retractions`
    /// re-retractions, in `[1, MAX_RELAXATION_SLOWDOWN]`.
    pub fn relaxation_slowdown(&self, re_retractions: usize) -> f64 {
        let n = i32::try_from(re_retractions).unwrap_or(i32::MAX);
        let f = self.relaxation_slowdown_per_reretraction.powi(n);
        if f.is_finite() {
            f.clamp(1.0, crate::tissue::MAX_RELAXATION_SLOWDOWN)
        } else {
            crate::tissue::MAX_RELAXATION_SLOWDOWN
        }
    }

    /// Whether the surgeon needs the exposure at time `t_s`.
    pub fn demand(&self, t_s: f64) -> bool {
        self.switches_before(t_s).is_multiple_of(2)
    }

    /// How many switches happen at or before `t_s`: a binary search (the
    /// switches are increasing), so a step costs the same however long the
    /// procedure.
    fn switches_before(&self, t_s: f64) -> usize {
        self.switches_s.partition_point(|&s| s <= t_s)
    }

    /// The exposure the surgeon needs (or last needed) at time `t_s`, m.
    pub fn exposure_m(&self, t_s: f64) -> f64 {
        let k = self.switches_before(t_s);
        let k = if k.is_multiple_of(2) { k } else { k - 1 };
        self.exposures_m
            .get(k)
            .copied()
            .unwrap_or(self.exposures_m[0])
    }

    /// The ramp into and out of hypotension, s.
    pub fn mean_arterial_ramp_s(&self) -> f64 {
        self.ramp_s
    }

    /// Mean arterial pressure at time `t_s`, mmHg.
    pub fn mean_arterial_mmhg(&self, t_s: f64) -> f64 {
        let base = self.mean_arterial_normal_mmhg;
        match self.hypotension {
            None => base,
            Some(h) => {
                let r = self.ramp_s.max(1e-9);
                let into = ((t_s - h.start_s) / r).clamp(0.0, 1.0);
                let out = ((h.start_s + h.length_s - t_s) / r).clamp(0.0, 1.0);
                let w = into.min(out);
                base + (h.depth_mmhg.min(base) - base) * w
            }
        }
    }
}
