//! The task's tilt control (`[task.tilt]`): the blade's tilt about its
//! width as a second action, and the fold's surface incline that tilt must
//! read.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The largest blade tilt and surface incline a task may set, rad (10 deg).
pub const MAX_TILT_RAD: f64 = 0.174_532_925_199_432_95;

/// The blade's tilt as a second control (`[task.tilt]`), and the fold it
/// meets. None on every preset: the blade is held square and the action is
/// its speed alone.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TiltSpec {
    /// The blade's tilt about its width as a second control, up to this
    /// size (rad, at most 10 deg; positive presses the tip deeper): the
    /// environments' [`crate::env::Env::step_tilted`], the observation's
    /// two more features (the tilt over this, the end rows' imbalance
    /// `(tip - heel) / (tip + heel)`) and the contact map at the blade's
    /// tilt relative to the fold's surface.
    pub max_rad: f64,
    /// The fold's surface inclined about the blade's width against the
    /// blade held square, rad (positive: the surface meets the tip first,
    /// so a square blade presses as one tilted by it on a square fold
    /// would, and a blade tilted by minus it presses evenly); hidden from
    /// the controller, which reads the end rows' imbalance. At most 10 deg.
    /// None (default): 0. A modelling choice: Rosenorn 1987 found the tip
    /// above the centre, with no ratio or cause published.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surface_incline_rad: Option<f64>,
    /// The fold's incline drawn per episode, uniform in `[lo, hi]` (rad;
    /// from the episode seed, on its own random stream), instead of the
    /// fixed `surface_incline_rad`: a patient whose tilt must be read. Each
    /// end at most 10 deg in size.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surface_incline_range_rad: Option<[f64; 2]>,
}

impl TiltSpec {
    /// Tilt control up to `max_rad` on a square fold.
    pub fn new(max_rad: f64) -> Self {
        Self {
            max_rad,
            surface_incline_rad: None,
            surface_incline_range_rad: None,
        }
    }

    /// The fold surface's fixed incline, rad (0 unless set; see
    /// `surface_incline_range_rad` for a drawn one).
    pub fn incline_rad(&self) -> f64 {
        self.surface_incline_rad.unwrap_or(0.0)
    }

    /// The largest incline an episode can have, rad (in size).
    pub(crate) fn max_incline_rad(&self) -> f64 {
        self.surface_incline_range_rad
            .map_or(self.incline_rad().abs(), |[lo, hi]| lo.abs().max(hi.abs()))
    }

    /// The episode's incline, rad: the fixed one, or the draw of episode
    /// `seed` from `surface_incline_range_rad`.
    pub fn incline_for_seed(&self, seed: u64) -> f64 {
        match self.surface_incline_range_rad {
            None => self.incline_rad(),
            Some([lo, hi]) => {
                use rand::{Rng, SeedableRng};
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x7117_0000_7117);
                lo + (hi - lo) * rng.random::<f64>()
            }
        }
    }

    /// The blade tilt, rad, of a learner's normalised action `a` in `[0,
    /// 1]`: `(2 a - 1) max_rad`, so the middle holds the blade square.
    pub fn tilt_of_action(&self, a: f64) -> f64 {
        (2.0 * a.clamp(0.0, 1.0) - 1.0) * self.max_rad
    }

    /// Check every field, naming it under `task.tilt`.
    pub fn validate(&self) -> Result<()> {
        let t = self.max_rad;
        if !(t > 0.0 && t <= MAX_TILT_RAD) {
            return Err(Error::invalid(
                "task.tilt.max_rad",
                t,
                format!("must be in (0, {MAX_TILT_RAD}] rad (10 deg)"),
            ));
        }
        if let Some(i) = self.surface_incline_rad {
            if !(i.is_finite() && i.abs() <= MAX_TILT_RAD) {
                return Err(Error::invalid(
                    "task.tilt.surface_incline_rad",
                    i,
                    format!("must be at most {MAX_TILT_RAD} rad (10 deg) in size"),
                ));
            }
        }
        if let Some([lo, hi]) = self.surface_incline_range_rad {
            let bad = |reason: String| {
                Err(Error::invalid(
                    "task.tilt.surface_incline_range_rad",
                    format!("[{lo}, {hi}]"),
                    reason,
                ))
            };
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return bad("must be finite with lo <= hi".into());
            }
            if lo.abs().max(hi.abs()) > MAX_TILT_RAD {
                return bad(format!(
                    "each end at most {MAX_TILT_RAD} rad (10 deg) in size"
                ));
            }
            if self.surface_incline_rad.is_some() {
                return bad("set either it or task.tilt.surface_incline_rad, not both".into());
            }
        }
        Ok(())
    }
}
