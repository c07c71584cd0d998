//! The safety shield: a filter between any policy and the blade, independent
//! of the policy. It never commands beyond `v_max`, never steps past the
//! deformation limit, and allows an advance only when a certified bound on
//! the pressure after the step stays under the limit (20 mmHg by default,
//! Rosenorn & Diemer 1985). When the sensed pressure is over the limit
//! anyway, it backs the blade off until it is under again.
//!
//! # The guarantee
//!
//! Let `P(t)` be the true contact pressure, `(x_s, P_s)` the sensed
//! displacement and pressure before a step, `n_x`, `n_P` the bounds on the
//! sensor errors (`|x - x_s| <= n_x`, `|P - P_s| <= n_P`; the sensors are
//! Gaussian truncated at [`NOISE_BOUND_SIGMAS`] standard deviations), and
//! `K(a, b)` an upper bound on the instantaneous (elastic) pressure
//! stiffness `dP_e/dx` over `[a, b]` for every tissue the configuration
//! allows ([`SafetyEnvelope`]). Under quasi-linear viscoelasticity
//! `F(t) = integral g(t - s) dF_e(s)` with `g(0) = 1`, `g` non-increasing and
//! a non-negative elastic force, two inequalities hold for a step that moves
//! the blade from `x` to `x + dx` (`dx >= 0`):
//!
//! 1. `P' <= P + K(x, x + dx) dx + R` (the increment is at most the elastic
//!    one, plus `R`, the recovery of memory left by earlier unloading; `R =
//!    0` for a history without unloading);
//! 2. `P' <= P_e,max(x + dx)` (integrating by parts, `F(t) = F_e(t) -
//!    integral F_e(s) (-g'(t - s)) ds <= F_e(t)`: the viscoelastic force never
//!    exceeds the elastic one at the same displacement), where `P_e,max` is
//!    the integral of `K` from 0.
//!
//! With `x` in `[x_s - n_x, x_s + n_x]` and `P <= P_s + n_P`, the shield
//! allows the largest speed `v` (up to the command) with
//! `min(P_s + n_P + K(x_s - n_x, x_s + n_x + v Ts) v Ts + R,
//! P_e,max(x_s + n_x + v Ts)) <= P_limit`. In the kinematic model (seed
//! Eq. 2, `dx = v Ts` exactly) the pressure after every step is then under
//! the limit, from the first step on, **provided** the tissue is one the
//! envelope covers (the nominal tissue, the episode's actual tissue and the
//! whole randomisation range), its law is the one-term Ogden or a table,
//! elastic or quasi-linear viscoelastic, and the sensor errors are within
//! their bounds. After a retreat (a release, or the shield's own back-off)
//! the memory's recovery is not bounded a priori: the shield takes for `R`
//! the rise it measured over the last step that did not advance (at rest
//! after unloading every Prony term's recovery is a falling exponential, so
//! the last rise bounds the next), and when standing still is not
//! certified it retreats to where the envelope certifies the pressure. That
//! part is a measured property, searched for violations by the adversarial
//! tests, not a theorem. In the arm, the blade does not move by exactly
//! `v Ts`: there a guard on the sensed contact force at every physics
//! substep and a cap on the position loop's reference complete it (see
//! [`crate::arm::SubstepGuard`]); the bound is then a measured property
//! (tests), not a theorem, because the fold's inertia and the contact's
//! compliance add to the tissue law.
//!
//! With `task.shield.peak_cell_m` set, the limit applies to the contact
//! map's peak cell instead of the blade's mean ([`PeakRatio`]): the bounds
//! above are multiplied by a bound on the peak-to-mean ratio over the depths
//! the step may cross (the elastic one by the ratio at each depth), and the
//! sensed pressure is read as the peak cell's by the ratio's bound at the
//! sensed depth. The ratio's bound is tabulated from the map of every
//! covered tissue, so that part is certified on the map's model at its
//! tabulated depths, and between them searched by the tests
//! (`tests/spec/peak_shield.rs`).
//!
//! Outside the assumptions (a tissue stiffer than the envelope, a wrong
//! relaxation model, noise beyond its bound) the pressure can pass the
//! limit; the shield then retreats the blade, [`SafetyEnvelope`]'s stiffness
//! times the excess at a time, until the sensed pressure is under the limit
//! again. Retreats are counted and are not the seed's "closing again".
//!
//! The module's files: `intervention.rs` (why the shield changed a command,
//! the sensors' error bounds), `envelope.rs` (the stiffness bound over every
//! allowed tissue), `peak.rs` (the peak-to-mean ratio's bound) and
//! `shield.rs` (the filter itself).

mod envelope;
mod intervention;
mod peak;
mod shield;

pub use crate::tissue::NOISE_BOUND_SIGMAS;
pub use envelope::SafetyEnvelope;
pub use intervention::{Intervention, NoiseBound};
pub use peak::PeakRatio;
pub use shield::Shield;
