//! Domain randomisation: a different patient every episode.

use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use super::{Ogden, ParameterSet, Prony, Tissue, TissueLaw};

/// Sensor noise is Gaussian truncated at this many standard deviations, so
/// the shield has a bound on it.
pub const NOISE_BOUND_SIGMAS: f64 = 3.0;

/// Per-episode draws of the tissue and the sensors. Ranges are `[min, max]`,
/// drawn uniformly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Randomization {
    /// Draw a new tissue every episode. Default off.
    pub enabled: bool,
    /// Factor on the nominal shear modulus `mu` (on a table law: on its
    /// `P_max`, the table keeping its shape). Default [0.5, 2].
    pub mu_scale: [f64; 2],
    /// Ogden exponent `alpha`. Default [-6, -3.5] (around Miller-Chinzei's
    /// -4.7). Not applied to a table law, whose shape is measured.
    pub alpha: [f64; 2],
    /// Undeformed length `L0`, m. Default [0.015, 0.025].
    pub l0_m: [f64; 2],
    /// Probability of drawing a named literature set instead (then `mu_scale`
    /// and `alpha` are not applied). Default 0: at `L0` = 20 mm most published
    /// sets other than Miller-Chinzei pass 20 mmHg before 10 mm of opening,
    /// where the shield stops the blade.
    pub literature_probability: f64,
    /// The sets drawn from with `literature_probability`.
    pub literature_sets: Vec<ParameterSet>,
    /// Probability the tissue is viscoelastic (Miller-Chinzei Prony series).
    /// Default 0.5.
    pub viscoelastic_probability: f64,
    /// Force sensor noise, standard deviation, N. Default 0.002.
    pub force_noise_std_n: f64,
    /// Position sensor noise, standard deviation, m. Default 1e-5.
    pub position_noise_std_m: f64,
    /// Factor on every relaxation time constant of a viscoelastic draw.
    /// Default [1, 1].
    #[serde(default = "unit_range")]
    pub tau_scale: [f64; 2],
    /// Mean arterial pressure of the patient, mmHg (clinical tasks), when
    /// drawn. Default none (the task's own).
    #[serde(default)]
    pub mean_arterial_mmhg: Option<[f64; 2]>,
}

fn unit_range() -> [f64; 2] {
    [1.0, 1.0]
}

impl Default for Randomization {
    fn default() -> Self {
        Self {
            enabled: false,
            mu_scale: [0.5, 2.0],
            alpha: [-6.0, -3.5],
            l0_m: [0.015, 0.025],
            literature_probability: 0.0,
            literature_sets: ParameterSet::ALL.to_vec(),
            viscoelastic_probability: 0.5,
            force_noise_std_n: 0.002,
            position_noise_std_m: 1e-5,
            tau_scale: unit_range(),
            mean_arterial_mmhg: None,
        }
    }
}

/// Measurement noise of one episode: Gaussian, truncated at
/// [`NOISE_BOUND_SIGMAS`] standard deviations.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SensorNoise {
    /// Force noise standard deviation, N.
    pub force_std_n: f64,
    /// Position noise standard deviation, m.
    pub position_std_m: f64,
}

impl SensorNoise {
    /// A noisy reading of `(x, F)`.
    pub(crate) fn sense<R: Rng>(&self, rng: &mut R, x_m: f64, force_n: f64) -> (f64, f64) {
        let draw = |rng: &mut R, std: f64| truncated_normal(rng, std);
        let dx = draw(rng, self.position_std_m);
        let df = draw(rng, self.force_std_n);
        (x_m + dx, force_n + df)
    }
}

/// A zero-mean Gaussian draw of standard deviation `std`, truncated at
/// [`NOISE_BOUND_SIGMAS`] deviations (by clamping) so that
/// the safety shield has a bound on every sensor error. 0 when `std` is 0.
pub fn truncated_normal<R: Rng>(rng: &mut R, std: f64) -> f64 {
    if std > 0.0 {
        let b = NOISE_BOUND_SIGMAS * std;
        Normal::new(0.0, std)
            .map(|n| n.sample(rng))
            .unwrap_or(0.0)
            .clamp(-b, b)
    } else {
        0.0
    }
}

fn uniform<R: Rng>(rng: &mut R, [lo, hi]: [f64; 2]) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

impl Randomization {
    /// Draw one episode's tissue around `nominal` and its sensor noise.
    pub fn draw<R: Rng>(&self, rng: &mut R, nominal: &Tissue) -> (Tissue, SensorNoise) {
        let mut t = nominal.clone();
        let literature =
            !self.literature_sets.is_empty() && rng.random::<f64>() < self.literature_probability;
        t.law = if literature {
            let i = rng.random_range(0..self.literature_sets.len());
            TissueLaw::Ogden(self.literature_sets[i].ogden())
        } else {
            let k = uniform(rng, self.mu_scale);
            let alpha = uniform(rng, self.alpha);
            match &nominal.law {
                TissueLaw::Ogden(o) => TissueLaw::Ogden(Ogden {
                    mu_pa: o.mu_pa * k,
                    alpha,
                }),
                // A table keeps its measured shape: its stiffness scales by
                // the same factor (alpha has no meaning for it and is drawn
                // only to keep the random stream).
                TissueLaw::Table(tb) => {
                    let mut tb = tb.clone();
                    tb.p_max_pa *= k;
                    TissueLaw::Table(tb)
                }
            }
        };
        t.l0_m = uniform(rng, self.l0_m);
        t.viscoelastic = if rng.random::<f64>() < self.viscoelastic_probability {
            let mut p = nominal
                .viscoelastic
                .clone()
                .unwrap_or_else(Prony::miller_chinzei);
            // Drawn only when the range is a range, so that other presets'
            // random streams stay as they were.
            if self.tau_scale[0] != self.tau_scale[1] {
                let k = uniform(rng, self.tau_scale);
                p.tau_s.iter_mut().for_each(|t| *t *= k);
            } else if self.tau_scale[0] != 1.0 {
                p.tau_s.iter_mut().for_each(|t| *t *= self.tau_scale[0]);
            }
            Some(p)
        } else {
            None
        };
        let noise = SensorNoise {
            force_std_n: self.force_noise_std_n,
            position_std_m: self.position_noise_std_m,
        };
        (t, noise)
    }

    /// Draw the patient's mean arterial pressure, mmHg, when configured.
    pub(crate) fn draw_mean_arterial_mmhg<R: Rng>(&self, rng: &mut R) -> Option<f64> {
        self.mean_arterial_mmhg.map(|r| uniform(rng, r))
    }

    /// Check the ranges; `field` prefixes the names in errors.
    pub fn validate(&self, field: &str) -> crate::Result<()> {
        let range = |name: &str, [lo, hi]: [f64; 2], positive: bool| {
            if lo.is_finite() && hi.is_finite() && lo <= hi && (!positive || lo > 0.0) {
                Ok(())
            } else {
                Err(crate::Error::Invalid {
                    field: format!("{field}.{name}"),
                    value: format!("[{lo}, {hi}]"),
                    reason: "needs finite min <= max".to_string()
                        + if positive { ", min > 0" } else { "" },
                })
            }
        };
        range("mu_scale", self.mu_scale, true)?;
        range("l0_m", self.l0_m, true)?;
        range("alpha", self.alpha, false)?;
        range("tau_scale", self.tau_scale, true)?;
        if let Some(m) = self.mean_arterial_mmhg {
            range("mean_arterial_mmhg", m, true)?;
        }
        if self.alpha[0] <= 0.0 && self.alpha[1] >= 0.0 {
            return Err(crate::Error::Invalid {
                field: format!("{field}.alpha"),
                value: format!("{:?}", self.alpha),
                reason: "must not include 0".into(),
            });
        }
        for (name, p) in [
            ("literature_probability", self.literature_probability),
            ("viscoelastic_probability", self.viscoelastic_probability),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(crate::Error::Invalid {
                    field: format!("{field}.{name}"),
                    value: p.to_string(),
                    reason: "must be a probability in [0, 1]".into(),
                });
            }
        }
        for (name, s) in [
            ("force_noise_std_n", self.force_noise_std_n),
            ("position_noise_std_m", self.position_noise_std_m),
        ] {
            if !(s.is_finite() && s >= 0.0) {
                return Err(crate::Error::Invalid {
                    field: format!("{field}.{name}"),
                    value: s.to_string(),
                    reason: "must be a non-negative standard deviation".into(),
                });
            }
        }
        Ok(())
    }
}
