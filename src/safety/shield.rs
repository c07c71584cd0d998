//! The shield: the filter between any command and the blade.

use crate::task::Task;

use super::{Intervention, PeakRatio, SafetyEnvelope};

/// The shield's view of the last measured state.
#[derive(Clone, Debug, PartialEq)]
pub struct Shield {
    envelope: SafetyEnvelope,
    /// What the limit applies to: the blade's mean (the unit ratio) or the
    /// contact map's peak cell.
    peak: PeakRatio,
    x_m: f64,
    pressure_pa: f64,
    /// Pressure rise over the last step that did not advance the blade, Pa:
    /// the recovery of viscoelastic memory left by unloading.
    rise_pa: f64,
    /// Travel beyond the commanded advance this step, m.
    carry_m: f64,
    /// Deceleration of the blade when it stops, m/s^2 (infinite: at once).
    decel_m_s2: f64,
    /// Largest secant pressure stiffness measured on an advance, Pa/m.
    measured_stiffness_pa_per_m: f64,
    /// The sensed pressure has passed the limit: the tissue is outside the
    /// envelope (or the model is wrong), so the measured stiffness counts too.
    violated: bool,
    interventions: usize,
    retreats: usize,
}

impl Shield {
    /// Once the limit has been passed (the tissue is outside the envelope),
    /// the look-ahead uses this multiple of the largest measured secant
    /// stiffness when it exceeds the envelope's (a modelling choice: strain
    /// stiffening makes the next step stiffer than the last).
    pub const MEASURED_STIFFNESS_FACTOR: f64 = 2.0;

    /// A shield over `envelope`.
    pub fn new(envelope: SafetyEnvelope) -> Self {
        Self {
            envelope,
            peak: PeakRatio::unit(),
            x_m: 0.0,
            pressure_pa: 0.0,
            rise_pa: 0.0,
            carry_m: 0.0,
            decel_m_s2: f64::INFINITY,
            measured_stiffness_pa_per_m: 0.0,
            violated: false,
            interventions: 0,
            retreats: 0,
        }
    }

    /// The tissues and sensors the shield's bound covers.
    pub fn envelope(&self) -> &SafetyEnvelope {
        &self.envelope
    }

    /// Start an episode at the given measured state.
    pub fn reset(&mut self, x_m: f64, pressure_pa: f64) {
        self.x_m = x_m;
        self.pressure_pa = pressure_pa;
        self.rise_pa = 0.0;
        self.measured_stiffness_pa_per_m = 0.0;
        self.violated = false;
        self.interventions = 0;
        self.retreats = 0;
    }

    /// Commands changed this episode (retreats included).
    pub fn interventions(&self) -> usize {
        self.interventions
    }

    /// Steps the shield backed the blade off this episode.
    pub fn retreats(&self) -> usize {
        self.retreats
    }

    /// Update with a new measurement after a step of commanded speed `v_m_s`.
    pub fn observe(&mut self, x_m: f64, pressure_pa: f64, v_m_s: f64) {
        let n = &self.envelope.noise;
        let dx = x_m - self.x_m;
        if v_m_s > 0.0 && dx > 2.0 * n.x_m + 1e-9 {
            let k = (pressure_pa - self.pressure_pa + 2.0 * n.force_n) / (dx - 2.0 * n.x_m);
            if k.is_finite() {
                self.measured_stiffness_pa_per_m = self.measured_stiffness_pa_per_m.max(k);
            }
        }

        if v_m_s <= 0.0 {
            // At rest or unloading, a rise is recovery; at rest after
            // unloading it decays (each Prony term's recovery is a falling
            // exponential), so the last rise bounds the next.
            let noise = 2.0 * self.envelope.noise.force_n;
            self.rise_pa = (pressure_pa - self.pressure_pa - noise).max(0.0);
        }
        self.x_m = x_m;
        self.pressure_pa = pressure_pa;
    }

    /// The blade's advance over a step at `v_m_s` for `ts_s` (m): with the
    /// travel beyond the command and the stopping distance on an advance.
    fn step_dx_m(&self, v_m_s: f64, ts_s: f64) -> f64 {
        if v_m_s > 0.0 {
            v_m_s * ts_s + self.carry_m + v_m_s * v_m_s / (2.0 * self.decel_m_s2)
        } else {
            v_m_s * ts_s
        }
    }

    /// The incremental bound on the mean pressure after an advance of `dx`
    /// (m; a retreat for negative), Pa.
    fn incremental_bound_pa(&self, dx: f64) -> f64 {
        let e = &self.envelope;
        let nx = e.noise.x_m;
        if dx > 0.0 {
            let reach = self.x_m + nx + dx;
            let mut k = e.stiffness_bound_pa_per_m(self.x_m - nx, reach);
            if self.violated {
                // The envelope was wrong once: trust the measurement too.
                k = k.max(Self::MEASURED_STIFFNESS_FACTOR * self.measured_stiffness_pa_per_m);
            }
            self.pressure_pa + e.noise.force_n + k * dx + self.rise_pa
        } else {
            // Unloading never raises the pressure; recovery may.
            self.pressure_pa + e.noise.force_n + self.rise_pa
        }
    }

    /// The certified bound on the blade's mean pressure after a step at
    /// speed `v_m_s` for `ts_s` from the last measured state, Pa.
    pub(crate) fn pressure_bound_pa(&self, v_m_s: f64, ts_s: f64) -> f64 {
        let e = &self.envelope;
        let nx = e.noise.x_m;
        let dx = self.step_dx_m(v_m_s, ts_s);
        let incremental = self.incremental_bound_pa(dx);
        if self.violated {
            // The envelope was wrong once: its elastic bound is not trusted.
            return incremental;
        }
        let envelope = e.elastic_pressure_bound_pa(self.x_m + nx + dx);
        incremental.min(envelope)
    }

    /// The certified bound on the pressure the limit applies to after a
    /// step at `v_m_s` for `ts_s`, Pa: the blade's mean
    /// ([`Shield::pressure_bound_pa`]), or with a [`PeakRatio`] the map's
    /// peak cell anywhere the blade may be during the step. The incremental
    /// bound is then times the ratio's bound over the step's depths, and the
    /// elastic one the largest of the ratio times `P_e,max` over them.
    pub(crate) fn limited_bound_pa(&self, v_m_s: f64, ts_s: f64) -> f64 {
        if self.peak.is_unit() {
            return self.pressure_bound_pa(v_m_s, ts_s);
        }
        let e = &self.envelope;
        let nx = e.noise.x_m;
        let dx = self.step_dx_m(v_m_s, ts_s);
        let lo = self.x_m - nx + dx.min(0.0);
        let hi = self.x_m + nx + dx.max(0.0);
        let incremental = self.incremental_bound_pa(dx) * self.peak.sup(lo, hi);
        if self.violated {
            return incremental;
        }
        // Where the step ends (a retreat's end is below where it starts).
        let end_top = self.x_m + nx + dx;
        let envelope = self
            .peak
            .fold(lo, end_top, |top, u| u * e.elastic_pressure_bound_pa(top));
        incremental.min(envelope)
    }

    /// The sensed pressure the limit applies to, Pa: the blade's mean, or
    /// the peak cell's by the ratio's bound at the sensed depth.
    pub(crate) fn sensed_limited_pa(&self) -> f64 {
        self.pressure_pa * self.peak.sup(self.x_m, self.x_m)
    }

    /// The blade's mean pressure that puts the limited pressure at `limit_pa`
    /// (Pa) for a blade anywhere in `[lo_m, hi_m]` (m): `limit_pa` itself
    /// when the mean is certified.
    pub(crate) fn mean_limit_pa(&self, limit_pa: f64, lo_m: f64, hi_m: f64) -> f64 {
        limit_pa / self.peak.sup(lo_m, hi_m)
    }

    /// What the limit applies to ([`PeakRatio::unit`]: the blade's mean).
    pub fn peak_ratio(&self) -> &PeakRatio {
        &self.peak
    }

    /// The same shield certifying the contact map's peak cell by `peak`.
    pub(crate) fn with_peak_ratio(mut self, peak: PeakRatio) -> Self {
        self.peak = peak;
        self
    }

    /// Filter a command (m/s) for one control period of `task`.
    pub fn filter(&mut self, task: &Task, command_m_s: f64) -> (f64, Option<Intervention>) {
        self.filter_with_carry(task, command_m_s, 0.0, f64::INFINITY)
    }

    /// [`Shield::filter`] for a blade that may travel `carry_m` (m) beyond
    /// the commanded advance before it can slow down, and then needs
    /// `v^2 / (2 decel)` to stop from the speed allowed (the arm's blade is
    /// already moving and decelerates at `decel_m_s2`); 0 and infinity in
    /// the kinematic model.
    pub(crate) fn filter_with_carry(
        &mut self,
        task: &Task,
        command_m_s: f64,
        carry_m: f64,
        decel_m_s2: f64,
    ) -> (f64, Option<Intervention>) {
        self.carry_m = carry_m.max(0.0);
        self.decel_m_s2 = decel_m_s2;
        let ts = task.ts_s;
        let v_max = task.v_max_m_s;
        let v_min = if task.releases_allowed { -v_max } else { 0.0 };
        let (mut v, mut why) = if command_m_s.is_nan() {
            (0.0, Some(Intervention::NanCommand))
        } else if command_m_s < v_min {
            if task.releases_allowed {
                (v_min, Some(Intervention::OverSpeed))
            } else {
                (0.0, Some(Intervention::Negative))
            }
        } else if command_m_s > v_max {
            (v_max, Some(Intervention::OverSpeed))
        } else {
            (command_m_s, None)
        };
        let limit = task.pressure_limit_pa;
        let sensed = self.sensed_limited_pa();
        self.violated |= sensed > limit;
        if sensed > limit || self.limited_bound_pa(0.0, ts) > limit {
            // Over the limit, or standing still is not certified: back off.
            let retreat = self.retreat_speed(task);
            if retreat < v.min(0.0) || v >= 0.0 {
                v = v.min(-retreat.abs()).max(-v_max);
                if v < 0.0 {
                    why = Some(Intervention::Retreat);
                    self.retreats += 1;
                }
            }
        } else if v > 0.0 && self.limited_bound_pa(v, ts) > limit {
            // The bound grows with v: bisect for the largest certified speed.
            let (mut lo, mut hi) = (0.0, v);
            for _ in 0..40 {
                let mid = 0.5 * (lo + hi);
                if self.limited_bound_pa(mid, ts) <= limit {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            v = lo;
            why = Some(Intervention::Pressure);
        }
        // Deformation: never step past the limit (nor, retreating, below 0).
        let room_m = (task.deformation_limit_m - self.x_m).max(0.0);
        if v * ts > room_m {
            v = room_m / ts;
            why = Some(Intervention::Deformation);
        }
        if v < 0.0 && self.x_m + v * ts < 0.0 {
            v = -self.x_m.max(0.0) / ts;
        }
        if why.is_some() {
            self.interventions += 1;
        }
        (v, why)
    }

    /// Speed of a retreat (m/s, negative): back to where the envelope
    /// certifies the limit if that is within one step at `v_max`, else by
    /// the excess over the largest stiffness, at least 1% of `v_max Ts`.
    fn retreat_speed(&self, task: &Task) -> f64 {
        let ts = task.ts_s;
        let limit = task.pressure_limit_pa;
        let max_back = task.v_max_m_s * ts;
        let certified = |back: f64| self.limited_bound_pa(-back / ts, ts) <= limit;
        // The mean pressure at which the limited one is at the limit here.
        let mean_limit = self.mean_limit_pa(limit, self.x_m, self.x_m);
        let back = if self.pressure_pa > mean_limit {
            // Over the limit: the envelope was wrong here, so do not trust
            // it; retreat by the excess over the stiffest of the envelope's
            // and the measured stiffness, repeated until under.
            let nx = self.envelope.noise.x_m;
            let k = self
                .envelope
                .stiffness_bound_pa_per_m(self.x_m - max_back - nx, self.x_m + nx)
                .min(1e12)
                .max(self.measured_stiffness_pa_per_m);
            // Aim 1% under the limit (past the noise) so it ends, not
            // approaches, under.
            let excess =
                self.pressure_pa - mean_limit + 0.01 * mean_limit + self.envelope.noise.force_n;
            (excess / k).clamp(0.01 * max_back, max_back)
        } else if certified(max_back) {
            let (mut lo, mut hi) = (0.0, max_back);
            for _ in 0..40 {
                let mid = 0.5 * (lo + hi);
                if certified(mid) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            hi
        } else {
            let nx = self.envelope.noise.x_m;
            let k = self
                .envelope
                .stiffness_bound_pa_per_m(self.x_m - max_back - nx, self.x_m + nx);
            let excess = (self.pressure_pa - mean_limit).max(0.0);
            (excess / k).clamp(0.01 * max_back, max_back)
        };
        -(back / ts)
    }
}
