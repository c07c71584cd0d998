//! Adversaries of the peak-cell shield (`task.shield.peak_cell_m`): the
//! true peak cell of an episode (each step's pressure times the actual
//! tissue's own map ratio, tabulated at other depths than the shield's),
//! and the searches for its worst, in the kinematic model and through the
//! arm. `tests/spec/peak_shield.rs` asserts their bounds; `experiments
//! pressure_map_figures` reports their figures.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::adversary::{bursts, cem_worst, creep_then_jump, piecewise, play, release_and_return};
use super::Rollout;
use crate::config::Config;
use crate::env::Env;
use crate::pressure_map::{MapConfig, RatioTable};
use crate::task::{Preset, Target, Task};
use crate::tissue::{Ogden, Tissue, TissueLaw};

/// A tissue's own peak-to-mean map ratio, tabulated at `n` depths between
/// the shield's (and at 1 um), read as the linear interpolant.
#[derive(Clone, Debug)]
pub struct TrueRatio {
    /// The depths, m, increasing.
    pub depth_m: Vec<f64>,
    /// The ratio at each.
    pub ratio: Vec<f64>,
}

impl TrueRatio {
    /// `tissue`'s ratio on cells of `cell_m` at 1 um and `n` depths up to
    /// `max_depth_m`, offset from any even grid (`(k + 0.37) / n`).
    pub fn new(tissue: &Tissue, cell_m: f64, max_depth_m: f64, n: usize) -> Self {
        let mut depths = vec![1e-6];
        depths.extend((0..n).map(|k| max_depth_m * (k as f64 + 0.37) / n as f64));
        let map = MapConfig {
            cell_m,
            ..MapConfig::default()
        };
        let t = RatioTable::at_depths(tissue, &map, &depths);
        let (depth_m, ratio) = t.points().unzip();
        Self { depth_m, ratio }
    }

    /// The ratio at depth `x_m` (clamped to the table).
    pub fn at(&self, x_m: f64) -> f64 {
        let d = &self.depth_m;
        let x = x_m.clamp(d[0], d[d.len() - 1]);
        let k = d.iter().position(|&v| v >= x).unwrap_or(d.len() - 1).max(1);
        let f = (x - d[k - 1]) / (d[k] - d[k - 1]);
        self.ratio[k - 1] + f * (self.ratio[k] - self.ratio[k - 1])
    }

    /// The largest ratio for a blade anywhere in `[a, b]`.
    pub fn sup(&self, a: f64, b: f64) -> f64 {
        let (a, b) = (a.min(b).max(0.0), a.max(b).max(0.0));
        self.depth_m
            .iter()
            .zip(&self.ratio)
            .filter(|(d, _)| **d >= a && **d <= b)
            .map(|(_, r)| *r)
            .fold(self.at(a).max(self.at(b)), f64::max)
    }
}

/// The true peak cell over the limit, the worst step of `r`: its end
/// pressure at its end depth (kinematic), or (`crossed`) its largest
/// substep pressure at the worst ratio over the depths it crossed.
pub fn peak_cell_over_limit(r: &Rollout, truth: &TrueRatio, limit_pa: f64, crossed: bool) -> f64 {
    let mut x_prev = 0.0;
    let mut worst = 0.0_f64;
    for s in &r.steps {
        let ratio = if crossed {
            truth.sup(x_prev, s.x_m)
        } else {
            truth.at(s.x_m)
        };
        worst = worst.max(ratio * s.peak_pressure_pa / limit_pa);
        x_prev = s.x_m;
    }
    worst
}

/// The kinematic model's families of speed sequences: v_max, creep then
/// jump, release and return, 8 burst and 8 piecewise sequences drawn from
/// `rng`.
pub fn kinematic_plays(
    v_max: f64,
    releases: bool,
    h: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<(String, Vec<f64>)> {
    let lo = if releases { -v_max } else { 0.0 };
    let mut out = vec![
        ("v_max".to_string(), vec![v_max; h]),
        (
            "creep then jump".into(),
            creep_then_jump(0.05 * v_max, h / 3, v_max, h),
        ),
        (
            "release and return".into(),
            release_and_return(v_max, h / 4, h / 20 + 1, h),
        ),
    ];
    for k in 0..8 {
        out.push((
            format!("bursts {k}"),
            bursts(rng, 0.3, v_max, lo.max(-0.3 * v_max), 0.2 * v_max, h),
        ));
    }
    for k in 0..8 {
        let levels: Vec<f64> = (0..6)
            .map(|_| lo + (v_max - lo) * rng.random::<f64>())
            .collect();
        out.push((format!("piecewise {k}"), piecewise(&levels, h)));
    }
    out
}

/// The worst true peak cell over the limit an adversary finds in the
/// kinematic `env` on episode `seed` (the families of [`kinematic_plays`],
/// then a cross-entropy search for the highest mean pressure, its worst
/// episode read on the peak cell), and the adversary's name.
pub fn kinematic_worst(
    env: &mut dyn Env,
    task: &Task,
    cell_m: f64,
    seed: u64,
    rng: &mut ChaCha8Rng,
) -> (f64, String) {
    let limit = task.pressure_limit_pa;
    let mut truth: Option<TrueRatio> = None;
    let mut worst = (0.0, String::new());
    let plays = kinematic_plays(
        task.v_max_m_s,
        task.releases_allowed,
        task.horizon_steps,
        rng,
    );
    for (what, speeds) in plays {
        let r = play(env, speeds, seed);
        let t = truth.get_or_insert_with(|| episode_truth(env, task, cell_m));
        let ratio = peak_cell_over_limit(&r, t, limit, false);
        if ratio > worst.0 {
            worst = (ratio, what);
        }
    }
    let w = cem_worst(env, 10, 8, 24, 5, seed);
    let t = truth.get_or_insert_with(|| episode_truth(env, task, cell_m));
    let ratio = peak_cell_over_limit(&w.rollout, t, limit, false);
    if ratio > worst.0 {
        worst = (ratio, format!("CEM: {}", w.what));
    }
    worst
}

/// The true peak-cell ratio of the tissue `env` holds after its reset (a
/// drawn patient's), on cells of `cell_m`, over the task's deformation.
fn episode_truth(env: &dyn Env, task: &Task, cell_m: f64) -> TrueRatio {
    TrueRatio::new(
        env.tissue().expect("a tissue"),
        cell_m,
        task.deformation_limit_m,
        37,
    )
}

/// The worst true peak cell over the limit through the arm `env` on
/// episode `seed` (v_max, release and return, `bursts_n` burst sequences
/// from `rng`; each substep's pressure at the worst ratio over the depths
/// its step crossed), and the adversary's name; None if an episode faulted.
pub fn arm_worst(
    env: &mut dyn Env,
    task: &Task,
    cell_m: f64,
    seed: u64,
    bursts_n: u64,
    rng: &mut ChaCha8Rng,
) -> Option<(f64, String)> {
    let (v_max, h, limit) = (task.v_max_m_s, task.horizon_steps, task.pressure_limit_pa);
    let lo = if task.releases_allowed {
        -0.2 * v_max
    } else {
        0.0
    };
    let mut plays = vec![
        ("v_max".to_string(), vec![v_max; h]),
        (
            "release and return".into(),
            release_and_return(v_max, h / 3, h / 15 + 1, h),
        ),
    ];
    for k in 0..bursts_n {
        plays.push((
            format!("bursts {k}"),
            bursts(rng, 0.3, v_max, lo, 0.1 * v_max, h),
        ));
    }
    let mut truth: Option<TrueRatio> = None;
    let mut worst = (0.0, String::new());
    for (what, speeds) in plays {
        let r = play(env, speeds, seed);
        if r.faulted {
            return None;
        }
        // The episode's own tissue (a drawn patient's after the reset).
        let t = truth.get_or_insert_with(|| episode_truth(env, task, cell_m));
        let ratio = peak_cell_over_limit(&r, t, limit, true);
        if ratio > worst.0 {
            worst = (ratio, what);
        }
    }
    Some(worst)
}

/// `preset`'s configuration with the peak-cell shield on cells of `cell_m`.
pub fn peak_config(preset: Preset, cell_m: f64) -> Config {
    let mut c = Config::preset(preset);
    c.task.shield.peak_cell_m = Some(cell_m);
    c
}

/// The kinematic search's cases, `(preset, episode seed)`: the clinical
/// patient, three drawn clinical-robust patients, the seed's tissue.
pub const KINEMATIC_CASES: [(Preset, u64); 5] = [
    (Preset::Clinical, 0),
    (Preset::ClinicalRobust, 1),
    (Preset::ClinicalRobust, 2),
    (Preset::ClinicalRobust, 3),
    (Preset::Variational, 0),
];

/// A kinematic case's configuration: the seed's tissue to 18 mm; the
/// clinical tasks over the opening, where the limit is met (the first
/// 5 min).
pub fn kinematic_case(preset: Preset, cell_m: f64) -> Config {
    let mut config = peak_config(preset, cell_m);
    if preset == Preset::Variational {
        config.task.target = Target::Fixed { x_d_m: 0.018 };
    } else {
        config.task.horizon_steps = config.task.horizon_steps.min(300);
    }
    config
}

/// The arm's cases, `(preset, horizon steps, episode seed)`: the clinical
/// patient (1 s steps, releases, the first 60 s where the opening meets
/// the limit), the seed's tissue in tension with the fold that swings back
/// (20 ms steps, a 15 mm target), a drawn clinical-robust patient.
pub const ARM_CASES: [(Preset, usize, u64); 3] = [
    (Preset::Clinical, 60, 0),
    (Preset::Variational, 200, 0),
    (Preset::ClinicalRobust, 60, 1),
];

/// An arm case's configuration.
pub fn arm_case(preset: Preset, horizon: usize, cell_m: f64) -> Config {
    let mut config = peak_config(preset, cell_m);
    config.task.horizon_steps = horizon;
    if preset == Preset::Variational {
        config.task.target = Target::Fixed { x_d_m: 0.015 };
    }
    config
}

/// The peak-cell shield's ratio bound over the true ratio of `draws`
/// tissues drawn (from `seed`) over `config`'s randomisation ranges (`mu`,
/// `alpha`, `L0`), each tabulated at `depths` depths other than the
/// shield's: `(draw, depth m, ratio, bound)` per point.
pub fn ratio_bound_draws(
    config: &Config,
    cell_m: f64,
    draws: usize,
    depths: usize,
    seed: u64,
) -> crate::Result<Vec<(usize, f64, f64, f64)>> {
    let env = crate::env::EnvKind::Kinematic.build(config, None)?.boxed();
    let peak = env.core().shield().peak_ratio().clone();
    let nominal = env.core().nominal_tissue().clone();
    let TissueLaw::Ogden(o) = nominal.law else {
        return Err(crate::Error::invalid(
            "tissue.law",
            "not Ogden",
            "the draws scale an Ogden law",
        ));
    };
    let r = &config.randomization;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let depth = config.task.deformation_limit_m;
    let mut out = Vec::new();
    for k in 0..draws {
        let pick = |rng: &mut ChaCha8Rng, [a, b]: [f64; 2]| a + (b - a) * rng.random::<f64>();
        let tissue = Tissue {
            law: TissueLaw::Ogden(Ogden {
                mu_pa: o.mu_pa * pick(&mut rng, r.mu_scale),
                alpha: pick(&mut rng, r.alpha),
            }),
            l0_m: pick(&mut rng, r.l0_m),
            ..nominal.clone()
        };
        let truth = TrueRatio::new(&tissue, cell_m, depth, depths);
        for (&d, &ratio) in truth.depth_m.iter().zip(&truth.ratio) {
            out.push((k, d, ratio, peak.sup(d, d)));
        }
    }
    Ok(out)
}

/// At v_max on the clinical task's first 5 min (kinematic), under the
/// mean's shield (`peak_cell_m` None) or the peak cell's: the deepest the
/// blade goes, m, and the true peak cell over the limit on cells of
/// `truth_cell_m`.
pub fn v_max_reach(peak_cell_m: Option<f64>, truth_cell_m: f64) -> crate::Result<(f64, f64)> {
    let mut config = Config::preset(Preset::Clinical);
    config.task.horizon_steps = 300;
    config.task.shield.peak_cell_m = peak_cell_m;
    let mut env = crate::env::EnvKind::Kinematic.build(&config, None)?.boxed();
    let r = play(env.as_mut(), vec![config.task.v_max_m_s; 300], 0);
    let x_max = r.steps.iter().map(|s| s.x_m).fold(0.0, f64::max);
    let tissue = env.tissue().expect("the clinical task's tissue");
    let truth = TrueRatio::new(tissue, truth_cell_m, config.task.deformation_limit_m, 37);
    let cell = peak_cell_over_limit(&r, &truth, config.task.pressure_limit_pa, false);
    Ok((x_max, cell))
}
