//! The clinical task's episode books: time, working time, releases and
//! the ischaemia under the blade.

use serde::Serialize;

/// The clinical task's books: time, working time, releases, and the
/// ischaemia of the tissue under the blade (the truth for the cost, and the
/// controller's own estimate from the sensed pressure for its observation).
#[derive(Clone, Debug, PartialEq)]
pub(super) struct ClinicalBook {
    pub(super) spec: crate::task::ClinicalSpec,
    pub(super) truth: crate::ischaemia::IschaemiaState,
    pub(super) estimate: crate::ischaemia::IschaemiaState,
    pub(super) time_s: f64,
    pub(super) work_s: f64,
    pub(super) since_release_s: f64,
    pub(super) releases: usize,
    pub(super) working: bool,
    pub(super) probability: f64,
}

impl ClinicalBook {
    pub(super) fn new(spec: crate::task::ClinicalSpec) -> Self {
        Self {
            spec,
            truth: crate::ischaemia::IschaemiaState::new(),
            estimate: crate::ischaemia::IschaemiaState::new(),
            time_s: 0.0,
            work_s: 0.0,
            since_release_s: 0.0,
            releases: 0,
            working: false,
            probability: 0.0,
        }
    }

    /// Advance one step to true displacement `x_m` and pressures (true and
    /// sensed, Pa); the step's cost: lost time plus the harm's increment.
    pub(super) fn advance(&mut self, x_m: f64, true_pa: f64, sensed_pa: f64, ts_s: f64) -> f64 {
        let p = &self.spec.ischaemia;
        self.truth.advance(p, true_pa, ts_s);
        self.estimate.advance(p, sensed_pa, ts_s);
        self.time_s += ts_s;
        let working = self.spec.working(x_m);
        if self.working && !working {
            self.releases += 1;
            self.since_release_s = 0.0;
        } else {
            self.since_release_s += ts_s;
        }
        self.working = working;
        if working {
            self.work_s += ts_s;
        }
        let probability = self.truth.infarct_probability(p);
        let harm = self.spec.harm_weight_s * (probability - self.probability);
        self.probability = probability;
        if working {
            harm
        } else {
            ts_s + harm
        }
    }

    pub(super) fn done(&self) -> bool {
        self.work_s >= self.spec.hold_s - 1e-9
    }

    pub(super) fn outcome(&self) -> ClinicalOutcome {
        let p = &self.spec.ischaemia;
        ClinicalOutcome {
            completed: self.done(),
            work_s: self.work_s,
            lost_time_s: self.time_s - self.work_s,
            releases: self.releases,
            ischaemic_dose_min: self.truth.dose(),
            peak_load_min: self.truth.peak_load(),
            infarct_probability: self.probability,
            injury: self.truth.injury(p),
        }
    }
}

/// What a clinical episode did to the surgeon's time and to the tissue.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ClinicalOutcome {
    /// The required working time was reached.
    pub completed: bool,
    /// Working time at the exposure, s.
    pub work_s: f64,
    /// Time not working (before the first exposure and during releases), s.
    pub lost_time_s: f64,
    /// Times the blade left the exposure after working there.
    pub releases: usize,
    /// Cumulative ischaemic dose, min of complete-ischaemia equivalent
    /// ([`crate::ischaemia::IschaemiaState::dose`]).
    pub ischaemic_dose_min: f64,
    /// Largest ischaemic load, min ([`crate::ischaemia::IschaemiaState::peak_load`]).
    pub peak_load_min: f64,
    /// Infarct probability of the peak load.
    pub infarct_probability: f64,
    /// An infarct is more likely than not.
    pub injury: bool,
}
