//! The configuration reference: every key a config file may set, with its
//! unit, meaning and the range the loader enforces, as data. The table in
//! `docs/configuration.md` is generated from it ([`markdown`]), with each
//! preset's resolved value, and `tests/spec/config_reference.rs` holds it
//! to the code: its keys are exactly those of the presets' resolved
//! configurations (and of [`example_configs`], which set the optional
//! tables), and every range is probed through the loader at and beyond
//! each end.

use crate::config::{ArmConfig, Config};
use crate::task::{Preset, SurgerySpec, Task, TiltSpec, MAX_HORIZON_STEPS, MAX_TILT_RAD};

/// One end of an interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum End {
    /// The end itself is allowed.
    Closed(f64),
    /// The end itself is refused; everything strictly beyond it on the
    /// inside is allowed.
    Open(f64),
}

impl End {
    /// The end's value.
    pub fn value(self) -> f64 {
        match self {
            End::Closed(v) | End::Open(v) => v,
        }
    }
}

/// A finite number's allowed interval (NaN and infinities are refused);
/// `None` leaves that side unbounded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    /// Lower end.
    pub lo: Option<End>,
    /// Upper end.
    pub hi: Option<End>,
}

/// Any finite number.
pub const FINITE: Interval = Interval { lo: None, hi: None };
/// A positive finite number, `(0, inf)`.
pub const POSITIVE: Interval = Interval {
    lo: Some(End::Open(0.0)),
    hi: None,
};
/// A non-negative finite number, `[0, inf)`.
pub const NON_NEGATIVE: Interval = Interval {
    lo: Some(End::Closed(0.0)),
    hi: None,
};
/// A probability, `[0, 1]`.
pub const PROBABILITY: Interval = Interval {
    lo: Some(End::Closed(0.0)),
    hi: Some(End::Closed(1.0)),
};
/// The contact map's cell edge, `[0.5, 10]` mm.
const CELL_EDGE_M: Interval = Interval {
    lo: Some(End::Closed(0.5e-3)),
    hi: Some(End::Closed(10e-3)),
};
/// A tilt or incline at most 10 deg in size.
const INCLINE_RAD: Interval = Interval {
    lo: Some(End::Closed(-MAX_TILT_RAD)),
    hi: Some(End::Closed(MAX_TILT_RAD)),
};

impl Interval {
    /// Whether `v` is inside.
    pub fn contains(&self, v: f64) -> bool {
        let lo = match self.lo {
            None => true,
            Some(End::Closed(a)) => v >= a,
            Some(End::Open(a)) => v > a,
        };
        let hi = match self.hi {
            None => true,
            Some(End::Closed(b)) => v <= b,
            Some(End::Open(b)) => v < b,
        };
        v.is_finite() && lo && hi
    }

    fn text(&self) -> String {
        let lo = match self.lo {
            None => "(-inf".to_string(),
            Some(End::Closed(a)) => format!("[{a}"),
            Some(End::Open(a)) => format!("({a}"),
        };
        let hi = match self.hi {
            None => "inf)".to_string(),
            Some(End::Closed(b)) => format!("{b}]"),
            Some(End::Open(b)) => format!("{b})"),
        };
        if self.lo.is_none() && self.hi.is_none() {
            "any finite".into()
        } else {
            format!("{lo}, {hi}")
        }
    }
}

/// What the loader accepts for a key.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Range {
    /// Any value of the key's type: nothing is checked.
    Unchecked,
    /// `true` or `false`.
    Bool,
    /// A finite number in the interval.
    Number(Interval),
    /// A finite number other than 0.
    NonZero,
    /// A whole number in `[min, max]`.
    Integer {
        /// Smallest.
        min: i64,
        /// Largest.
        max: i64,
    },
    /// A pair `[a, b]`, each finite in its interval, and `a <= b` when
    /// `ordered`.
    Pair {
        /// The first element's interval.
        first: Interval,
        /// The second element's interval.
        second: Interval,
        /// Whether `first <= second` is required.
        ordered: bool,
    },
    /// A non-empty list of finite numbers, each in the interval.
    List(Interval),
    /// A list of finite numbers, each in the interval; empty allowed.
    ListOrEmpty(Interval),
    /// A list of whole numbers, each in `[min, max]`; empty allowed.
    IntegerList {
        /// Smallest.
        min: i64,
        /// Largest.
        max: i64,
    },
    /// One of these strings.
    OneOf(&'static [&'static str]),
    /// A list of these strings.
    ListOf(&'static [&'static str]),
    /// A physics step dividing `period_s` into a whole number of steps
    /// from `steps.0` to `steps.1`.
    StepOf {
        /// The period divided, s.
        period_s: f64,
        /// Fewest and most steps.
        steps: (u32, u32),
    },
    /// A path to a CSV file of `stretch,force_norm` rows, at least two, the
    /// stretch increasing, every value finite.
    CsvFile,
}

impl Range {
    fn text(&self) -> String {
        match self {
            Range::Unchecked => "unchecked".into(),
            Range::Bool => "true, false".into(),
            Range::Number(i) => i.text(),
            Range::NonZero => "finite, not 0".into(),
            Range::Integer { min, max } if *max == i64::MAX => format!("whole, at least {min}"),
            Range::Integer { min, max } => format!("whole, [{min}, {max}]"),
            Range::Pair {
                first,
                second,
                ordered,
            } => {
                let each = if first == second {
                    format!("each {}", first.text())
                } else {
                    format!("{}; {}", first.text(), second.text())
                };
                if *ordered {
                    format!("[lo, hi], {each}, lo <= hi")
                } else {
                    format!("[a, b]: {each}")
                }
            }
            Range::List(i) => format!("non-empty list, each {}", i.text()),
            Range::ListOrEmpty(i) => format!("list (empty allowed), each {}", i.text()),
            Range::IntegerList { min, max } => {
                format!("list of whole numbers (empty allowed), each in [{min}, {max}]")
            }
            Range::OneOf(v) => v
                .iter()
                .map(|s| format!("`{s}`"))
                .collect::<Vec<_>>()
                .join(", "),
            Range::ListOf(v) => format!(
                "list of: {}",
                v.iter()
                    .map(|s| format!("`{s}`"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            Range::StepOf { period_s, steps } => {
                format!("{period_s} s / n, n whole in [{}, {}]", steps.0, steps.1)
            }
            Range::CsvFile => "a readable CSV (>= 2 rows, stretch increasing, finite)".into(),
        }
    }
}

/// One configuration key.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Key {
    /// Its dotted path (`task.clinical.surgery.pause_s`).
    pub key: &'static str,
    /// Its unit (SI unless the name says otherwise: `_mmhg`, `_min`); `1`
    /// for a dimensionless number, `-` for a name, a flag or a path.
    pub unit: &'static str,
    /// What it means, in one line.
    pub description: &'static str,
    /// The range the loader enforces on the key alone.
    pub range: Range,
    /// The range is checked only when these keys hold these values (dotted
    /// key, TOML value); the key is ignored otherwise.
    pub when: &'static [(&'static str, &'static str)],
    /// Rules that tie the key to others, in words ("" when none).
    pub also: &'static str,
}

/// A key with no `when` condition and no rule tying it to others.
pub const fn key(
    key: &'static str,
    unit: &'static str,
    range: Range,
    description: &'static str,
) -> Key {
    Key {
        key,
        unit,
        description,
        range,
        when: &[],
        also: "",
    }
}

impl Key {
    const fn also(mut self, also: &'static str) -> Self {
        self.also = also;
        self
    }

    const fn when(mut self, when: &'static [(&'static str, &'static str)]) -> Self {
        self.when = when;
        self
    }
}

const fn num(i: Interval) -> Range {
    Range::Number(i)
}

const fn pair(i: Interval, ordered: bool) -> Range {
    Range::Pair {
        first: i,
        second: i,
        ordered,
    }
}

/// The tissue parameter sets by name (`randomization.literature_sets`).
const PARAMETER_SETS: &[&str] = &crate::tissue::ParameterSet::NAMES;

/// What `tissue.parameter_set` accepts: `custom` or a set's name.
const CUSTOM_OR_SETS: &[&str] = &crate::tissue::ParameterSet::CUSTOM_OR_NAMES;

const TILT: Interval = Interval {
    lo: Some(End::Open(0.0)),
    hi: Some(End::Closed(MAX_TILT_RAD)),
};

const AT_LEAST_ONE: Interval = Interval {
    lo: Some(End::Closed(1.0)),
    hi: None,
};

const UNIT_OPEN: Interval = Interval {
    lo: Some(End::Open(0.0)),
    hi: Some(End::Open(1.0)),
};

const SURGERY_DURATION_S: Interval = Interval {
    lo: Some(End::Open(0.0)),
    hi: Some(End::Closed(crate::task::MAX_DURATION_S)),
};

const VISCOELASTIC: &[(&str, &str)] = &[("tissue.viscoelastic", "true")];
const CUSTOM_OGDEN: &[(&str, &str)] = &[
    ("tissue.law", "\"ogden\""),
    ("tissue.parameter_set", "\"custom\""),
];
const TABLE_LAW: &[(&str, &str)] = &[("tissue.law", "\"table\"")];

/// Every key, in the order of the generated table.
pub const KEYS: &[Key] = &[
    key("preset", "-", Range::OneOf(&["paper", "variational", "goal", "robust", "clinical", "clinical-robust", "surgery"]),
        "The preset the file's other keys patch (`clinical_robust` is read as `clinical-robust`)."),
    // [task]
    key("task.target.fixed.x_d_m", "m", num(POSITIVE), "Target displacement `x_d`, the same every episode.")
        .also("x_d + task.overshoot_tolerance_m <= task.deformation_limit_m; on the surgery presets at least task.clinical.surgery.exposure_m's max"),
    key("task.target.uniform.min_m", "m", num(POSITIVE), "Smallest target of a target drawn uniformly per episode (instead of `fixed`).")
        .also("at most task.target.uniform.max_m"),
    key("task.target.uniform.max_m", "m", num(POSITIVE), "Largest target of a drawn target.")
        .also("at least task.target.uniform.min_m; max + task.overshoot_tolerance_m <= task.deformation_limit_m"),
    key("task.overshoot_tolerance_m", "m", num(POSITIVE), "Overshoot tolerance `dx`: past `x_d + dx` the episode terminates.")
        .also("max target + it <= task.deformation_limit_m"),
    key("task.success_tolerance_m", "m", num(POSITIVE), "Success: the episode ends within this distance of `x_d` without termination."),
    key("task.ts_s", "s", num(POSITIVE), "Control period `Ts`.")
        .also("surgery: every phase at least one period; duration_s within horizon_steps x ts_s"),
    key("task.horizon_steps", "1", Range::Integer { min: 1, max: MAX_HORIZON_STEPS as i64 }, "Control steps per episode.")
        .also("surgery: horizon_steps x ts_s at least task.clinical.surgery.duration_s"),
    key("task.v_max_m_s", "m/s", num(POSITIVE), "Largest blade speed."),
    key("task.weights.lambda_f", "N^-2", num(NON_NEGATIVE), "Force term weight `lambda_F` of the cost `J` (seed Table 1)."),
    key("task.weights.lambda_err", "m^-2", num(NON_NEGATIVE), "Position error weight `lambda_err` of `J`."),
    key("task.weights.lambda_v", "s^2 m^-2", num(POSITIVE), "Speed weight `lambda_v` of `J`."),
    key("task.reward", "-", Range::OneOf(&["clinical"]), "The clinical reward (minus each step's share of `J` over the working time), or a `paper` / `variational` table.")
        .also("the clinical reward and a [task.clinical] table go together"),
    key("task.reward.paper.l1", "1", num(FINITE), "Seed Eq. 6 `lambda_1`: force and error weight."),
    key("task.reward.paper.l2", "1", num(FINITE), "Seed Eq. 6 `lambda_2`: speed weight."),
    key("task.reward.paper.l3", "1", num(FINITE), "Seed Eq. 6 `lambda_3`: error weight."),
    key("task.reward.paper.penalty", "1", num(FINITE), "Reward added on termination (seed: -15)."),
    key("task.reward.paper.length_unit_m", "m", num(POSITIVE), "The length unit the seed's numbers are read in (Eq. 6 is evaluated in it)."),
    key("task.reward.variational.penalty", "1", num(FINITE), "Reward added on termination, in units of the optimal cost `J*`."),
    key("task.reward.variational.end_weight", "1", num(NON_NEGATIVE), "End-condition weight `K`: finishing earns `K J*` beyond its cost."),
    key("task.pressure_limit_pa", "Pa", num(POSITIVE), "Contact pressure limit the shield keeps (20 mmHg: Rosenorn & Diemer 1985).")
        .also("surgery: equal to task.clinical.surgery.ceiling_pa"),
    key("task.deformation_limit_m", "m", num(POSITIVE), "Tissue deformation limit: the blade never passes it.")
        .also("at least max target + overshoot tolerance; in compression below tissue.l0_m and randomization.l0_m's min"),
    key("task.target_in_observation", "-", Range::Bool, "Give the target to the policy as an observation."),
    key("task.closing_tolerance_m", "m", num(NON_NEGATIVE), "Closing by more than this terminates (Algorithm 4's third condition)."),
    key("task.action_scaling", "-", Range::OneOf(&["range", "target_fraction", "signed", "position"]), "How a learned policy's normalised action maps to a speed."),
    key("task.releases_allowed", "-", Range::Bool, "The controller may move the blade back (release) at up to `v_max`."),
    key("task.position_resolution_m", "m", num(NON_NEGATIVE), "Sensing resolution: a sensed position above minus this is not \"negative\"."),
    key("task.shield.peak_cell_m", "m", num(CELL_EDGE_M), "The shield certifies the contact map's peak cell of this edge instead of the mean pressure (optional; off: the mean).")
        .also("not with [task.tilt]; the arm refuses a tilted blade under it"),
    key("task.tilt.max_rad", "rad", num(TILT), "The blade's tilt about its width as a second control, up to this size (optional table; off: a square blade)."),
    key("task.tilt.surface_incline_rad", "rad", num(INCLINE_RAD), "The fold surface's fixed incline against the square blade, hidden from the controller (optional; off: 0).")
        .also("not with task.tilt.surface_incline_range_rad; non-zero: the kinematic environment only"),
    key("task.tilt.surface_incline_range_rad", "rad", pair(INCLINE_RAD, true), "The fold's incline drawn uniform per episode (optional).")
        .also("not with task.tilt.surface_incline_rad; non-zero: the kinematic environment only"),
    // [task.clinical]
    key("task.clinical.exposure_m", "m", num(POSITIVE), "Working exposure: the surgeon works while the blade is at least `exposure_m - exposure_tolerance_m` open."),
    key("task.clinical.exposure_tolerance_m", "m", num(POSITIVE), "How far under the exposure still counts as working."),
    key("task.clinical.hold_s", "s", num(POSITIVE), "Working time the surgeon needs at the exposure (surgery: the procedure's length)."),
    key("task.clinical.harm_weight_s", "s", num(NON_NEGATIVE), "Weight of the ischaemic harm, s of working time per unit of infarct probability (modelling choice)."),
    key("task.clinical.harm_cell_m", "m", num(CELL_EDGE_M), "The harm models run on the contact map's peak cell of this edge instead of the mean pressure (optional; off: the mean)."),
    key("task.clinical.ischaemia.mean_arterial_mmhg", "mmHg", num(POSITIVE), "Mean arterial pressure `MAP` of the ischaemia model."),
    key("task.clinical.ischaemia.autoregulation_limit_mmhg", "mmHg", num(POSITIVE), "Lower limit of autoregulation `P_lla` (Lassen)."),
    key("task.clinical.ischaemia.flow_exponent", "1", num(POSITIVE), "Exponent `n` of the passive pressure-flow curve below `P_lla` (fit to Rosenorn & Diemer 1982)."),
    key("task.clinical.ischaemia.ischaemic_flow_fraction", "1", num(UNIT_OPEN), "Flow fraction `f_c` below which the tissue accrues ischaemic load."),
    key("task.clinical.ischaemia.recovery_time_constant_min", "min", num(POSITIVE), "Recovery time constant of the load on reperfusion (modelling choice)."),
    key("task.clinical.ischaemia.load_50_min", "min", num(POSITIVE), "Peak load `L50` at which an infarct is as likely as not."),
    key("task.clinical.ischaemia.steepness", "1", num(POSITIVE), "Steepness `k` of the log-logistic infarct probability."),
    // [task.clinical.surgery]
    key("task.clinical.surgery.duration_s", "s", num(SURGERY_DURATION_S), "Length of the procedure.")
        .also("within task.horizon_steps x task.ts_s; at most 100000 phases of the shortest work phase or pause; literature: at least duration_range_min's max x 60"),
    key("task.clinical.surgery.work_phase_s", "s", pair(POSITIVE, true), "Working phases' length, uniform (modelling choice).")
        .also("min at least task.ts_s; duration_s / min at most 100000"),
    key("task.clinical.surgery.pause_s", "s", pair(POSITIVE, true), "Pauses' length, uniform (modelling choice).")
        .also("min at least task.ts_s; duration_s / min at most 100000"),
    key("task.clinical.surgery.mean_arterial_normal_mmhg", "mmHg",
        Range::Pair { first: POSITIVE, second: NON_NEGATIVE, ordered: false },
        "Normotensive mean arterial pressure: [mean, standard deviation], truncated at 3 deviations."),
    key("task.clinical.surgery.hypotension_probability", "1", num(PROBABILITY), "Probability that a procedure has a hypotensive period (modelling choice)."),
    key("task.clinical.surgery.hypotension_mmhg", "mmHg", pair(POSITIVE, true), "Depth of hypotension, uniform."),
    key("task.clinical.surgery.hypotension_s", "s", pair(POSITIVE, true), "Length of the hypotensive period (modelling choice)."),
    key("task.clinical.surgery.mean_arterial_ramp_s", "s", num(NON_NEGATIVE), "Ramp into and out of hypotension (modelling choice)."),
    key("task.clinical.surgery.rpp_threshold_mmhg", "mmHg", num(POSITIVE), "Perfusion pressure under which the tissue is ischaemic by the human criterion (Rosenorn 1987)."),
    key("task.clinical.surgery.rpp_duration_s", "s", pair(POSITIVE, true), "Time under the threshold that predicts an infarct, drawn per patient, hidden (Rosenorn 1987)."),
    key("task.clinical.surgery.recovery_min", "min", pair(POSITIVE, true), "Recovery time constant of the dose model's load, drawn per patient, hidden."),
    key("task.clinical.surgery.exposure_m", "m", pair(POSITIVE, true), "The exposure each working phase needs, uniform per phase.")
        .also("max at most the task's target"),
    key("task.clinical.surgery.ceiling_pa", "Pa", num(POSITIVE), "Hard pressure ceiling the shield certifies.")
        .also("equal to task.pressure_limit_pa"),
    key("task.clinical.surgery.relaxation_slowdown_per_reretraction", "1", pair(AT_LEAST_ONE, true),
        "Factor on the relaxation time constants per re-retraction, drawn per patient, hidden (direction: Hongo 1987; size: modelling choice)."),
    // [task.clinical.surgery.literature]
    key("task.clinical.surgery.literature.duration_median_min", "min", num(POSITIVE), "Median length of the retraction, log-normal (Krayenbuhl 2011; optional table, the surgery-v2 suite's; the kinematic environment only)."),
    key("task.clinical.surgery.literature.duration_log_sd", "1", num(NON_NEGATIVE), "Standard deviation of the length's logarithm (modelling choice)."),
    key("task.clinical.surgery.literature.duration_range_min", "min", pair(POSITIVE, true), "The drawn lengths are clipped to this range (Krayenbuhl 2011).")
        .also("max x 60 at most task.clinical.surgery.duration_s"),
    key("task.clinical.surgery.literature.tolerance_spread", "1", num(AT_LEAST_ONE), "Ratio of the most to the least sensitive patient's pressure sensitivity (Rosenorn & Diemer 1982)."),
    key("task.clinical.surgery.literature.flow_sample_s", "s", num(NON_NEGATIVE), "The flow monitor's sampling period; 0 turns it off (modelling choice).")
        .also("above 0 not with [task.tilt] (refused when the environment is built)"),
    key("task.clinical.surgery.literature.flow_noise_sd", "1", num(NON_NEGATIVE), "The flow reading's relative noise, standard deviation (modelling choice)."),
    key("task.clinical.surgery.literature.shift_mm", "mm",
        Range::Pair { first: FINITE, second: NON_NEGATIVE, ordered: false },
        "Cortical shift: [mean, standard deviation], normal (Miga 2016)."),
    key("task.clinical.surgery.literature.shift_range_mm", "mm", pair(POSITIVE, true), "The shift is clipped to this range (Miga 2016)."),
    key("task.clinical.surgery.literature.shift_fraction", "1", pair(PROBABILITY, true), "The part of the shift along the blade's normal, uniform (modelling choice)."),
    key("task.clinical.surgery.literature.shift_time_constant_min", "min", num(POSITIVE), "Time constant of the shift (modelling choice)."),
    key("task.clinical.surgery.literature.force_noise_sd_n", "N", num(NON_NEGATIVE), "The force sensor's noise, standard deviation (modelling choice after Watanabe 2016)."),
    key("task.clinical.surgery.literature.force_drift_n_per_sqrt_min", "N min^-1/2", num(NON_NEGATIVE), "The force sensor's zero drift, a random walk (modelling choice)."),
    key("task.clinical.surgery.literature.force_drift_max_n", "N", num(NON_NEGATIVE), "The largest zero drift (modelling choice)."),
    // [tissue]
    key("tissue.law", "-", Range::OneOf(&["ogden", "table"]), "Elastic law: one-term Ogden, or the force table in `table_csv`."),
    key("tissue.parameter_set", "-", Range::OneOf(CUSTOM_OR_SETS), "A named literature set of Ogden parameters; `custom` uses `mu_pa` and `alpha`.")
        .when(&[("tissue.law", "\"ogden\"")]),
    key("tissue.mu_pa", "Pa", num(POSITIVE), "Ogden initial shear modulus.").when(CUSTOM_OGDEN),
    key("tissue.alpha", "1", Range::NonZero, "Ogden exponent.").when(CUSTOM_OGDEN),
    key("tissue.table_csv", "-", Range::CsvFile, "CSV of `stretch,force_norm`; a relative path is read beside the config file.")
        .when(TABLE_LAW)
        .also("in compression the table must start at a stretch of at most 1 - task.deformation_limit_m / l0_m"),
    key("tissue.table_p_max_pa", "Pa", num(POSITIVE), "Pressure that scales the table's normalised force (seed Eq. 5).").when(TABLE_LAW),
    key("tissue.l0_m", "m", num(POSITIVE), "Undeformed tissue length `L0`.")
        .also("in compression above task.deformation_limit_m"),
    key("tissue.loading", "-", Range::OneOf(&["tension", "compression"]), "Loading direction: `l = 1 + x / L0` or `l = 1 - x / L0` (the tissue under the blade).")
        .also("compression needs task.deformation_limit_m below tissue.l0_m"),
    key("tissue.area_m2", "m^2", num(POSITIVE), "Blade contact area."),
    key("tissue.viscoelastic", "-", Range::Bool, "Quasi-linear viscoelastic relaxation on."),
    key("tissue.prony.g", "1", Range::List(UNIT_OPEN), "Prony relaxation amplitudes `g_k`.")
        .when(VISCOELASTIC)
        .also("sum below 1; as many as tissue.prony.tau_s"),
    key("tissue.prony.tau_s", "s", Range::List(POSITIVE), "Prony relaxation time constants `tau_k`.")
        .when(VISCOELASTIC)
        .also("as many as tissue.prony.g"),
    // [randomization]
    key("randomization.enabled", "-", Range::Bool, "Draw a new tissue and sensor noise every episode."),
    key("randomization.mu_scale", "1", pair(POSITIVE, true), "Factor on the nominal shear modulus (on a table law: on its `P_max`)."),
    key("randomization.alpha", "1", pair(FINITE, true), "Ogden exponent drawn (not on a table law).")
        .also("must not include 0"),
    key("randomization.l0_m", "m", pair(POSITIVE, true), "Undeformed length `L0` drawn.")
        .also("enabled, in compression: min above task.deformation_limit_m"),
    key("randomization.literature_probability", "1", num(PROBABILITY), "Probability of drawing a named literature set instead."),
    key("randomization.literature_sets", "-", Range::ListOf(PARAMETER_SETS), "The sets drawn from with `literature_probability` (an empty list: never)."),
    key("randomization.viscoelastic_probability", "1", num(PROBABILITY), "Probability the drawn tissue is viscoelastic."),
    key("randomization.force_noise_std_n", "N", num(NON_NEGATIVE), "Force sensor noise, standard deviation (truncated)."),
    key("randomization.position_noise_std_m", "m", num(NON_NEGATIVE), "Position sensor noise, standard deviation (truncated)."),
    key("randomization.tau_scale", "1", pair(POSITIVE, true), "Factor on every relaxation time constant of a viscoelastic draw."),
    key("randomization.mean_arterial_mmhg", "mmHg", pair(POSITIVE, true), "Mean arterial pressure of the patient drawn (clinical tasks; optional: the task's own)."),
    // [arm]
    key("arm.physics_step_s", "s",
        Range::StepOf { period_s: 0.02, steps: ArmConfig::SUBSTEPS_RANGE },
        "rapier's physics step of the arm co-simulation (the range the shield's substep guard was searched over)."),
];

/// The key `key`'s entry.
pub fn find(key: &str) -> Option<&'static Key> {
    KEYS.iter().find(|k| k.key == key)
}

/// Configurations that set what no preset does, so that every key of
/// [`KEYS`] occurs in some configuration: the `surgery-v2` suite's
/// (`task.clinical.surgery.literature`), a peak-cell shield and harm, a
/// drawn patient blood pressure, and the tilt control with a fixed and a
/// drawn incline. Each is a valid configuration.
pub fn example_configs() -> Vec<(&'static str, Config)> {
    let mut peak = Config::preset(Preset::Clinical);
    peak.task.shield.peak_cell_m = Some(2e-3);
    if let Some(c) = peak.task.clinical.as_mut() {
        c.harm_cell_m = Some(2e-3);
    }
    let tilt = |incline: Option<f64>, range: Option<[f64; 2]>| {
        let mut c = Config::preset(Preset::Variational);
        c.task.tilt = Some(TiltSpec {
            surface_incline_rad: incline,
            surface_incline_range_rad: range,
            ..TiltSpec::new(0.1)
        });
        c
    };
    vec![
        (
            "surgery-v2",
            Config {
                task: Task::surgery(SurgerySpec::literature()),
                ..Config::preset(Preset::Surgery)
            },
        ),
        ("clinical, peak-cell shield and harm", peak),
        ("variational, tilt, fixed incline", tilt(Some(0.05), None)),
        (
            "variational, tilt, drawn incline",
            tilt(None, Some([-0.05, 0.05])),
        ),
    ]
}

/// Every leaf of a TOML tree as a dotted key with its value (arrays are
/// leaves).
pub fn leaves(table: &toml::Table) -> Vec<(String, toml::Value)> {
    fn walk(t: &toml::Table, prefix: &str, out: &mut Vec<(String, toml::Value)>) {
        for (k, v) in t {
            let path = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(sub) => walk(sub, &path, out),
                v => out.push((path, v.clone())),
            }
        }
    }
    let mut out = Vec::new();
    walk(table, "", &mut out);
    out
}

/// A configuration as a TOML tree.
pub fn tree(config: &Config) -> toml::Table {
    config.tree()
}

fn cell(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => {
            let s = s
                .strip_prefix(concat!(env!("CARGO_MANIFEST_DIR"), "/"))
                .unwrap_or(s);
            format!("`{s}`")
        }
        toml::Value::Float(f) => format!("{f}"),
        toml::Value::Integer(i) => format!("{i}"),
        toml::Value::Boolean(b) => format!("{b}"),
        toml::Value::Array(a) => {
            let items: Vec<String> = a
                .iter()
                .map(|x| match x {
                    toml::Value::String(s) => s.clone(),
                    x => cell(x),
                })
                .collect();
            format!("[{}]", items.join(", "))
        }
        v => v.to_string(),
    }
}

/// A table of `keys` with a column of values per tree (`(name, leaves)`):
/// key, unit, the range the loader enforces, each tree's value ("—" where
/// it has no such key), meaning.
pub fn table(keys: &[Key], trees: &[(String, Vec<(String, toml::Value)>)]) -> String {
    let mut out = String::new();
    out.push_str("| key | unit | range the loader enforces |");
    for (name, _) in trees {
        out.push_str(&format!(" `{name}` |"));
    }
    out.push_str(" meaning |\n|---|---|---|");
    for _ in trees {
        out.push_str("---|");
    }
    out.push_str("---|\n");
    for k in keys {
        let mut range = k.range.text();
        if !k.when.is_empty() {
            let w: Vec<String> = k.when.iter().map(|(k, v)| format!("`{k} = {v}`")).collect();
            range.push_str(&format!("; checked with {}", w.join(", ")));
        }
        if !k.also.is_empty() {
            range.push_str(&format!("; {}", k.also));
        }
        out.push_str(&format!("| `{}` | {} | {} |", k.key, k.unit, range));
        for (_, leaves) in trees {
            let v = leaves
                .iter()
                .find(|(path, _)| path == k.key)
                .map_or("—".to_string(), |(_, v)| cell(v));
            out.push_str(&format!(" {v} |"));
        }
        out.push_str(&format!(" {} |\n", k.description));
    }
    out
}

/// The reference as Markdown: one row per key, with each preset's resolved
/// value ("—" where the preset has no such key).
pub fn markdown() -> String {
    let trees: Vec<(String, Vec<(String, toml::Value)>)> = Preset::ALL
        .iter()
        .map(|&p| (p.name().to_string(), leaves(&tree(&Config::preset(p)))))
        .collect();
    let mut out = table(KEYS, &trees);
    out.push_str(
        "\nRenamed keys: a file that uses the old name is refused by an error \
         naming the new one.\n\n| old key | new key |\n|---|---|\n",
    );
    for (old, new) in super::RENAMED_KEYS {
        out.push_str(&format!("| `{old}` | `{new}` |\n"));
    }
    out
}
