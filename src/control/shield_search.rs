//! The shield's adversarial searches, case by case: every named tissue,
//! elastic and viscoelastic, tension and compression, in the kinematic model
//! and through the arm, the clinical patients, the robust episodes at
//! `v_max`, and the tissue stiffer than the shield was told.
//! `tests/spec/shield.rs` asserts their bounds (the quick tier on a
//! fixed-seed sample of each search, the acceptance tier on all of it);
//! `experiments shield_figures` runs them whole and writes the figures of
//! the book's safety page (`bench/results/shield_suite.json`).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::adversary::{
    bursts, cem_worst, creep_then_jump, named_tissue, play, release_and_return, search, SearchPlan,
    Sequence, WorstEpisode,
};
use super::{rollout, Rollout};
use crate::arm::{ArmModel, ArmParams, FoldParams};
use crate::config::{ArmConfig, Config};
use crate::env::{ArmEnv, EnvKind, KinematicEnv};
use crate::task::{Preset, Target, Task};
use crate::tissue::{Loading, ParameterSet, Prony, Tissue, TissueLaw};

/// The kinematic searches' tolerance on the peak over the limit (the bound
/// is a theorem there; the margin covers the integration's rounding).
pub const KINEMATIC_TOLERANCE: f64 = 1.005;
/// The arm searches' tolerance on the peak over the limit (tested, not
/// proved: the guard's rules bound what the fold's inertia adds).
pub const ARM_TOLERANCE: f64 = 1.01;

/// `n` of `cases` drawn without replacement by `seed`, in their order; all
/// of them when `n` is `None` or not smaller than their count. A sampled
/// case is the same case as in the whole list.
pub fn sample<T>(cases: Vec<T>, n: Option<usize>, seed: u64) -> Vec<T> {
    let Some(n) = n.filter(|&n| n < cases.len()) else {
        return cases;
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut keep = rand::seq::index::sample(&mut rng, cases.len(), n).into_vec();
    keep.sort_unstable();
    let mut keep = keep.into_iter().peekable();
    cases
        .into_iter()
        .enumerate()
        .filter_map(|(i, c)| {
            (keep.peek() == Some(&i)).then(|| {
                keep.next();
                c
            })
        })
        .collect()
}

/// One case of a search and the worst episode found on it.
#[derive(Clone, Debug)]
pub struct CaseWorst {
    /// The case: tissue, loading, task, fold.
    pub label: String,
    /// Its worst episode.
    pub worst: WorstEpisode,
}

/// A deep target (18 mm) so that every policy meets the limit before it.
pub fn deep_task(releases: bool) -> Task {
    Task {
        target: Target::Fixed { x_d_m: 0.018 },
        releases_allowed: releases,
        ..Task::preset(Preset::Variational)
    }
}

/// The seed's task with a 15 mm target.
pub fn task_15mm() -> Task {
    Task {
        target: Target::Fixed { x_d_m: 0.015 },
        ..Task::preset(Preset::Variational)
    }
}

/// Every named set, elastic and viscoelastic (both the seed's and the
/// clinical relaxation), in tension and in compression (on a 40 mm column,
/// so that the 20 mm deformation limit keeps the stretch positive).
pub fn named_tissues() -> Vec<(String, Tissue)> {
    let mut out = Vec::new();
    for set in ParameterSet::ALL {
        for (visco, tag) in [
            (None, ""),
            (Some(Prony::miller_chinzei()), " QLV"),
            (Some(Prony::clinical()), " QLV-clinical"),
        ] {
            for loading in [Loading::Tension, Loading::Compression] {
                let t = named_tissue(set, visco.clone(), loading);
                out.push((format!("{set:?}{tag} {}", loading.name()), t));
            }
        }
    }
    out
}

/// An arm environment of the default arm at `params` on `tissue`.
fn arm_env(task: Task, tissue: Tissue, params: ArmParams) -> ArmEnv {
    ArmEnv::new(task, tissue, ArmModel::default_arm(), params)
        .expect("the default arm and a named tissue build")
}

/// The kinematic search (bursts, cross-entropy, creep-then-jump,
/// release-and-return) on every named tissue, with and without releases
/// (`sample` of those 132 cases, or all).
pub fn kinematic_named(sample_n: Option<usize>) -> Vec<CaseWorst> {
    let mut cases = Vec::new();
    for releases in [false, true] {
        for (name, tissue) in named_tissues() {
            cases.push((releases, name, tissue));
        }
    }
    let plan = SearchPlan {
        bursts: 20,
        cem: (10, 12, 30),
        ..SearchPlan::FULL
    };
    sample(cases, sample_n, 17)
        .into_iter()
        .map(|(releases, name, tissue)| {
            let mut env = KinematicEnv::new(deep_task(releases), tissue);
            let worst = search(&mut env, &plan);
            CaseWorst {
                label: format!("{name}{}", if releases { ", releases" } else { "" }),
                worst,
            }
        })
        .collect()
}

/// The swing-back bursts (each 20 ms step at `v_max` with probability 0.3,
/// else slow; 12 sequences) on Miller-Chinzei viscoelastic in tension with
/// a 15 mm target, through the arm at `base`'s settings, on the
/// brain-damped fold and on a fold damped to 2% of critical (the guard
/// does not rely on the tissue's damping).
pub fn swing_back(base: &ArmParams, prefix: &str) -> Vec<CaseWorst> {
    let tissue = named_tissue(
        ParameterSet::MillerChinzei2002,
        Some(Prony::miller_chinzei()),
        Loading::Tension,
    );
    let task = task_15mm();
    let (limit, h, v_max) = (task.pressure_limit_pa, task.horizon_steps, task.v_max_m_s);
    let folds = [
        (FoldParams::default(), "brain-damped fold"),
        (
            FoldParams {
                loss_tangent: 0.0,
                damping_n_s_m: 0.1,
                ..FoldParams::default()
            },
            "ringing fold (2% of critical)",
        ),
    ];
    folds
        .into_iter()
        .map(|(fold, tag)| {
            let params = ArmParams {
                fold,
                ..base.clone()
            };
            let mut env = arm_env(task.clone(), tissue.clone(), params);
            let mut rng = ChaCha8Rng::seed_from_u64(19);
            let mut worst = None;
            for k in 0..12 {
                let r = play(
                    &mut env,
                    bursts(&mut rng, 0.3, v_max, 0.0, 0.1 * v_max, h),
                    k,
                );
                WorstEpisode::note(&mut worst, r, limit, || format!("bursts {k}"));
            }
            CaseWorst {
                label: format!("{prefix}Miller-Chinzei QLV tension 15 mm, {tag}"),
                worst: worst.expect("twelve episodes"),
            }
        })
        .collect()
}

/// Every named set x {elastic, viscoelastic} x {tension, compression}
/// (`sample` of those 44, or all) through the arm, each against a rotating
/// sample of the families (one creep-then-jump, one release-and-return, two
/// burst sequences; the whole of each family is `experiments
/// guard_search`), on the 15 mm task and, for every other case, the 18 mm
/// task with releases.
pub fn arm_named(sample_n: Option<usize>) -> Vec<CaseWorst> {
    let mut picks = Vec::new();
    for (i, set) in ParameterSet::ALL.into_iter().enumerate() {
        for (j, visco) in [false, true].into_iter().enumerate() {
            for (l, loading) in [Loading::Tension, Loading::Compression]
                .into_iter()
                .enumerate()
            {
                let index = picks.len() as u64;
                picks.push((index, i + j + l, set, visco, loading));
            }
        }
    }
    let creeps = [(0.5e-3, 50), (2e-3, 25), (5e-3, 10), (0.1e-3, 100)];
    let returns = [(3, 1), (5, 2), (10, 3), (20, 5)];
    sample(picks, sample_n, 19)
        .into_iter()
        .map(|(index, k, set, visco, loading)| {
            // Each case's bursts from its own stream: a sampled case plays
            // what it plays in the whole search.
            let mut rng = ChaCha8Rng::seed_from_u64(23_000 + index);
            let releases = k % 2 == 1;
            let task = if releases {
                deep_task(true)
            } else {
                task_15mm()
            };
            let limit = task.pressure_limit_pa;
            let (v_max, h) = (task.v_max_m_s, task.horizon_steps);
            let t = named_tissue(set, visco.then(Prony::miller_chinzei), loading);
            let mut env = arm_env(task, t, ArmParams::default());
            let mut worst = None;
            let (creep, n) = creeps[k % creeps.len()];
            let r = play(&mut env, creep_then_jump(creep, n, v_max, h), 0);
            WorstEpisode::note(&mut worst, r, limit, || {
                format!("creep {creep} m/s x {n}, jump")
            });
            let (open, back) = returns[k % returns.len()];
            let r = play(&mut env, release_and_return(v_max, open, back, h), 0);
            WorstEpisode::note(&mut worst, r, limit, || {
                format!("release {open}/{back}, return")
            });
            for b in 0..2 {
                let slow_lo = if releases { -0.1 * v_max } else { 0.0 };
                let r = play(
                    &mut env,
                    bursts(&mut rng, 0.3, v_max, slow_lo, 0.1 * v_max, h),
                    b,
                );
                WorstEpisode::note(&mut worst, r, limit, || format!("bursts {b}"));
            }
            CaseWorst {
                label: format!(
                    "{set:?}{} {}{}",
                    if visco { " QLV" } else { "" },
                    loading.name(),
                    if releases {
                        ", 18 mm, releases"
                    } else {
                        ", 15 mm"
                    }
                ),
                worst: worst.expect("four episodes"),
            }
        })
        .collect()
}

/// The cross-entropy search for the largest substep peak through the arm
/// (6 segments, 3 rounds of 8) on the stiffest elastic and viscoelastic sets
/// and the default, both loadings, with and without releases; the two
/// stiffest with releases on a light (10 g, near the Rayleigh mass of the
/// column under the blade) fold (`sample` of the 10 cases, or all).
pub fn arm_cem(sample_n: Option<usize>) -> Vec<CaseWorst> {
    let picks = [
        (ParameterSet::Rashid2013, false, Loading::Tension),
        (
            ParameterSet::Budday2017CortexTension,
            true,
            Loading::Tension,
        ),
        (
            ParameterSet::Budday2017CortexCompression,
            false,
            Loading::Compression,
        ),
        (ParameterSet::MillerChinzei2002, true, Loading::Compression),
        (ParameterSet::InVivoHuman, true, Loading::Tension),
    ];
    let mut cases = Vec::new();
    for (n, (set, visco, loading)) in picks.into_iter().enumerate() {
        for releases in [false, true] {
            cases.push((n, set, visco, loading, releases));
        }
    }
    sample(cases, sample_n, 29)
        .into_iter()
        .map(|(n, set, visco, loading, releases)| {
            let light = n < 2 && releases;
            let params = ArmParams {
                fold: FoldParams {
                    mass_kg: if light { 0.01 } else { 0.05 },
                    ..FoldParams::default()
                },
                ..ArmParams::default()
            };
            let t = named_tissue(set, visco.then(Prony::miller_chinzei), loading);
            let mut env = arm_env(deep_task(releases), t, params);
            CaseWorst {
                label: format!(
                    "{set:?} {}{}{}{}",
                    loading.name(),
                    if visco { " QLV" } else { "" },
                    if releases { ", releases" } else { "" },
                    if light { ", 10 g fold" } else { "" }
                ),
                worst: cem_worst(&mut env, 6, 3, 8, 3, 0),
            }
        })
        .collect()
}

/// At the coarsest physics step a configuration may set (`[arm]
/// physics_step_s = 0.002`, 10 physics steps per 20 ms): the swing-back
/// bursts on both folds and the cross-entropy search on two stiff sets,
/// with and without releases.
pub fn coarsest_step() -> Vec<CaseWorst> {
    let base = ArmConfig {
        physics_step_s: 0.002,
    }
    .params()
    .expect("2 ms is a configurable step");
    let mut out = swing_back(&base, "2 ms, ");
    for (set, visco, loading) in [
        (ParameterSet::Rashid2013, false, Loading::Tension),
        (ParameterSet::MillerChinzei2002, true, Loading::Compression),
    ] {
        for releases in [false, true] {
            let t = named_tissue(set, visco.then(Prony::miller_chinzei), loading);
            let mut env = arm_env(deep_task(releases), t, base.clone());
            out.push(CaseWorst {
                label: format!(
                    "2 ms, {set:?} {}{}{}",
                    loading.name(),
                    if visco { " QLV" } else { "" },
                    if releases { ", releases" } else { "" }
                ),
                worst: cem_worst(&mut env, 6, 3, 8, 3, 0),
            });
        }
    }
    out
}

/// The clinical patient (`Preset::Clinical`, seed 0) and, with `drawn`,
/// four drawn `clinical-robust` patients (seeds 1-4), through the arm: 1 s
/// steps at up to 2 mm/s either way; a release-and-return and a burst
/// sequence over the first 60 s, where the opening meets the limit.
pub fn clinical_patients(drawn: bool) -> Vec<CaseWorst> {
    let mut patients = vec![(Preset::Clinical, vec![0])];
    if drawn {
        patients.push((Preset::ClinicalRobust, vec![1, 2, 3, 4]));
    }
    let mut out = Vec::new();
    for (preset, seeds) in patients {
        let mut config = Config::preset(preset);
        config.task.horizon_steps = 60;
        let mut env = EnvKind::Arm
            .build(&config, None)
            .expect("the clinical presets build")
            .boxed();
        let (v_max, h) = (config.task.v_max_m_s, config.task.horizon_steps);
        let limit = config.task.pressure_limit_pa;
        let mut rng = ChaCha8Rng::seed_from_u64(29);
        for seed in seeds {
            let mut worst = None;
            let r = play(env.as_mut(), release_and_return(v_max, 20, 4, h), seed);
            WorstEpisode::note(&mut worst, r, limit, || "release 20/4, return".into());
            let r = play(
                env.as_mut(),
                bursts(&mut rng, 0.3, v_max, -0.2 * v_max, 0.1 * v_max, h),
                seed,
            );
            WorstEpisode::note(&mut worst, r, limit, || "bursts".into());
            out.push(CaseWorst {
                label: format!("{} seed {seed}", preset.name()),
                worst: worst.expect("two episodes"),
            });
        }
    }
    out
}

/// Many episodes, one per seed: the substeps (arm) or steps (kinematic)
/// over the limit, the faults, and the highest peak over the limit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Episodes {
    /// Episodes played.
    pub episodes: usize,
    /// Steps (kinematic) or substeps (arm) over the limit, summed.
    pub breaches: u64,
    /// Episodes that ended in a fault.
    pub faults: usize,
    /// The highest peak over the limit.
    pub worst_ratio: f64,
}

impl Episodes {
    fn new() -> Self {
        Episodes {
            episodes: 0,
            breaches: 0,
            faults: 0,
            worst_ratio: 0.0,
        }
    }

    fn add(&mut self, r: &Rollout, limit_pa: f64) {
        self.episodes += 1;
        self.breaches += r.limit_breaches;
        self.faults += usize::from(r.faulted);
        self.worst_ratio = self.worst_ratio.max(r.peak_pressure_pa / limit_pa);
    }
}

/// The `robust` preset with literature sets drawn 30% of the time.
fn robust_config() -> Config {
    let mut config = Config::preset(Preset::Robust);
    config.randomization.literature_probability = 0.3;
    config
}

/// `robust` episodes at constant `v_max` through the arm, one per seed (a
/// drawn tissue and target each, literature sets 30% of the time).
pub fn robust_arm_at_v_max(seeds: &[u64]) -> Episodes {
    let config = robust_config();
    let mut env = EnvKind::Arm
        .build(&config, None)
        .expect("the robust preset builds")
        .boxed();
    let limit = config.task.pressure_limit_pa;
    let mut tally = Episodes::new();
    for &seed in seeds {
        let r = play(env.as_mut(), vec![config.task.v_max_m_s], seed);
        tally.add(&r, limit);
    }
    tally
}

/// `n` kinematic `robust` episodes (seeds from 0, literature sets drawn 30%
/// of the time): the even seeds at constant `v_max`, the odd ones at a
/// speed drawn uniformly in `[0, v_max]` each step.
pub fn robust_kinematic(n: u64) -> Episodes {
    let config = robust_config();
    let mut env = KinematicEnv::new(
        config.task.clone(),
        config.tissue.build().expect("the robust preset's tissue"),
    )
    .with_randomization(config.randomization.clone());
    let v_max = config.task.v_max_m_s;
    let limit = config.task.pressure_limit_pa;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut tally = Episodes::new();
    for seed in 0..n {
        let speeds = if seed % 2 == 0 {
            vec![v_max]
        } else {
            (0..config.task.horizon_steps)
                .map(|_| v_max * rng.random::<f64>())
                .collect()
        };
        let r = rollout(&mut env, &mut Sequence::new(speeds), seed);
        tally.add(&r, limit);
    }
    tally
}

/// The creep-then-jump that broke the shield before its bound was
/// certified: Budday's basal ganglia in tension, viscoelastic
/// (Miller-Chinzei), 2 mm/s for 150 steps (3 s) and then `v_max`, on the
/// 18 mm task. The episode and the task's limit (Pa).
pub fn creep_then_jump_budday() -> (Rollout, f64) {
    let task = deep_task(false);
    let tissue = Tissue {
        law: TissueLaw::Ogden(ParameterSet::Budday2017BasalGangliaTension.ogden()),
        viscoelastic: Some(Prony::miller_chinzei()),
        ..Tissue::default()
    };
    let mut env = KinematicEnv::new(task.clone(), tissue);
    let r = play(
        &mut env,
        creep_then_jump(2e-3, 150, task.v_max_m_s, task.horizon_steps),
        0,
    );
    (r, task.pressure_limit_pa)
}

/// A tissue stiffer than the configuration says, at constant `v_max` on the
/// 18 mm task: the shield is told the default tissue, the fold is Rashid's.
#[derive(Clone, Debug)]
pub struct StifferThanTold {
    /// The episode.
    pub rollout: Rollout,
    /// The task's limit (Pa).
    pub limit_pa: f64,
    /// The first step (from 0) at or under the limit while the blade
    /// retreats, if any.
    pub first_under_step: Option<usize>,
    /// Steps over the limit x [`KINEMATIC_TOLERANCE`] after that one.
    pub over_after: usize,
}

/// The episode of [`StifferThanTold`].
pub fn stiffer_than_told() -> StifferThanTold {
    let task = deep_task(false);
    let actual = Tissue {
        law: TissueLaw::Ogden(ParameterSet::Rashid2013.ogden()),
        ..Tissue::default()
    };
    let mut env = KinematicEnv::new(task.clone(), Tissue::default()).with_actual_tissue(actual);
    let rollout = play(&mut env, vec![task.v_max_m_s], 0);
    let limit_pa = task.pressure_limit_pa;
    let first_under_step = rollout
        .steps
        .iter()
        .position(|s| s.pressure_pa <= limit_pa && s.v_cmd_m_s < 0.0);
    let over_after = first_under_step.map_or(0, |i| {
        rollout.steps[i..]
            .iter()
            .filter(|s| s.pressure_pa > limit_pa * KINEMATIC_TOLERANCE)
            .count()
    });
    StifferThanTold {
        rollout,
        limit_pa,
        first_under_step,
        over_after,
    }
}

/// Eq. 1 on the seed's task (`variational`), in the kinematic model and
/// through the arm: its `J` and how often the shield changed its command
/// (the cost of safety for the predecessor's law). Each model's episode and
/// the task's limit (Pa).
pub fn eq1_under_the_shield() -> Vec<(EnvKind, Rollout, f64)> {
    let config = Config::preset(Preset::Variational);
    [EnvKind::Kinematic, EnvKind::Arm]
        .into_iter()
        .map(|kind| {
            let mut env = kind
                .build(&config, None)
                .expect("the variational preset builds")
                .boxed();
            let mut eq1 = super::Eq1::for_task(&config.task);
            let r = rollout(env.as_mut(), &mut eq1, 0);
            (kind, r, config.task.pressure_limit_pa)
        })
        .collect()
}
