//! Acceptance tests of the arm co-simulation on the real rapier world:
//! blade tracking, contact-force sensing, random-command smoke, determinism.

use crate::common;

use neuroretract::arm::{ArmWorld, NoTissue, TissueLoad};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Miller-Chinzei one-term Ogden fold (mu 842 Pa, alpha -4.7, L0 20 mm, 8 cm^2 blade).
struct Ogden;

impl Ogden {
    fn force_n(x_m: f64) -> f64 {
        let (mu, alpha, l0, area) = (842.0_f64, -4.7_f64, 0.02_f64, 8e-4_f64);
        let l = 1.0 + x_m / l0;
        area * (2.0 * mu / alpha) * (l.powf(alpha - 1.0) - l.powf(-alpha / 2.0 - 1.0))
    }
}

impl TissueLoad for Ogden {
    fn reset(&mut self) {}
    fn advance(&mut self, x_m: f64, _dt_s: f64) -> f64 {
        Self::force_n(x_m)
    }
}

fn world() -> ArmWorld {
    common::default_arm_world()
}

fn within_limits(w: &ArmWorld) -> bool {
    let (q, _) = w.joint_state();
    q.iter()
        .zip(w.limits())
        .all(|(q, l)| *q >= l.lower - 1e-3 && *q <= l.upper + 1e-3)
}

#[test]
fn start_pose_touches_the_fold_at_zero() {
    let mut w = world();
    let s = w.sensing();
    // Settled under gravity: within a few micrometres of the IK pose.
    assert!(
        s.x_true_m.abs() < 1e-5 && s.lateral_m < 1e-5 && s.angle_error_rad < 1e-4,
        "{s:?}"
    );
    // Touching, not pressing: holding still for a step leaves the fold at
    // rest and the contact force near 0 ...
    let held = w.step_blade_velocity(0.0, &mut Ogden);
    assert!(held.fold_x_m.abs() < 1e-5, "{held:?}");
    assert!(held.force_true_n.abs() < 1e-3, "{held:?}");
    // ... and the first advance carries the fold with the blade at once.
    let pushed = w.step_blade_velocity(0.005, &mut Ogden);
    assert!(pushed.x_true_m > 0.0, "{pushed:?}");
    assert!(
        (pushed.fold_x_m - pushed.x_true_m).abs() < 0.2 * pushed.x_true_m,
        "the fold follows from the first step: {pushed:?}"
    );
    assert!(pushed.force_true_n > 0.0, "{pushed:?}");
}

#[test]
fn constant_20_mm_s_is_tracked() {
    let mut w = world();
    let ts = w.params().ts_s;
    let v = 0.020;
    let mut prev = w.sensing().x_true_m;
    let (mut worst_speed, mut worst_lat, mut worst_ang) = (0.0_f64, 0.0_f64, 0.0_f64);
    // 0.7 s: 14 mm of travel against a free fold (no tissue force).
    for k in 0..35 {
        let s = w.step_blade_velocity(v, &mut NoTissue);
        let speed = (s.x_true_m - prev) / ts;
        prev = s.x_true_m;
        if (k + 1) as f64 * ts > 0.040 + 1e-9 {
            worst_speed = worst_speed.max((speed - v).abs() / v);
        }
        worst_lat = worst_lat.max(s.lateral_m);
        worst_ang = worst_ang.max(s.angle_error_rad);
        assert!(within_limits(&w), "joint past its limit at step {k}");
    }
    assert!(worst_speed < 0.02, "speed error {worst_speed}");
    assert!(worst_lat < 1e-4, "lateral drift {worst_lat}");
    assert!(
        worst_ang.to_degrees() < 0.5,
        "orientation drift {worst_ang}"
    );
}

#[test]
fn slow_pushing_senses_the_tissue_law() {
    let mut w = world();
    let v = 0.002;
    let (mut worst_f, mut worst_gap) = (0.0_f64, 0.0_f64);
    // 7.5 s at 2 mm/s: 15 mm of deformation.
    for _ in 0..375 {
        let s = w.step_blade_velocity(v, &mut Ogden);
        if s.fold_x_m > 0.002 {
            let law = Ogden::force_n(s.fold_x_m);
            worst_f = worst_f.max((s.force_n - law).abs() / law);
        }
        worst_gap = worst_gap.max((s.fold_x_m - s.x_true_m).abs());
    }
    assert!(worst_f < 0.03, "force error {worst_f}");
    assert!(worst_gap < 1e-4, "gap {worst_gap}");
}

#[test]
fn random_joint_rates_for_10_s_stay_finite_and_within_limits() {
    let mut w = world();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let steps = (10.0 / w.params().ts_s).round() as usize;
    let mut qdot = vec![0.0; 6];
    for k in 0..steps {
        // Hold each random command for 0.2 s so the arm travels to its limits.
        if k % 10 == 0 {
            for (v, l) in qdot.iter_mut().zip(w.limits()) {
                *v = rng.random_range(-1.5..1.5) * l.velocity;
            }
        }
        let s = w.step_joint_rates(&qdot, &mut Ogden);
        let (q, qd) = w.joint_state();
        assert!(
            q.iter().chain(&qd).all(|v| v.is_finite()),
            "NaN at step {k}"
        );
        assert!(s.x_m.is_finite() && s.force_n.is_finite());
        for ((q, qd), l) in q.iter().zip(&qd).zip(w.limits()) {
            assert!(
                *q >= l.lower - 0.02 && *q <= l.upper + 0.02,
                "position limit at step {k}: {q} not in [{}, {}]",
                l.lower,
                l.upper
            );
            assert!(
                qd.abs() <= l.velocity * 1.05 + 1e-3,
                "velocity limit at step {k}: {qd} > {}",
                l.velocity
            );
        }
    }
}

#[test]
fn identical_runs_are_bit_identical() {
    let run = || {
        let mut w = world();
        let mut out = Vec::new();
        for k in 0..100 {
            let v = 0.03 * ((k as f64) * 0.1).sin();
            let s = w.step_blade_velocity(v, &mut Ogden);
            out.push((s.x_m.to_bits(), s.force_n.to_bits(), s.fold_x_m.to_bits()));
        }
        let poses = w.link_poses();
        (out, format!("{poses:?}"))
    };
    assert_eq!(run(), run());
    // A reset world replays the same trajectory.
    let mut w = world();
    let a: Vec<u64> = (0..20)
        .map(|_| w.step_blade_velocity(0.02, &mut Ogden).force_n.to_bits())
        .collect();
    w.reset(0);
    let b: Vec<u64> = (0..20)
        .map(|_| w.step_blade_velocity(0.02, &mut Ogden).force_n.to_bits())
        .collect();
    assert_eq!(a, b);
}
