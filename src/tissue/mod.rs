//! The tissue's constitutive law: pure functions of the fold's displacement
//! and a small state for viscoelastic memory. No physics engine here.

mod loading;
mod ogden;
mod params;
mod prony_fit;
mod randomize;
mod table;
mod viscoelastic;

pub use loading::Loading;
pub use ogden::Ogden;
pub use params::ParameterSet;
pub use prony_fit::{
    clinical_relaxation_points, fit_prony, half_time_s, PronyFit, RelaxationPoint,
    AMEDIEU_2004_RELAXATION, CLINICAL_TAU_S, HONGO_1987_HALF_TIME_S,
};
pub use randomize::{truncated_normal, Randomization, SensorNoise, NOISE_BOUND_SIGMAS};
pub use table::ForceTable;
pub use viscoelastic::{Prony, QlvState, MAX_RELAXATION_SLOWDOWN};

/// Pascals per millimetre of mercury.
pub const PA_PER_MMHG: f64 = 133.322;

/// Convert a pressure from Pa to mmHg.
pub fn pa_to_mmhg(pressure_pa: f64) -> f64 {
    pressure_pa / PA_PER_MMHG
}

/// The elastic law relating stretch to nominal stress.
#[derive(Clone, Debug, PartialEq)]
pub enum TissueLaw {
    /// One-term Ogden (analytic).
    Ogden(Ogden),
    /// A tabulated normalised force curve (seed Eqs. 3-5).
    Table(ForceTable),
}

/// A tissue fold under a retractor blade.
#[derive(Clone, Debug, PartialEq)]
pub struct Tissue {
    /// The elastic law.
    pub law: TissueLaw,
    /// Undeformed length of the retracted tissue `L0`, m (stretch
    /// `l = 1 + x / L0` in tension, `1 - x / L0` in compression).
    pub l0_m: f64,
    /// Whether the blade stretches the tissue (the seed's reading of the
    /// fold's opening) or compresses it (the tissue under the blade).
    pub loading: Loading,
    /// Blade contact area `A`, m^2 (force `F = A P`).
    pub area_m2: f64,
    /// Quasi-linear viscoelastic relaxation, if any.
    pub viscoelastic: Option<Prony>,
}

impl Default for Tissue {
    /// Miller-Chinzei tissue, `L0` = 20 mm, in tension, 8 cm^2 blade, elastic.
    fn default() -> Self {
        Self {
            law: TissueLaw::Ogden(ParameterSet::MillerChinzei2002.ogden()),
            l0_m: 0.020,
            loading: Loading::Tension,
            area_m2: 8.0e-4,
            viscoelastic: None,
        }
    }
}

impl Tissue {
    /// Stretch at displacement `x_m`, dimensionless: `l = 1 + x / L0` in
    /// tension (seed Eq. 3), `l = 1 - x / L0` in compression.
    #[inline]
    pub fn stretch(&self, x_m: f64) -> f64 {
        match self.loading {
            Loading::Tension => 1.0 + x_m / self.l0_m,
            Loading::Compression => 1.0 - x_m / self.l0_m,
        }
    }

    /// Stress resisting the blade at displacement `x_m`, Pa (instantaneous
    /// elastic response), positive for `x > 0` in either loading: the
    /// nominal stress `P(l)` in tension, `-P(l)` in compression (where
    /// `P(l) < 0`).
    ///
    /// A table law is read at the same stretch, with the table's sign
    /// convention that of `P` (positive in tension), so a table used in
    /// compression must tabulate stretches below 1 (the configuration
    /// checks it covers the task's travel). In compression at `x >= L0`
    /// (`l <= 0`, the column crushed to nothing) the stress is `+inf`, the
    /// limit of `-P(l)` as `l -> 0+` for every Ogden exponent; validated
    /// configurations never get there (`task.deformation_limit_m < L0`).
    #[inline]
    pub fn stress_pa(&self, x_m: f64) -> f64 {
        let l = self.stretch(x_m);
        let p = match &self.law {
            TissueLaw::Ogden(o) => o.nominal_stress_pa(l),
            // Seed Algorithm 3 subtracts the force at x = 0 so the table starts at zero.
            TissueLaw::Table(t) => t.p_max_pa * (t.force_norm_at(l) - t.force_norm_at(1.0)),
        };
        match self.loading {
            Loading::Tension => p,
            Loading::Compression if l <= 0.0 => f64::INFINITY,
            Loading::Compression => -p,
        }
    }

    /// Elastic (instantaneous) reaction force at displacement `x_m`, N:
    /// `F = A P(l)` in tension, `F = -A P(l)` in compression (positive
    /// resists the blade in both).
    #[inline]
    pub fn elastic_force_n(&self, x_m: f64) -> f64 {
        self.area_m2 * self.stress_pa(x_m)
    }

    /// Instantaneous tangent stiffness `dF/dx` at displacement `x_m` (m,
    /// clamped at 0), N/m, by a central difference of the elastic force
    /// over 1 um (a one-sided one at the undeformed state).
    pub(crate) fn elastic_stiffness_n_per_m(&self, x_m: f64) -> f64 {
        const H_M: f64 = 1e-6;
        let x = x_m.max(0.0);
        let lo = (x - H_M).max(0.0);
        let hi = x + H_M;
        let k = (self.elastic_force_n(hi) - self.elastic_force_n(lo)) / (hi - lo);
        if k.is_finite() {
            k.max(0.0)
        } else {
            0.0
        }
    }

    /// Contact pressure of a force on the blade, Pa.
    #[inline]
    pub fn pressure_pa(&self, force_n: f64) -> f64 {
        force_n / self.area_m2
    }

    /// The pressure at `x_m` held for ever after a monotone opening, Pa:
    /// `g_inf P_e(x)` (the elastic pressure when not viscoelastic). No
    /// loading history that only advances reaches `x_m` with less.
    pub fn relaxed_pressure_pa(&self, x_m: f64) -> f64 {
        let g_inf = self.viscoelastic.as_ref().map_or(1.0, Prony::g_inf);
        g_inf * self.pressure_pa(self.elastic_force_n(x_m))
    }
}

/// A tissue's time-dependent state: the viscoelastic memory, if any, and
/// how much more slowly than at first the tissue now relaxes.
#[derive(Clone, Debug, PartialEq)]
pub struct TissueState {
    qlv: Option<QlvState>,
    /// Factor (at least 1) on every relaxation time constant: relaxation
    /// that weakens with each re-retraction of the same area (Hongo 1987).
    relaxation_slowdown: f64,
}

impl Default for TissueState {
    fn default() -> Self {
        Self {
            qlv: None,
            relaxation_slowdown: 1.0,
        }
    }
}

impl TissueState {
    /// A relaxed, undeformed state for `tissue`.
    pub fn new(tissue: &Tissue) -> Self {
        Self {
            qlv: tissue.viscoelastic.as_ref().map(QlvState::new),
            relaxation_slowdown: 1.0,
        }
    }

    /// Forget all history (and any slowdown).
    pub fn reset(&mut self) {
        if let Some(q) = &mut self.qlv {
            q.reset();
        }
        self.relaxation_slowdown = 1.0;
    }

    /// From now on the relaxation time constants are `factor` (at least 1;
    /// anything else reads as 1) times the tissue's own: the attenuation
    /// rate of the retraction pressure falls when the same area is
    /// retracted again (Hongo et al. 1987, J Neurosurg 66:270).
    pub fn set_relaxation_slowdown(&mut self, factor: f64) {
        self.relaxation_slowdown = if factor.is_finite() {
            factor.clamp(1.0, MAX_RELAXATION_SLOWDOWN)
        } else {
            1.0
        };
    }

    /// The factor on the relaxation time constants now.
    pub fn relaxation_slowdown(&self) -> f64 {
        self.relaxation_slowdown
    }

    /// Advance `dt_s` seconds to displacement `x_m` (reached linearly) and
    /// return the reaction force, N (relaxed when viscoelastic).
    pub fn advance(&mut self, tissue: &Tissue, x_m: f64, dt_s: f64) -> f64 {
        let elastic = tissue.elastic_force_n(x_m);
        match (&mut self.qlv, &tissue.viscoelastic) {
            (Some(q), Some(p)) => q.advance_slowed(p, elastic, dt_s, self.relaxation_slowdown),
            _ => elastic,
        }
    }
}
