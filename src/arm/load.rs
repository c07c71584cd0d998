//! The tissue's load on the fold, as the world sees it.

/// The tissue's resistance as the world sees it: a force along the retraction
/// axis as a function of the fold's displacement, with internal state
/// (viscoelastic relaxation) advanced once per physics substep.
pub trait TissueLoad {
    /// Forgets the loading history (start of an episode).
    fn reset(&mut self);
    /// Advances the tissue by `dt_s` at fold displacement `x_m` (m, >= 0) and
    /// returns the force it exerts against the blade, N (positive resists
    /// retraction).
    fn advance(&mut self, x_m: f64, dt_s: f64) -> f64;
    /// Instantaneous (elastic, unrelaxed) tangent stiffness of the tissue at
    /// fold displacement `x_m`, N/m: what sets the fold's natural frequency
    /// and, with the tissue's loss tangent, its damping. Default 0.
    fn stiffness_n_per_m(&self, _x_m: f64) -> f64 {
        0.0
    }
}

/// A tissue that does not push back (free fold), for tests of the arm alone.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoTissue;

impl TissueLoad for NoTissue {
    fn reset(&mut self) {}
    fn advance(&mut self, _x_m: f64, _dt_s: f64) -> f64 {
        0.0
    }
}
