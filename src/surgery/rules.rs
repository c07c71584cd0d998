//! The benchmark's yardsticks without a model of the patient: the best
//! constant blade speed, the 20 mmHg rule, and the reactive rule family
//! with every freedom a protocol has, tuned by a documented search over the
//! patients (the population rule) or on one known patient (the
//! patient-tuned rule).

use super::{par_map, run, SurgeryController, SurgeryObs, SurgeryOutcome, SurgerySpec};
use crate::env::Env;
use crate::tissue::PA_PER_MMHG;

/// One action throughout, in the clinical task's position map: hold the
/// blade at one displacement, m (through the shield, at the gain of the
/// reactive rule), whatever the demand and the blood pressure.
#[derive(Clone, Copy, Debug)]
pub struct ConstantPosition(pub f64);

impl SurgeryController for ConstantPosition {
    fn act(&mut self, o: &SurgeryObs) -> f64 {
        (0.5 * (self.0 - o.x_m)).clamp(-o.v_max_m_s, o.v_max_m_s)
    }
}

/// The reactive rule's freedoms.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RuleParams {
    /// How far past the working window's lower edge the blade holds, m (0:
    /// on the edge; more holds deeper than the phase needs, at most 0.5 mm
    /// short of the overshoot limit). In `[0, 6e-3]`.
    pub hold_offset_m: f64,
    /// How far under the exposure the blade goes in a pause, m (0: stays).
    /// In `[0, 10e-3]`.
    pub release_depth_m: f64,
    /// The perfusion pressure the rule keeps, mmHg: its pressure cap is
    /// `MAP - rpp_margin_mmhg` (it reacts to blood pressure). In `[0, 60]`.
    pub rpp_margin_mmhg: f64,
    /// A fixed pressure cap, mmHg, besides the perfusion one (the 20 mmHg
    /// rule sets 20). In `[5, 75]` (the largest pressure measured in
    /// patients; the shield's ceiling binds first).
    pub pressure_cap_mmhg: f64,
    /// Release after this long at the exposure without a pause, s (0:
    /// never). In `[0, 1800]`.
    pub release_every_s: f64,
    /// How long a periodic release lasts, s. In `[0, 300]`.
    pub release_for_s: f64,
    /// Position gain, 1/s.
    pub gain_1_s: f64,
}

impl RuleParams {
    /// The freedoms' ranges, `[min, max]` in field order (the gain apart).
    pub const RANGES: [[f64; 2]; 6] = [
        [0.0, 6e-3],
        [0.0, 10e-3],
        [0.0, 60.0],
        [5.0, 75.0],
        [0.0, 1800.0],
        [0.0, 300.0],
    ];

    /// From a point of the unit cube (one coordinate per range).
    pub fn from_unit(u: &[f64; 6]) -> Self {
        let r = Self::RANGES;
        let at = |i: usize| r[i][0] + (r[i][1] - r[i][0]) * u[i].clamp(0.0, 1.0);
        Self {
            hold_offset_m: at(0),
            release_depth_m: at(1),
            rpp_margin_mmhg: at(2),
            pressure_cap_mmhg: at(3),
            release_every_s: if u[4] < 0.2 { 0.0 } else { at(4) },
            release_for_s: at(5),
            gain_1_s: 0.5,
        }
    }

    /// The 20 mmHg rule as practice states it: hold at the exposure while
    /// the pressure stays under 20 mmHg, release fully in pauses and every
    /// 5 min for 1 min, no reaction to blood pressure.
    pub fn rule_20_mmhg() -> Self {
        Self {
            hold_offset_m: 0.5e-3,
            release_depth_m: 10e-3,
            rpp_margin_mmhg: 0.0,
            pressure_cap_mmhg: 20.0,
            release_every_s: 300.0,
            release_for_s: 60.0,
            gain_1_s: 0.5,
        }
    }
}

/// The reactive rule: go to the hold position while the surgeon needs the
/// exposure (under the pressure cap), to the release depth in pauses and
/// periodic releases; never press past the cap (back off when over it).
#[derive(Clone, Copy, Debug)]
pub struct ReactiveRule {
    /// Its freedoms.
    pub p: RuleParams,
    at_exposure_s: f64,
    releasing_until_s: f64,
}

impl ReactiveRule {
    /// The rule with freedoms `p`.
    pub fn new(p: RuleParams) -> Self {
        Self {
            p,
            at_exposure_s: 0.0,
            releasing_until_s: -1.0,
        }
    }
}

impl SurgeryController for ReactiveRule {
    fn reset(&mut self) {
        self.at_exposure_s = 0.0;
        self.releasing_until_s = -1.0;
    }

    fn act(&mut self, o: &SurgeryObs) -> f64 {
        let p = &self.p;
        let edge = o.exposure_m - o.tolerance_m;
        let periodic = o.t_s < self.releasing_until_s;
        if o.demand && o.x_m >= edge && !periodic {
            self.at_exposure_s += o.ts_s;
            if p.release_every_s > 0.0 && self.at_exposure_s >= p.release_every_s {
                self.releasing_until_s = o.t_s + p.release_for_s;
                self.at_exposure_s = 0.0;
            }
        } else if !o.demand {
            self.at_exposure_s = 0.0;
        }
        let releasing = !o.demand || o.t_s < self.releasing_until_s;
        let target = if releasing {
            o.exposure_m - p.release_depth_m
        } else {
            (edge + p.hold_offset_m).min(o.overshoot_m - 5e-4)
        }
        .max(0.0);
        let cap_pa = (o.mean_arterial_mmhg - p.rpp_margin_mmhg)
            .min(p.pressure_cap_mmhg)
            .max(0.0)
            * PA_PER_MMHG;
        let mut v = (p.gain_1_s * (target - o.x_m)).clamp(-o.v_max_m_s, o.v_max_m_s);
        if o.pressure_pa > cap_pa {
            // Over the cap: back off in proportion (1 mm per 10 mmHg over).
            let back = (o.pressure_pa - cap_pa) / PA_PER_MMHG * 1e-4 / o.ts_s;
            v = v.min(-back).max(-o.v_max_m_s);
        }
        v
    }
}

/// Mean `J` of `controller` over the procedures `seeds` on `env`.
pub fn mean_j(
    env: &mut dyn Env,
    controller: &mut dyn SurgeryController,
    seeds: &[u64],
    harm_weight_s: f64,
) -> f64 {
    let n = seeds.len().max(1) as f64;
    seeds
        .iter()
        .map(|&s| run(env, controller, s, harm_weight_s).j_s)
        .sum::<f64>()
        / n
}

/// Outcomes of `controller` on every seed.
pub fn outcomes(
    env: &mut dyn Env,
    controller: &mut dyn SurgeryController,
    seeds: &[u64],
    harm_weight_s: f64,
) -> Vec<SurgeryOutcome> {
    seeds
        .iter()
        .map(|&s| run(env, controller, s, harm_weight_s))
        .collect()
}

/// The search's record: the best freedoms, their mean `J`, and the best of
/// each restart (agreement between restarts is the convergence evidence).
#[derive(Clone, Debug)]
pub struct TunedRule {
    /// Best freedoms found.
    pub params: RuleParams,
    /// Their mean `J` on the tuning seeds, s.
    pub j_s: f64,
    /// Each restart's best mean `J`, s.
    pub restarts_j_s: Vec<f64>,
    /// Procedures simulated.
    pub evaluations: usize,
}

/// The population rule's search budget over the training patients (the
/// benchmark's examples use it: `surgery_need`, `surgery_learner`,
/// `surgery_arm`).
pub const POPULATION_SEARCH: Search = Search {
    restarts: 3,
    samples: 40,
    refine: 4,
    seed: 7,
};

/// The best constant action over `seeds` on `spec`'s kinematic model: the
/// hold position (m) with the lowest mean `J` on a grid of 41 positions
/// from 0 to 1.5 mm past the deepest exposure, and that mean, s.
pub fn tune_hold(spec: &SurgerySpec, seeds: &[u64], harm_weight_s: f64) -> (f64, f64) {
    let top_m = spec.exposure_m[1] + 1.5e-3;
    let mut best = (0.0, f64::INFINITY);
    for k in 0..=40 {
        let v = top_m * k as f64 / 40.0;
        let o = par_map(spec, seeds, |e, &s| {
            run(e, &mut ConstantPosition(v), s, harm_weight_s).j_s
        });
        let j = o.iter().sum::<f64>() / o.len().max(1) as f64;
        if j < best.1 {
            best = (v, j);
        }
    }
    best
}

/// The MPC's two freedoms over `seeds` on `spec`'s kinematic model, on a
/// grid: hold offset 0-6 mm by 1 mm and perfusion margin 10, 15, 20 or
/// 30 mmHg. Returns `((offset_m, margin_mmhg), mean J in s)`.
pub fn tune_mpc(
    spec: &SurgerySpec,
    nominal: &crate::tissue::Tissue,
    seeds: &[u64],
    harm_weight_s: f64,
) -> ((f64, f64), f64) {
    tune_mpc_grid(spec, seeds, harm_weight_s, |off, margin| {
        Mpc::new(nominal.clone(), off, margin)
    })
}

/// [`tune_mpc`] for the two-parameter [`Mpc2`]: the same grid, the same
/// training patients.
pub fn tune_mpc2(
    spec: &SurgerySpec,
    nominal: &crate::tissue::Tissue,
    seeds: &[u64],
    harm_weight_s: f64,
) -> ((f64, f64), f64) {
    tune_mpc_grid(spec, seeds, harm_weight_s, |off, margin| {
        Mpc2::new(nominal.clone(), off, margin)
    })
}

/// The MPCs' grid search: hold offset 0-6 mm by 1 mm, perfusion margin 10,
/// 15, 20 or 30 mmHg, the least mean `J` (the first of equals).
fn tune_mpc_grid<C: SurgeryController>(
    spec: &SurgerySpec,
    seeds: &[u64],
    harm_weight_s: f64,
    make: impl Fn(f64, f64) -> C + Sync,
) -> ((f64, f64), f64) {
    let mut best = ((0.0, 10.0), f64::INFINITY);
    for off in [0.0, 1e-3, 2e-3, 3e-3, 4e-3, 5e-3, 6e-3] {
        for margin in [10.0, 15.0, 20.0, 30.0] {
            let o = par_map(spec, seeds, |e, &s| {
                run(e, &mut make(off, margin), s, harm_weight_s).j_s
            });
            let j = o.iter().sum::<f64>() / o.len().max(1) as f64;
            if j < best.1 {
                best = ((off, margin), j);
            }
        }
    }
    best
}

/// The tuner's budget.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Search {
    /// Independent searches.
    pub restarts: usize,
    /// Uniform random points of the freedoms' cube per search.
    pub samples: usize,
    /// Rounds of the shrinking coordinate search around the best point.
    pub refine: usize,
    /// Seeds the searches' random streams (restart `r` uses `seed + r`).
    pub seed: u64,
}

/// Tune the reactive rule on `seeds` (mean `J`) with the budget `search`;
/// deterministic in `search.seed`.
pub fn tune(env: &mut dyn Env, seeds: &[u64], harm_weight_s: f64, search: Search) -> TunedRule {
    let Search {
        restarts,
        samples,
        refine,
        seed: search_seed,
    } = search;
    use rand::{Rng, SeedableRng};
    let mut evaluations = 0usize;
    let mut eval = |env: &mut dyn Env, u: &[f64; 6]| {
        evaluations += seeds.len();
        let mut rule = ReactiveRule::new(RuleParams::from_unit(u));
        mean_j(env, &mut rule, seeds, harm_weight_s)
    };
    let mut best: Option<([f64; 6], f64)> = None;
    let mut restarts_j_s = Vec::new();
    for r in 0..restarts.max(1) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(search_seed.wrapping_add(r as u64));
        let mut local: Option<([f64; 6], f64)> = None;
        for _ in 0..samples.max(1) {
            let u: [f64; 6] = std::array::from_fn(|_| rng.random::<f64>());
            let j = eval(env, &u);
            if local.is_none_or(|(_, b)| j < b) {
                local = Some((u, j));
            }
        }
        let (mut u, mut j) = local.expect("at least one sample");
        let mut step = 0.25;
        for _ in 0..refine {
            let mut improved = false;
            for i in 0..6 {
                for d in [-step, step] {
                    let mut c = u;
                    c[i] = (c[i] + d).clamp(0.0, 1.0);
                    if c[i] == u[i] {
                        continue;
                    }
                    let jc = eval(env, &c);
                    if jc < j {
                        (u, j, improved) = (c, jc, true);
                    }
                }
            }
            if !improved {
                step *= 0.5;
            }
        }
        restarts_j_s.push(j);
        if best.is_none_or(|(_, b)| j < b) {
            best = Some((u, j));
        }
    }
    let (u, j) = best.expect("at least one restart");
    TunedRule {
        params: RuleParams::from_unit(&u),
        j_s: j,
        restarts_j_s,
        evaluations,
    }
}

/// A model-predictive controller with an online estimate of the patient:
/// what a controls engineer would build. It reads the patient from the
/// force the tissue returns: the ratio of the sensed pressure to the nominal
/// tissue's elastic pressure at the sensed displacement, by recursive least
/// squares with forgetting (the effective stiffness scale, relaxation
/// included). It plans one step ahead with the model family: the deepest
/// position in the demanded window whose predicted pressure keeps the
/// perfusion margin at the current blood pressure and stays under the cap;
/// in pauses it holds (releases cost nothing and gain nothing unless the
/// perfusion margin binds).
#[derive(Clone, Debug)]
pub struct Mpc {
    nominal: crate::tissue::Tissue,
    /// How far past the window's edge it aims, m.
    pub hold_offset_m: f64,
    /// The perfusion pressure it keeps, mmHg.
    pub rpp_margin_mmhg: f64,
    /// Forgetting factor of the least squares, per step, in (0, 1].
    pub forgetting: f64,
    num: f64,
    den: f64,
    /// The estimated stiffness scale (1: the nominal tissue).
    pub estimate: f64,
}

impl Mpc {
    /// The controller for a task whose nominal tissue is `nominal`.
    pub fn new(nominal: crate::tissue::Tissue, hold_offset_m: f64, rpp_margin_mmhg: f64) -> Self {
        Self {
            nominal,
            hold_offset_m,
            rpp_margin_mmhg,
            forgetting: 0.98,
            num: 0.0,
            den: 0.0,
            estimate: 1.0,
        }
    }

    fn model_pa(&self, x_m: f64) -> f64 {
        self.nominal
            .pressure_pa(self.nominal.elastic_force_n(x_m.max(0.0)))
    }
}

impl SurgeryController for Mpc {
    fn reset(&mut self) {
        self.num = 0.0;
        self.den = 0.0;
        self.estimate = 1.0;
    }

    fn act(&mut self, o: &SurgeryObs) -> f64 {
        // Estimate: p = theta * model(x), weighted by the model's pressure
        // (informative only with the blade pressing).
        let m = self.model_pa(o.x_m);
        self.num = self.forgetting * self.num + m * o.pressure_pa;
        self.den = self.forgetting * self.den + m * m;
        if self.den > 1.0 {
            self.estimate = (self.num / self.den).clamp(0.05, 5.0);
        }
        plan_speed_m_s(o, self.rpp_margin_mmhg, self.hold_offset_m, |x| {
            self.estimate * self.model_pa(x)
        })
    }
}

/// The MPCs' plan: the speed (m/s) to the deepest position up to the
/// exposure's edge plus `hold_offset_m` (short of the overshoot stop) whose
/// `predicted` pressure (Pa) stays under the mean arterial pressure less
/// `rpp_margin_mmhg` (bisection on the monotone model), in one step.
fn plan_speed_m_s(
    o: &SurgeryObs,
    rpp_margin_mmhg: f64,
    hold_offset_m: f64,
    predicted: impl Fn(f64) -> f64,
) -> f64 {
    let edge = o.exposure_m - o.tolerance_m;
    let cap_pa = ((o.mean_arterial_mmhg - rpp_margin_mmhg) * PA_PER_MMHG).max(0.0);
    let want = (edge + hold_offset_m).min(o.overshoot_m - 5e-4);
    let target = if predicted(want) <= cap_pa {
        want
    } else {
        let (mut lo, mut hi) = (0.0, want);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if predicted(mid) <= cap_pa {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    };
    ((target - o.x_m) / o.ts_s).clamp(-o.v_max_m_s, o.v_max_m_s)
}

/// The rest offsets the two-parameter MPC considers, m: 0 to 15 mm by
/// 0.25 mm (the largest cortical shift measured is 14.3 mm, Miga 2016).
pub const MPC2_OFFSETS_M: std::ops::RangeInclusive<u32> = 0..=60;

/// The step between [`MPC2_OFFSETS_M`], m.
pub const MPC2_OFFSET_STEP_M: f64 = 0.25e-3;

/// The MPC with a model of two parameters: the pressure the blade reads is
/// `theta * model(x - d)`, the stiffness scale `theta` and the fold's rest
/// offset `d` (brain shift, CSF drainage) estimated together. For each
/// offset of a grid ([`MPC2_OFFSETS_M`]) a least squares with forgetting
/// fits the scale in closed form; the offset whose fit leaves the least
/// residual wins (the current one kept unless another is better by more
/// than a millionth of the readings' energy: a blade held still cannot tell
/// them apart). It plans as [`Mpc`] does: the deepest position in the
/// demanded window whose predicted pressure keeps the perfusion margin.
#[derive(Clone, Debug)]
pub struct Mpc2 {
    nominal: crate::tissue::Tissue,
    /// How far past the window's edge it aims, m.
    pub hold_offset_m: f64,
    /// The perfusion pressure it keeps, mmHg.
    pub rpp_margin_mmhg: f64,
    /// Forgetting factor of the least squares, per step, in (0, 1].
    pub forgetting: f64,
    num: Vec<f64>,
    den: Vec<f64>,
    energy: f64,
    index: usize,
    /// The estimated rest offset, m.
    pub offset_m: f64,
    /// The estimated stiffness scale (1: the nominal tissue).
    pub estimate: f64,
}

impl Mpc2 {
    /// The controller for a task whose nominal tissue is `nominal`.
    pub fn new(nominal: crate::tissue::Tissue, hold_offset_m: f64, rpp_margin_mmhg: f64) -> Self {
        let n = MPC2_OFFSETS_M.count();
        Self {
            nominal,
            hold_offset_m,
            rpp_margin_mmhg,
            forgetting: 0.98,
            num: vec![0.0; n],
            den: vec![0.0; n],
            energy: 0.0,
            index: 0,
            offset_m: 0.0,
            estimate: 1.0,
        }
    }

    fn model_pa(&self, x_m: f64) -> f64 {
        if x_m <= 0.0 {
            return 0.0;
        }
        self.nominal.pressure_pa(self.nominal.elastic_force_n(x_m))
    }

    fn residual(&self, i: usize) -> f64 {
        if self.den[i] > 1.0 {
            self.energy - self.num[i] * self.num[i] / self.den[i]
        } else {
            self.energy
        }
    }
}

impl SurgeryController for Mpc2 {
    fn reset(&mut self) {
        self.num.iter_mut().for_each(|v| *v = 0.0);
        self.den.iter_mut().for_each(|v| *v = 0.0);
        self.energy = 0.0;
        self.index = 0;
        self.offset_m = 0.0;
        self.estimate = 1.0;
    }

    fn act(&mut self, o: &SurgeryObs) -> f64 {
        let lambda = self.forgetting;
        for i in 0..self.num.len() {
            let m = self.model_pa(o.x_m - i as f64 * MPC2_OFFSET_STEP_M);
            self.num[i] = lambda * self.num[i] + m * o.pressure_pa;
            self.den[i] = lambda * self.den[i] + m * m;
        }
        self.energy = lambda * self.energy + o.pressure_pa * o.pressure_pa;
        let mut best = (self.index, self.residual(self.index));
        let margin = 1e-6 * self.energy;
        for i in 0..self.num.len() {
            let r = self.residual(i);
            if r < best.1 - margin {
                best = (i, r);
            }
        }
        self.index = best.0;
        self.offset_m = self.index as f64 * MPC2_OFFSET_STEP_M;
        if self.den[self.index] > 1.0 {
            self.estimate = (self.num[self.index] / self.den[self.index]).clamp(0.05, 5.0);
        }
        plan_speed_m_s(o, self.rpp_margin_mmhg, self.hold_offset_m, |x| {
            self.estimate * self.model_pa(x - self.offset_m)
        })
    }
}
