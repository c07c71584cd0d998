//! The outward step record: one field table ([`FIELDS`]) gives the single
//! environment's `info` dict and the vector environment's columns.

use neuroretract::env::{ClinicalOutcome, Fault, Obs, Step, MAX_OBS};
use neuroretract::safety::Intervention;
use neuroretract::task::Termination;

use crate::*;

/// Per-environment results of one vector step, gathered on the pool.
#[derive(Clone, Copy, Default)]
pub(crate) struct Out {
    pub(crate) obs: [f32; MAX_OBS],
    pub(crate) reward: f64,
    pub(crate) terminated: bool,
    pub(crate) truncated: bool,
    pub(crate) x_m: f64,
    pub(crate) force_n: f64,
    pub(crate) sensed_x_m: f64,
    pub(crate) sensed_force_n: f64,
    pub(crate) x_d_m: f64,
    pub(crate) pressure_pa: f64,
    pub(crate) peak_pressure_pa: f64,
    pub(crate) v_cmd_m_s: f64,
    pub(crate) v_m_s: f64,
    pub(crate) cost_j: f64,
    pub(crate) terms: [f64; 3],
    pub(crate) j: f64,
    pub(crate) termination: u8,
    pub(crate) intervention: u8,
    pub(crate) fault: u8,
    pub(crate) interventions: i64,
    pub(crate) retreats: i64,
    pub(crate) limit_breaches: i64,
    pub(crate) steps: i64,
    pub(crate) is_success: bool,
    pub(crate) episode_peak_pressure_pa: f64,
    pub(crate) episode_limit_breaches: i64,
    pub(crate) reset: bool,
    pub(crate) clinical: Option<ClinicalOutcome>,
    pub(crate) final_obs: Option<[f32; MAX_OBS]>,
}

/// A value of the outward step record.
#[derive(Clone, Copy)]
pub(crate) enum Val {
    F(f64),
    I(i64),
    B(bool),
}

/// One field of the outward step record: the single environment's `info`
/// key and the vector environment's column of the same name.
pub(crate) struct Field {
    pub(crate) name: &'static str,
    /// `Some(true)`: clinical tasks only; `Some(false)`: the seed's tasks
    /// only; `None`: every task.
    pub(crate) clinical: Option<bool>,
    /// The single environment reports it once the episode has ended (the
    /// vector environment in every row).
    pub(crate) at_end: bool,
    pub(crate) get: fn(&Out) -> Val,
}

impl Field {
    pub(crate) fn carried(&self, clinical: bool) -> bool {
        self.clinical.is_none_or(|c| c == clinical)
    }
}

pub(crate) const fn field(
    name: &'static str,
    clinical: Option<bool>,
    get: fn(&Out) -> Val,
) -> Field {
    Field {
        name,
        clinical,
        at_end: false,
        get,
    }
}

pub(crate) const fn at_end(name: &'static str, get: fn(&Out) -> Val) -> Field {
    Field {
        name,
        clinical: None,
        at_end: true,
        get,
    }
}

/// The clinical outcome's field, or its zero before there is one.
pub(crate) fn outcome<T: Default>(o: &Out, f: impl Fn(&ClinicalOutcome) -> T) -> T {
    o.clinical.as_ref().map(f).unwrap_or_default()
}

/// Every numeric field of the outward step record, in one table for both
/// environments (the names of the termination, fault and intervention are
/// added beside it: strings in the single environment, codes in the vector).
pub(crate) const FIELDS: &[Field] = &[
    field("x_m", None, |o| Val::F(o.x_m)),
    field("force_n", None, |o| Val::F(o.force_n)),
    field("sensed_x_m", None, |o| Val::F(o.sensed_x_m)),
    field("sensed_force_n", None, |o| Val::F(o.sensed_force_n)),
    field("x_d_m", None, |o| Val::F(o.x_d_m)),
    field("pressure_pa", None, |o| Val::F(o.pressure_pa)),
    field("peak_pressure_pa", None, |o| Val::F(o.peak_pressure_pa)),
    field("v_cmd_m_s", None, |o| Val::F(o.v_cmd_m_s)),
    field("v_m_s", None, |o| Val::F(o.v_m_s)),
    field("cost_j", None, |o| Val::F(o.cost_j)),
    field("j", None, |o| Val::F(o.j)),
    field("cost_lost_time_s", Some(true), |o| Val::F(o.terms[0])),
    field("cost_harm_s", Some(true), |o| Val::F(o.terms[1])),
    field("cost_force", Some(false), |o| Val::F(o.terms[0])),
    field("cost_error", Some(false), |o| Val::F(o.terms[1])),
    field("cost_speed", Some(false), |o| Val::F(o.terms[2])),
    field("shield_interventions", None, |o| Val::I(o.interventions)),
    field("shield_retreats", None, |o| Val::I(o.retreats)),
    field("limit_breaches", None, |o| Val::I(o.limit_breaches)),
    field("episode_steps", None, |o| Val::I(o.steps)),
    field("work_s", Some(true), |o| Val::F(outcome(o, |c| c.work_s))),
    field("lost_time_s", Some(true), |o| {
        Val::F(outcome(o, |c| c.lost_time_s))
    }),
    field("releases", Some(true), |o| {
        Val::I(outcome(o, |c| c.releases as i64))
    }),
    field("ischaemic_dose_min", Some(true), |o| {
        Val::F(outcome(o, |c| c.ischaemic_dose_min))
    }),
    field("peak_load_min", Some(true), |o| {
        Val::F(outcome(o, |c| c.peak_load_min))
    }),
    field("infarct_probability", Some(true), |o| {
        Val::F(outcome(o, |c| c.infarct_probability))
    }),
    field("injury", Some(true), |o| Val::B(outcome(o, |c| c.injury))),
    field("completed", Some(true), |o| {
        Val::B(outcome(o, |c| c.completed))
    }),
    field("demand_s", Some(true), |o| {
        Val::F(outcome(o, |c| c.demand_s))
    }),
    field("longest_low_rpp_s", Some(true), |o| {
        Val::F(outcome(o, |c| c.longest_low_rpp_s))
    }),
    field("infarct_criterion", Some(true), |o| {
        Val::F(outcome(o, |c| c.infarct_criterion))
    }),
    at_end("is_success", |o| Val::B(o.is_success)),
    at_end("episode_peak_pressure_pa", |o| {
        Val::F(o.episode_peak_pressure_pa)
    }),
    at_end("episode_limit_breaches", |o| {
        Val::I(o.episode_limit_breaches)
    }),
];

pub(crate) fn obs_array(obs: &Obs) -> [f32; MAX_OBS] {
    let mut f = [0.0_f32; MAX_OBS];
    for (o, x) in f.iter_mut().zip(obs.features()) {
        *o = *x as f32;
    }
    f
}

pub(crate) fn reset_out(s: &EnvState) -> Out {
    Out {
        obs: obs_array(&s.obs),
        x_m: s.obs.x_m,
        force_n: s.obs.force_n,
        x_d_m: s.obs.x_d_m,
        reset: true,
        ..Out::default()
    }
}

pub(crate) fn step_out(s: &EnvState, step: &Step) -> Out {
    let i = &step.info;
    let clinical = s.sim.env_ref().core().clinical_outcome();
    Out {
        obs: obs_array(&step.obs),
        reward: step.reward,
        terminated: step.terminated,
        truncated: step.truncated,
        x_m: i.x_m,
        force_n: i.force_n,
        sensed_x_m: i.sensed_x_m,
        sensed_force_n: i.sensed_force_n,
        x_d_m: s.obs.x_d_m,
        pressure_pa: i.pressure_pa,
        peak_pressure_pa: i.peak_pressure_pa,
        v_cmd_m_s: i.v_cmd_m_s,
        v_m_s: i.v_m_s,
        cost_j: i.cost_j,
        terms: s.terms,
        j: s.books.j,
        termination: Termination::code(i.termination),
        intervention: Intervention::code(i.intervention),
        fault: Fault::code(i.fault.as_ref()),
        interventions: s.books.interventions as i64,
        retreats: s.books.shield_retreats as i64,
        limit_breaches: i64::from(i.limit_breaches),
        steps: s.books.steps as i64,
        is_success: !s.running && s.books.success,
        episode_peak_pressure_pa: s.books.peak_pressure_pa,
        episode_limit_breaches: s.books.limit_breaches as i64,
        reset: false,
        clinical,
        final_obs: None,
    }
}
