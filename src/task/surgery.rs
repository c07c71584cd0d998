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

use super::literature::{LiteratureDraw, LiteratureSpec};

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
