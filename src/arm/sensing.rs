//! What the robot measures after a control step (displacement by forward
//! kinematics, force from the contact impulses, optional noise), the fold's
//! state and the ground truth the tests compare with.

use nalgebra::Vector3;
use rapier3d::prelude::*;
use serde::Serialize;

use super::world::{from_gv, ArmWorld};
use super::TissueLoad;

/// What the robot measures after a control step, plus ground truth for tests.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize)]
pub struct Sensing {
    /// Blade displacement along the axis from forward kinematics, m (with noise if configured).
    pub x_m: f64,
    /// Blade-fold contact force along the axis from the solver impulses, N (with noise if configured).
    pub force_n: f64,
    /// Noise-free blade displacement, m.
    pub x_true_m: f64,
    /// Noise-free contact force, N.
    pub force_true_n: f64,
    /// Fold displacement along the axis, m (ground truth).
    pub fold_x_m: f64,
    /// Force the tissue law applied to the fold in the last substep, N.
    pub tissue_force_n: f64,
    /// Viscous damping force on the fold in the last substep, N (positive
    /// resists an advancing fold).
    pub fold_damping_force_n: f64,
    /// Blade distance from the retraction line, m.
    pub lateral_m: f64,
    /// Blade orientation error, rad.
    pub angle_error_rad: f64,
    /// Contact point (mean of the solver's contact points), m world; the blade face centre without contact.
    pub contact_point_m: [f64; 3],
    /// Whether blade and fold touch.
    pub in_contact: bool,
}

impl ArmWorld {
    /// The last control step's measurements.
    pub fn sensing(&self) -> &Sensing {
        &self.last
    }

    /// The fold's viscous damping at tangent stiffness `k_n_per_m` (N/m),
    /// N s/m: `loss_tangent * sqrt(k m)` plus the constant term.
    pub(crate) fn fold_damping_n_s_m(&self, k_n_per_m: f64) -> f64 {
        self.params.fold.damping_n_s_m_at(k_n_per_m)
    }

    /// The fold's displacement (m) and velocity (m/s) along the retraction
    /// axis, and the viscous damping force on it now (N, positive resisting
    /// an advancing fold: [`ArmWorld::fold_damping_n_s_m`] at the tissue's
    /// tangent stiffness there, times the velocity).
    pub(super) fn fold_now(&self, tissue: &dyn TissueLoad) -> (f64, f64, f64) {
        let (x, v) = self.fold_state();
        let c = self.fold_damping_n_s_m(tissue.stiffness_n_per_m(x.max(0.0)));
        (x, v, c * v)
    }

    /// The fold's displacement (m) and velocity (m/s) along the retraction axis.
    pub(crate) fn fold_state(&self) -> (f64, f64) {
        let axis = self.line.axis.into_inner();
        self.physics
            .bodies
            .get(self.fold_body)
            .map_or((0.0, 0.0), |b| {
                let d = from_gv(b.translation()) - self.fold_rest.translation.vector;
                (axis.dot(&d), axis.dot(&from_gv(b.linvel())))
            })
    }

    /// Contact force on the fold along the axis from the last substep, N.
    pub(super) fn contact_force_n(&self) -> Option<f64> {
        let pair = self
            .physics
            .narrow_phase
            .contact_pair(self.blade_collider, self.fold_collider)?;
        if !pair.has_any_active_contact() {
            return None;
        }
        // Manifold normals point from collider1 to collider2; the impulse pushes
        // collider2 along them.
        let sign = if pair.collider1 == self.blade_collider {
            1.0
        } else {
            -1.0
        };
        let impulse = from_gv(pair.total_impulse()) * sign;
        Some(self.line.axis.dot(&impulse) / self.dt_s())
    }

    /// Contact force on the fold along the axis (N) and mean contact point, from the last substep.
    pub(super) fn contact(&self) -> Option<(f64, [f64; 3])> {
        let force = self.contact_force_n()?;
        let pair = self
            .physics
            .narrow_phase
            .contact_pair(self.blade_collider, self.fold_collider)?;
        let (mut sum, mut n) = (Vector3::zeros(), 0.0);
        for m in pair.manifolds() {
            for c in &m.data.solver_contacts {
                let (p1, p2) = m.data.solver_contact_world_points(c, &self.physics.bodies);
                sum += (from_gv(p1) + from_gv(p2)) * 0.5;
                n += 1.0;
            }
        }
        let point = if n > 0.0 {
            sum / n
        } else {
            self.chain_state().tool_point.coords
        };
        Some((force, [point.x, point.y, point.z]))
    }

    pub(super) fn measure_after_step(&mut self) -> Sensing {
        let (fn_, pn) = (
            self.params.sensor.force_noise_n,
            self.params.sensor.position_noise_m,
        );
        let mut draw = |sd: f64| crate::tissue::truncated_normal(&mut self.rng, sd);
        let (nx, nf) = (draw(pn), draw(fn_));
        let (tissue, damping) = (self.last.tissue_force_n, self.last.fold_damping_force_n);
        let mut s = self.measure(nx, nf);
        s.tissue_force_n = tissue;
        s.fold_damping_force_n = damping;
        s
    }

    pub(super) fn measure(&self, noise_x: f64, noise_f: f64) -> Sensing {
        let st = self.chain_state();
        let x = self.line.displacement_m(&st.tool_point);
        let contact = self.contact();
        let (force, point) =
            contact.unwrap_or((0.0, [st.tool_point.x, st.tool_point.y, st.tool_point.z]));
        Sensing {
            x_m: x + noise_x,
            force_n: force + noise_f,
            x_true_m: x,
            force_true_n: force,
            fold_x_m: self.fold_state().0,
            tissue_force_n: 0.0,
            fold_damping_force_n: 0.0,
            lateral_m: self.line.lateral_m(&st.tool_point),
            angle_error_rad: self.line.angle_error_rad(&st.tool_link_pose.rotation),
            contact_point_m: point,
            in_contact: contact.is_some(),
        }
    }
}
