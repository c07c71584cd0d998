//! Resolved-rate control of the blade: a commanded speed along the retraction
//! axis becomes joint-rate targets for the joint motors.

use nalgebra::{Point3, Unit, UnitQuaternion, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use super::kinematics::{dls_rates, rotation_error, ChainState, JointLimits};

/// Gains of the resolved-rate law.
///
/// Desired twist = `v a + k_axis (x_ref - x) a + k_line e_lateral + k_i * integral`
/// (linear) and `k_orient e_rot + k_i * integral` (angular); joint rates by
/// damped least squares, scaled down together to respect the URDF velocity
/// limits. The integral terms remove the steady sag that gravity leaves
/// against velocity motors solved with few iterations.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ResolvedRateParams {
    /// Gain on the along-axis error between the integrated command and the measured blade, 1/s. Default 50.
    pub k_axis_1_s: f64,
    /// Gain on the blade's distance from the retraction line, 1/s. Default 50.
    pub k_line_1_s: f64,
    /// Gain on the blade's orientation error, 1/s. Default 50.
    pub k_orient_1_s: f64,
    /// Integral gain on the position and orientation errors, 1/s^2. Default 600
    /// (about critical damping, `k^2 / 4`, for the 50 1/s proportional gains).
    pub k_integral_1_s2: f64,
    /// Largest magnitude of each integrated error (m s or rad s), against wind-up. Default 1e-3.
    pub max_integral: f64,
    /// Damping of the least-squares solve (m, the Jacobian's length scale). Default 1e-3.
    pub dls_damping: f64,
    /// Largest lead of the integrated command over the measured blade, m, so a
    /// blocked blade does not wind up a large step. Default 1e-3.
    pub max_lead_m: f64,
    /// Margin inside each joint's URDF position limits where the law stops
    /// the joint, rad (or m for a prismatic joint). Default 0.01.
    pub limit_margin: f64,
}

impl Default for ResolvedRateParams {
    fn default() -> Self {
        Self {
            k_axis_1_s: 50.0,
            k_line_1_s: 50.0,
            k_orient_1_s: 50.0,
            k_integral_1_s2: 600.0,
            max_integral: 1e-3,
            dls_damping: 1e-3,
            max_lead_m: 1e-3,
            limit_margin: 0.01,
        }
    }
}

/// The retraction line the blade must stay on and the orientation it must hold.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RetractionLine {
    /// Blade face centre at `x = 0`, m (world).
    pub origin: Point3<f64>,
    /// Retraction direction (world, unit).
    pub axis: Unit<Vector3<f64>>,
    /// Blade link orientation to hold (world).
    pub rotation: UnitQuaternion<f64>,
}

impl RetractionLine {
    /// Blade displacement along the axis, m.
    pub(crate) fn displacement_m(&self, blade_point: &Point3<f64>) -> f64 {
        self.axis.dot(&(blade_point - self.origin))
    }

    /// Distance of the blade point from the line, m.
    pub fn lateral_m(&self, blade_point: &Point3<f64>) -> f64 {
        let e = blade_point - self.origin;
        (e - self.axis.into_inner() * self.axis.dot(&e)).norm()
    }

    /// Angle between the blade orientation and the one to hold, rad.
    pub fn angle_error_rad(&self, rotation: &UnitQuaternion<f64>) -> f64 {
        rotation_error(&self.rotation, rotation).norm()
    }
}

/// Integrated pose errors of the resolved-rate law (reset with the world).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RateIntegral {
    /// Integrated position error, m s (world).
    pub linear: Vector3<f64>,
    /// Integrated orientation error, rad s (world).
    pub angular: Vector3<f64>,
}

fn clamp_norm(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > max {
        v * (max / n)
    } else {
        v
    }
}

/// What the resolved-rate law commands: the joint rates, and the first
/// joint its position limit stopped, if any.
#[derive(Clone, Debug, PartialEq)]
pub struct RateCommand {
    /// Joint-rate targets, rad/s or m/s, chain order.
    pub qdot: Vec<f64>,
    /// A joint held at its limit margin while the task asked it to go on:
    /// `(index in chain order, its position, the limit)`.
    pub blocked: Option<(usize, f64, f64)>,
}

/// Joint-rate targets (rad/s or m/s, chain order) for blade speed `v_m_s` along
/// the line, with the integrated reference `x_ref_m`, at joint positions
/// `q`; advances `integral` by `dt_s`.
///
/// Joint limits: the chain has as many joints as the blade's pose has
/// coordinates (6), so there is no null space to steer away from a limit
/// in. Each joint's rate is cut so that within `dt_s` it stops
/// `limit_margin` inside its URDF position limits; when a cut joint leaves
/// the blade off its line, the law reports it ([`RateCommand::blocked`]) and
/// the environment ends the episode with a fault.
#[allow(clippy::too_many_arguments)]
pub fn resolved_rate(
    state: &ChainState,
    q: &[f64],
    line: &RetractionLine,
    limits: &[JointLimits],
    v_m_s: f64,
    x_ref_m: f64,
    p: &ResolvedRateParams,
    integral: &mut RateIntegral,
    dt_s: f64,
) -> RateCommand {
    let a = line.axis.into_inner();
    let e = line.origin - state.tool_point;
    let x = -a.dot(&e);
    let lateral = e - a * a.dot(&e);
    let e_lin = a * (x_ref_m - x) + lateral;
    let e_rot = rotation_error(&line.rotation, &state.tool_link_pose.rotation);
    integral.linear = clamp_norm(integral.linear + e_lin * dt_s, p.max_integral);
    integral.angular = clamp_norm(integral.angular + e_rot * dt_s, p.max_integral);
    let lin = a * (v_m_s + p.k_axis_1_s * (x_ref_m - x))
        + lateral * p.k_line_1_s
        + integral.linear * p.k_integral_1_s2;
    let ang = e_rot * p.k_orient_1_s + integral.angular * p.k_integral_1_s2;
    let twist = Vector6::new(lin.x, lin.y, lin.z, ang.x, ang.y, ang.z);
    let qdot = dls_rates(&state.jacobian, &twist, p.dls_damping);
    let qdot = clamp_rates(qdot.as_slice(), limits);
    limit_rates(q, qdot, limits, p.limit_margin, dt_s)
}

/// Cut each joint's rate so that after `dt_s` it is at least `margin` inside
/// its position limits (joints without limits, `upper <= lower`, are left
/// alone); report the first joint cut by more than a micro-rate.
pub fn limit_rates(
    q: &[f64],
    mut qdot: Vec<f64>,
    limits: &[JointLimits],
    margin: f64,
    dt_s: f64,
) -> RateCommand {
    let mut blocked = None;
    for (i, ((v, &qi), l)) in qdot.iter_mut().zip(q).zip(limits).enumerate() {
        if l.upper <= l.lower || dt_s.is_nan() || dt_s <= 0.0 {
            continue;
        }
        let hi = (l.upper - margin).max(l.lower);
        let lo = (l.lower + margin).min(hi);
        let (max_up, max_down) = ((hi - qi) / dt_s, (qi - lo) / dt_s);
        let cut = if *v > max_up.max(0.0) {
            Some((max_up.max(0.0), l.upper))
        } else if *v < -max_down.max(0.0) {
            Some((-max_down.max(0.0), l.lower))
        } else {
            None
        };
        if let Some((allowed, limit)) = cut {
            if (*v - allowed).abs() > 1e-6 && blocked.is_none() {
                blocked = Some((i, qi, limit));
            }
            *v = allowed;
        }
    }
    RateCommand { qdot, blocked }
}

/// Scales a joint-rate vector uniformly so no joint exceeds its velocity limit
/// (uniform scaling keeps the blade moving in the commanded direction).
pub fn clamp_rates(qdot: &[f64], limits: &[JointLimits]) -> Vec<f64> {
    let scale = qdot
        .iter()
        .zip(limits)
        .map(|(v, l)| {
            if v.abs() > l.velocity {
                l.velocity / v.abs()
            } else {
                1.0
            }
        })
        .fold(1.0, f64::min);
    qdot.iter().map(|v| v * scale).collect()
}
