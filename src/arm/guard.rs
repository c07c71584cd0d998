//! The safety shield's guard on every physics substep: what an advancing
//! blade may do given the contact force and the fold's own state (its
//! position and velocity), so that the fold's inertia, its rebound and its
//! approach never take the true contact pressure past the limit.

use super::control::resolved_rate;
use super::world::{ArmWorld, JointLimitBlock};
use super::{Sensing, TissueLoad};

/// The safety shield's guard on every physics substep of a control step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SubstepGuard {
    /// The limit the breaches are counted against, Pa.
    pub pressure_limit_pa: f64,
    /// Contact pressure at which an advancing blade is stopped, Pa (at or
    /// below the limit).
    pub stop_pressure_pa: f64,
    /// Blade contact area, m^2 (pressure = contact force / area).
    pub area_m2: f64,
}

/// The true contact pressure over the substeps of one guarded control step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SubstepRecord {
    /// Largest contact pressure of any substep, Pa.
    pub peak_pressure_pa: f64,
    /// Substeps whose contact pressure was over the limit.
    pub breaches: u32,
    /// The guard stopped the blade during the step.
    pub stopped: bool,
}

impl ArmWorld {
    /// A guarded blade close to the fold slows down (or pulls back) at most
    /// at this fraction of the fold's own deceleration (its tissue and
    /// damping force over its mass). A blade that brakes harder leaves the
    /// fold, which swings back into the blade with the speed it had (the
    /// rebound that took earlier builds to 1.77 x the limit); braking at
    /// half of it, the contact force falls to half of the fold's force and
    /// the two stay in contact.
    pub const GUARD_FOLLOW_FRACTION: f64 = 0.5;

    /// Near the limit (from [`ArmWorld::GUARD_GENTLE_FROM`] of the stop
    /// pressure) the braking is gentler still: this fraction of the contact
    /// force over the fold's mass, so the contact force hardly moves while
    /// the blade stops (measured in `tests/spec/shield.rs`).
    pub const GUARD_DECELERATION_FRACTION: f64 = 0.05;

    /// The gentle deceleration applies from this fraction of the stop
    /// pressure up.
    pub const GUARD_GENTLE_FROM: f64 = 0.8;

    /// Within this gap (m) of the fold a blade counts as close to it: the
    /// braking rule holds as in contact.
    pub const GUARD_CLOSE_M: f64 = 2e-4;

    /// A blade apart from the fold meets it at a closing speed no faster
    /// than an impact of this fraction of the stop pressure in one substep.
    pub const GUARD_IMPACT_FRACTION: f64 = 0.05;

    /// The fraction of the fold's own deceleration a guarded blade may brake
    /// at, pressing with `pressure_pa` (Pa): gentler near the limit.
    fn guard_fraction(pressure_pa: f64, guard: &SubstepGuard) -> f64 {
        if pressure_pa >= Self::GUARD_GENTLE_FROM * guard.stop_pressure_pa {
            Self::GUARD_DECELERATION_FRACTION
        } else {
            Self::GUARD_FOLLOW_FRACTION
        }
    }

    /// The guard's deceleration at contact pressure `pressure_pa` taken as
    /// the fold's force: a fraction of it over the fold's mass, the force
    /// taken as at least a tenth of the stop pressure's.
    fn guard_deceleration(pressure_pa: f64, guard: &SubstepGuard, fold_mass_kg: f64) -> f64 {
        let f_n = pressure_pa.max(0.1 * guard.stop_pressure_pa) * guard.area_m2;
        Self::guard_fraction(pressure_pa, guard) * f_n / fold_mass_kg
    }

    /// The deceleration the shield may count on when a step starts at
    /// contact pressure `pressure_pa` (Pa), m/s^2: the guard's braking at
    /// the fold's own deceleration (its force is about the contact force in
    /// steady contact, and grows while the blade advances), and never more
    /// than the gentle band's, which the step may reach before the blade
    /// stops. Below a tenth of the stop pressure the force is taken as that
    /// tenth: there the blade may run on with the fold for longer, at
    /// pressures far from the limit (`tests/spec/shield.rs` measures the worst).
    pub(crate) fn guarded_braking_bound_m_s2(&self, pressure_pa: f64, guard: &SubstepGuard) -> f64 {
        let m = self.params.fold.mass_kg;
        let gentle = Self::GUARD_GENTLE_FROM * guard.stop_pressure_pa;
        Self::guard_deceleration(pressure_pa, guard, m)
            .min(Self::guard_deceleration(gentle, guard, m))
    }

    /// Distance (m) a guarded blade moving at its current feed-forward speed
    /// travels before it stops, braking from contact pressure `pressure_pa`
    /// (Pa) at [`ArmWorld::guarded_braking_bound_m_s2`].
    pub(crate) fn guarded_stopping_distance_m(
        &self,
        pressure_pa: f64,
        guard: &SubstepGuard,
    ) -> f64 {
        let v = self.v_guarded_m_s.max(0.0);
        let decel = self.guarded_braking_bound_m_s2(pressure_pa, guard);
        if v == 0.0 {
            0.0
        } else if decel > 0.0 {
            v * v / (2.0 * decel)
        } else {
            f64::INFINITY
        }
    }

    /// One control step at commanded blade speed `v_m_s` along the axis,
    /// under the safety shield's substep `guard` (if any): the position
    /// loop's reference never leads past the advance the shield allowed
    /// (`v_m_s Ts` from the blade's position at the start of the step), and
    /// as soon as the contact pressure of a substep reaches the guard's
    /// threshold (or the fold's own force does) the blade is stopped from the
    /// next substep on (an advance only; a retreat goes on). Because the
    /// contact force also accelerates the fold (its mass), the blade speeds
    /// up only as fast as the pressure headroom allows and, close to the
    /// fold, slows down only at a fraction of the fold's own deceleration
    /// (so the fold never leaves it to swing back); it meets the fold at a
    /// closing speed, relative to the fold's own velocity, of an impact of
    /// 5% of the limit at most. Returns the sensing and the step's true
    /// contact-pressure record over its substeps.
    pub(crate) fn step_guarded(
        &mut self,
        v_m_s: f64,
        tissue: &mut dyn TissueLoad,
        guard: Option<SubstepGuard>,
    ) -> (Sensing, SubstepRecord) {
        let dt = self.dt_s();
        let x_start = self.line.displacement_m(&self.chain_state().tool_point);
        let x_cap = x_start + v_m_s.max(0.0) * self.params.ts_s;
        let mut record = SubstepRecord::default();
        let mut v_target = v_m_s;
        let mut v = v_m_s;
        // Accelerate against the largest pressure seen lately, not the last
        // substep's: after a stop the contact swings for a few milliseconds.
        let mut contact_pa = guard.map_or(0.0, |g| {
            (self.contact_force_n().unwrap_or(0.0) / g.area_m2).max(self.last_guarded_peak_pa)
        });
        let mut touching = guard.is_some_and(|g| contact_pa > 0.01 * g.stop_pressure_pa);
        // The fold's displacement, velocity and damping force, read once per
        // substep (after it) and used by the guard of the next.
        let mut fold = if guard.is_some() {
            self.fold_now(tissue)
        } else {
            (0.0, 0.0, 0.0)
        };
        for _ in 0..self.params.substeps {
            let q = self.joint_state().0;
            let st = self.model.chain.evaluate(&q);
            let x = self.line.displacement_m(&st.tool_point);
            let lead = self.params.control.max_lead_m;
            let prev = self.v_guarded_m_s;
            if let Some(g) = guard {
                if v_target > 0.0 && x >= x_cap {
                    // The shield allowed this far and no farther.
                    v_target = 0.0;
                }
                let m = self.params.fold.mass_kg;
                let (fold_x, fold_v, damping_n) = fold;
                // Fold surface minus blade face along the axis: > 0 apart.
                let gap_m = fold_x - x;
                let close = touching || gap_m < Self::GUARD_CLOSE_M;
                // The fold's own deceleration, were it left to itself: its
                // tissue and damping force over its mass.
                let follow_n = self.last.tissue_force_n + damping_n;
                let a_follow = follow_n.max(0.0) / m;
                // What the fold presses with once the blade stops slowing: a
                // braking blade feels less than that (the fold's inertia).
                let load_pa = if touching {
                    contact_pa.max(follow_n / g.area_m2)
                } else {
                    contact_pa
                };
                let headroom_n = (g.stop_pressure_pa - load_pa).max(0.0) * g.area_m2;
                v = v_target;
                if v > prev {
                    // The contact force includes the fold's inertia: speed up
                    // only as fast as the pressure headroom lets it follow.
                    v = v.min((prev + headroom_n / m * dt).max(prev));
                }
                if v < prev && close {
                    // Slowing down (or pulling back) faster than the fold
                    // slows by itself would leave it behind, to swing back
                    // into the blade: slow at most at a fraction of its own
                    // deceleration, gentler near the limit.
                    v = v.max(prev - Self::guard_fraction(load_pa, &g) * a_follow * dt);
                }
                // Meet the fold (wherever it is going, whatever its state) at
                // a closing speed no faster than an impact of 5% of the
                // limit in one substep; a gap allows more while it lasts,
                // closed over two substeps at most.
                let v_impact =
                    Self::GUARD_IMPACT_FRACTION * g.stop_pressure_pa * g.area_m2 * dt / m;
                let headroom = if touching { headroom_n / m * dt } else { 0.0 };
                v = v.min(fold_v + v_impact + headroom + gap_m.max(0.0) / (2.0 * dt));
                self.v_guarded_m_s = v;
            }
            self.x_ref_m = next_reference(&ReferenceStep {
                x_ref_m: self.x_ref_m,
                x_m: x,
                v_m_s: v,
                command_m_s: v_m_s,
                target_m_s: v_target,
                prev_m_s: prev,
                lead_m: lead,
                x_cap_m: x_cap,
                dt_s: dt,
                k_axis_1_s: self.params.control.k_axis_1_s,
                guarded: guard.is_some(),
                touching,
            });
            let command = resolved_rate(
                &st,
                &q,
                &self.line,
                &self.limits,
                v,
                self.x_ref_m,
                &self.params.control,
                &mut self.integral,
                dt,
            );
            if let (Some((i, q, limit)), None) = (command.blocked, &self.limit_block) {
                self.limit_block = Some(JointLimitBlock {
                    joint: self.model.joint_names().get(i).cloned().unwrap_or_default(),
                    position: q,
                    limit,
                });
            }
            self.substep(&command.qdot, tissue);
            if let Some(g) = guard {
                let force = self.contact_force_n();
                let p = force.unwrap_or(0.0) / g.area_m2;
                // Pressing, not merely within the contact's reach: a blade
                // that has left the fold meets it again at the impact speed.
                touching = p > 0.01 * g.stop_pressure_pa;
                contact_pa = p;
                record.peak_pressure_pa = record.peak_pressure_pa.max(p);
                record.breaches += u32::from(p > g.pressure_limit_pa);
                // The fold's own force counts too: a braking blade feels
                // less than the fold will press with once it has stopped.
                fold = self.fold_now(tissue);
                let fold_pa = if touching {
                    (self.last.tissue_force_n + fold.2) / g.area_m2
                } else {
                    0.0
                };
                if v_target > 0.0 && p.max(fold_pa) >= g.stop_pressure_pa {
                    // Stop the blade: no more advance in this step (it
                    // decelerates as fast as the fold can follow, about a
                    // millisecond from v_max at the limit).
                    v_target = 0.0;
                    record.stopped = true;
                }
            }
        }
        if guard.is_some() {
            self.last_guarded_peak_pa = if record.stopped {
                record.peak_pressure_pa
            } else {
                0.0
            };
        }
        self.last = self.measure_after_step();
        (self.last, record)
    }
}

/// What the position loop's reference rules read in one substep.
struct ReferenceStep {
    /// The reference so far, m.
    x_ref_m: f64,
    /// The blade's position along the axis, m.
    x_m: f64,
    /// The speed after the guard, m/s.
    v_m_s: f64,
    /// The commanded speed (its sign says advance or retreat), m/s.
    command_m_s: f64,
    /// The speed the command asked for this substep, before the guard, m/s.
    target_m_s: f64,
    /// The previous substep's guarded speed, m/s.
    prev_m_s: f64,
    /// How far the reference may lead or trail the blade, m.
    lead_m: f64,
    /// The farthest the shield allows the blade this step, m.
    x_cap_m: f64,
    /// The substep, s.
    dt_s: f64,
    /// The axis gain of the resolved-rate law, 1/s.
    k_axis_1_s: f64,
    /// A substep guard is on (the shield's step).
    guarded: bool,
    /// The blade touches the fold.
    touching: bool,
}

/// The position loop's reference for the next substep: advanced by the
/// guarded speed and kept near the blade, then, under a guard, the rules
/// that keep the position loop from undoing the guard, in this order.
fn next_reference(s: &ReferenceStep) -> f64 {
    let (x, v, dt) = (s.x_m, s.v_m_s, s.dt_s);
    // A diverged world (non-finite x) keeps its reference; the environment
    // reports the non-finite reading as a fault.
    let advanced = s.x_ref_m + v * dt;
    let mut x_ref = if x.is_finite() && advanced.is_finite() {
        advanced.clamp(x - s.lead_m, x + s.lead_m)
    } else {
        s.x_ref_m
    };
    if !s.guarded {
        return x_ref;
    }
    let advancing = s.command_m_s >= 0.0;
    if advancing {
        // Never lead past the allowed advance, and never pull a blade that
        // slowed down past it back (that would be closing again).
        x_ref = x_ref.min(s.x_cap_m.max(x));
    }
    if (!s.touching || v != s.target_m_s) && x.is_finite() {
        // While the guard shapes the speed (or the blade is apart from the
        // fold) the position loop must not add a catch-up of its own: the
        // blade moves at the guarded speed.
        x_ref = x_ref.min(x + v * dt);
    }
    if advancing && v > 0.0 && x.is_finite() {
        // Advancing: the position loop may slow the blade, never turn it
        // back (a blade that led its reference while braking with the fold
        // would otherwise be pulled back to it).
        x_ref = x_ref.max(x - v / s.k_axis_1_s);
    }
    if advancing && s.prev_m_s > 0.0 && v <= 0.0 && x.is_finite() {
        // Come to rest (by the command, the shield's allowance or the guard)
        // without a retreat: hold where the blade stopped, never pull it back
        // to a reference it ran past while braking with the fold (that would
        // be closing again).
        x_ref = x_ref.max(x);
    }
    x_ref
}
