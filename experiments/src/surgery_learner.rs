//! The learner on the surgery benchmark (issue 22): the seed's DDPG and its
//! refinements (a longer discount, a memory window, TD3), each trained over
//! patients (every episode a new draw) from several seeds, and scored on
//! held-out patients (seeds 1,000,000 on, disjoint from training's random
//! draws and its evaluation patients 0-3) beside the yardsticks of
//! `surgery_need`: the best constant action, the population rule, the MPC
//! estimator and, on a sample, the patient-tuned rule and the oracle. The
//! policy as initialised is scored too. Every figure is printed.
//!
//! `cargo run --release -p experiments -- surgery_learner [--deep] [--seeds N]
//! [--episodes N] [--test N] [--sample N] [--train N] [--variants a,b]
//! [--reuse] [--score-last] [--custom 'NAME|TOML'] [--residual-mm R]`
//! (`--reuse`: read the yardsticks an earlier run with the same settings
//! kept in `runs/`, instead of tuning them again: about 12 min;
//! `--score-last`: score the agent at the end of training beside the kept
//! one; `--custom`: the preset's `[train]` patched, a name starting
//! `residual-pop` or `residual` learning a correction of the population rule
//! or the MPC of up to `R` mm). Two runs at a time, over the two cores.

use std::sync::Mutex;
use std::time::Instant;

use neuroretract::agent::{Ddpg, HistoryConfig, Policy};
use neuroretract::env::Env;
use neuroretract::stats::mean;
use neuroretract::surgery::residual::Residual;
use neuroretract::surgery::rules::{
    tune, tune_hold, tune_mpc, ConstantPosition, Mpc, ReactiveRule, RuleParams, Search,
    POPULATION_SEARCH,
};
use neuroretract::surgery::{
    kinematic_env, oracle, par_map, percentile, run, run_env_controller, SurgeryController,
    SurgeryOutcome, SurgerySpec,
};
use neuroretract::task::Preset;
use neuroretract::train::{train, PerfusionPenalty, Quiet, TrainConfig};

/// A learner variant: its name and its change to the `surgery` preset.
struct Variant {
    name: &'static str,
    what: &'static str,
    apply: fn(&mut TrainConfig),
    /// Learn a correction of a yardstick's target of at most this, m.
    residual: Option<(Base, f64)>,
}

/// The yardstick a residual learner corrects.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Base {
    /// The MPC estimator, tuned on the training patients.
    Mpc,
    /// The population rule, tuned on the training patients.
    Population,
}

/// Four minutes of memory: 8 samples, 30 s apart.
const WINDOW: HistoryConfig = HistoryConfig {
    steps: 8,
    stride: 30,
};

/// The perfusion penalty: every second of perfusion under the criterion's
/// threshold costs the learner a second of working time.
const PERFUSION: PerfusionPenalty = PerfusionPenalty {
    weight_s_per_s: 1.0,
    grace_s: 0.0,
};

/// The variants' building blocks.
fn window(c: &mut TrainConfig) {
    c.agent.history = WINDOW;
}
fn g999(c: &mut TrainConfig) {
    c.agent.gamma = 0.999;
}
fn td3(c: &mut TrainConfig) {
    c.agent = c.agent.clone().td3();
}
fn perf(c: &mut TrainConfig) {
    c.perfusion_penalty = PERFUSION;
}
fn n30(c: &mut TrainConfig) {
    c.n_step = 30;
}
/// The actor starts at the middle of its range: a residual at its base.
fn zero_start(c: &mut TrainConfig) {
    c.agent.init_output_scale = 0.0;
}
/// A residual started at its base, scored first, its critic alone for
/// 50,000 steps, the kept agent chosen on 16 patients by mean `J`.
fn burn_in(c: &mut TrainConfig) {
    zero_start(c);
    c.agent.critic_burn_in_steps = 50_000;
    c.eval_initial = true;
    c.eval_seeds = 16;
    c.eval_ratio_of_means = true;
}

fn variants() -> Vec<Variant> {
    vec![
        Variant {
            name: "ddpg",
            what: "the surgery preset: memoryless, gamma 0.99",
            apply: |_| {},
            residual: None,
        },
        Variant {
            name: "ddpg-g999",
            what: "gamma 0.999 (a 1000 s horizon, past the 6-8 min criterion)",
            apply: |c| c.agent.gamma = 0.999,
            residual: None,
        },
        Variant {
            name: "ddpg-window",
            what: "a window of 8 past samples 30 s apart (4 min), gamma 0.99",
            apply: |c| c.agent.history = WINDOW,
            residual: None,
        },
        Variant {
            name: "ddpg-window-g999",
            what: "the window and gamma 0.999",
            apply: |c| { window(c); g999(c); },
            residual: None,
        },
        Variant {
            name: "td3-window-g999",
            what: "the window, gamma 0.999 and TD3 (twin critics, delay 2, target smoothing)",
            apply: |c| { window(c); g999(c); td3(c); },
            residual: None,
        },
        Variant {
            name: "ddpg-g999-perf",
            what: "gamma 0.999 and a penalty of 1 s per s of perfusion under the criterion's threshold",
            apply: |c| { g999(c); perf(c); },
            residual: None,
        },
        Variant {
            name: "ddpg-g999-perf10",
            what: "gamma 0.999 and a penalty of 10 s per s of perfusion under the threshold",
            apply: |c| {
                g999(c);
                c.perfusion_penalty = PerfusionPenalty {
                    weight_s_per_s: 10.0,
                    ..PERFUSION
                };
            },
            residual: None,
        },
        Variant {
            name: "ddpg-window-g999-perf",
            what: "the window, gamma 0.999 and the perfusion penalty",
            apply: |c| { window(c); g999(c); perf(c); },
            residual: None,
        },
        Variant {
            name: "td3-window-g999-perf",
            what: "the window, gamma 0.999, TD3 and the perfusion penalty",
            apply: |c| { window(c); g999(c); td3(c); perf(c); },
            residual: None,
        },
        Variant {
            name: "ddpg-g999-perf-n30",
            what: "gamma 0.999, the perfusion penalty and 30-step returns",
            apply: |c| { g999(c); perf(c); n30(c); },
            residual: None,
        },
        Variant {
            name: "ddpg-window-g999-n30",
            what: "the window, gamma 0.999 and 30-step returns",
            apply: |c| { window(c); g999(c); n30(c); },
            residual: None,
        },
        Variant {
            name: "ddpg-window-g999-perf-n30",
            what: "the window, gamma 0.999, the perfusion penalty and 30-step returns",
            apply: |c| { window(c); g999(c); perf(c); n30(c); },
            residual: None,
        },
        Variant {
            name: "td3-window-g999-perf-n30",
            what: "the window, gamma 0.999, TD3, the perfusion penalty and 30-step returns",
            apply: |c| { window(c); g999(c); td3(c); perf(c); n30(c); },
            residual: None,
        },
        Variant {
            name: "residual-mpc",
            what: "a correction of the MPC's target of up to 2 mm (residual learning), gamma 0.999, 30-step returns",
            apply: |c| { g999(c); n30(c); },
            residual: Some((Base::Mpc, 2e-3)),
        },
        Variant {
            name: "residual-mpc-zero",
            what: "the residual on the MPC, its actor started at the MPC (output layer zeroed), gamma 0.999, 30-step returns",
            apply: |c| { g999(c); n30(c); zero_start(c); },
            residual: Some((Base::Mpc, 2e-3)),
        },
        Variant {
            name: "residual-mpc-zero-1mm",
            what: "as residual-mpc-zero, the correction up to 1 mm",
            apply: |c| { g999(c); n30(c); zero_start(c); },
            residual: Some((Base::Mpc, 1e-3)),
        },
        Variant {
            name: "residual-mpc-zero-window",
            what: "as residual-mpc-zero, with the window",
            apply: |c| { window(c); g999(c); n30(c); zero_start(c); },
            residual: Some((Base::Mpc, 2e-3)),
        },
        Variant {
            name: "residual-mpc-burn",
            what: "the residual on the MPC started at the MPC, scored before training, the critic alone for the first 50,000 steps, the kept agent chosen on 16 patients by their mean J, gamma 0.999, 30-step returns",
            apply: |c| { g999(c); n30(c); burn_in(c); },
            residual: Some((Base::Mpc, 2e-3)),
        },
        Variant {
            name: "residual-mpc-burn-window",
            what: "as residual-mpc-burn, with the window",
            apply: |c| { window(c); g999(c); n30(c); burn_in(c); },
            residual: Some((Base::Mpc, 2e-3)),
        },
        Variant {
            name: "residual-mpc-window",
            what: "the residual on the MPC with the window, gamma 0.999, 30-step returns",
            apply: |c| { window(c); g999(c); n30(c); },
            residual: Some((Base::Mpc, 2e-3)),
        },
        Variant {
            name: "residual-pop-burn",
            what: "as residual-mpc-burn, on the population rule: the learner must read the patient to improve on a rule tuned over all of them",
            apply: |c| { g999(c); n30(c); burn_in(c); },
            residual: Some((Base::Population, 2e-3)),
        },
        Variant {
            name: "residual-pop-burn-window",
            what: "as residual-pop-burn, with the window (memory of the patient's answers)",
            apply: |c| { window(c); g999(c); n30(c); burn_in(c); },
            residual: Some((Base::Population, 2e-3)),
        },
        Variant {
            name: "residual-pop-burn-window-perf",
            what: "as residual-pop-burn-window, with the perfusion penalty",
            apply: |c| { window(c); g999(c); n30(c); burn_in(c); perf(c); },
            residual: Some((Base::Population, 2e-3)),
        },
        Variant {
            name: "ddpg-eval16",
            what: "the preset, its kept agent chosen on 16 evaluation patients instead of 4",
            apply: |c| c.eval_seeds = 16,
            residual: None,
        },
        Variant {
            name: "td3-window-g999-eval16",
            what: "the window, gamma 0.999, TD3, and 16 evaluation patients",
            apply: |c| {
                window(c);
                g999(c);
                td3(c);
                c.eval_seeds = 16;
            },
            residual: None,
        },
    ]
}

/// A variant to run: a named one or a `--custom` patch.
struct Chosen {
    name: String,
    what: String,
    cfg: TrainConfig,
    /// Learn a correction of a yardstick's target of at most this, m.
    residual: Option<(Base, f64)>,
}

/// `--custom 'NAME|TOML'` (repeatable): the surgery preset's training
/// settings patched by a `[train]` table, e.g.
/// `--custom 'n10|n_step = 10'`.
fn customs() -> anyhow::Result<Vec<(String, String, TrainConfig)>> {
    let args: Vec<String> = crate::args().collect();
    let mut out = Vec::new();
    for (i, a) in args.iter().enumerate() {
        if a != "--custom" {
            continue;
        }
        let spec = args
            .get(i + 1)
            .ok_or_else(|| anyhow::anyhow!("--custom needs 'NAME|TOML'"))?;
        let (name, text) = spec
            .split_once('|')
            .ok_or_else(|| anyhow::anyhow!("--custom {spec:?}: expected 'NAME|TOML'"))?;
        let table: toml::Table = text
            .parse()
            .map_err(|e| anyhow::anyhow!("--custom {name}: {e}"))?;
        let cfg = neuroretract::run::resolve::train_config_with(
            Preset::Surgery,
            &table,
            &format!("--custom {name}"),
        )?;
        cfg.validate()?;
        out.push((name.to_string(), text.to_string(), cfg));
    }
    Ok(out)
}

fn arg<T: std::str::FromStr>(name: &str, default: T) -> T {
    let args: Vec<String> = crate::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Two-sided 95% Student t quantile for `dof` degrees of freedom.
fn t95(dof: usize) -> f64 {
    const T: [f64; 10] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
    ];
    if dof == 0 {
        f64::NAN
    } else {
        T.get(dof - 1).copied().unwrap_or(1.96)
    }
}

/// Mean and 95% half-width over seeds.
fn interval(v: &[f64]) -> (f64, f64) {
    let m = mean(v);
    let n = v.len();
    if n < 2 {
        return (m, f64::NAN);
    }
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64;
    (m, t95(n - 1) * (var / n as f64).sqrt())
}

/// Per-patient ratios `a / max(b, 1 s)`.
fn ratios(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| x / y.max(1.0)).collect()
}

struct Scored {
    j: Vec<f64>,
    infarct: f64,
    lost: f64,
    releases: f64,
    breaches: u32,
    nan: usize,
}

fn score(o: &[SurgeryOutcome]) -> Scored {
    let n = o.len().max(1) as f64;
    Scored {
        j: o.iter().map(|o| o.j_s).collect(),
        infarct: o.iter().map(|o| o.infarct_criterion).sum::<f64>() / n,
        lost: o.iter().map(|o| o.lost_s).sum::<f64>() / n,
        releases: o.iter().map(|o| o.releases as f64).sum::<f64>() / n,
        breaches: o.iter().map(|o| o.breaches).sum(),
        nan: o.iter().filter(|o| o.nan).count(),
    }
}

fn row(name: &str, s: &Scored, pop: &[f64], mpc: &[f64], extra: &str) {
    let beats = s.j.iter().zip(pop).filter(|(a, b)| a < b).count() as f64 / s.j.len() as f64;
    println!(
        "| {name} | {:.0} | {:.0} | {:.0} | {:.0} | {:.3} | {:.0} | {:.1} | {:.3} | {:.3} | {:.2} | {} | {} | {extra} |",
        percentile(&s.j, 0.05),
        percentile(&s.j, 0.5),
        percentile(&s.j, 0.95),
        mean(&s.j),
        s.infarct,
        s.lost,
        s.releases,
        percentile(&ratios(&s.j, pop), 0.5),
        percentile(&ratios(&s.j, mpc), 0.5),
        beats,
        s.breaches,
        s.nan,
    );
}

fn header() {
    println!("| controller | J p05 (s) | J p50 (s) | J p95 (s) | J mean (s) | infarct (criterion) | lost mean (s) | releases | median J / population rule | median J / MPC | beats the population rule on | breaches | NaN | training |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|");
}

/// The yardsticks on the held-out patients (and, for the patient-tuned rule
/// and the oracle, on the sample).
#[derive(serde::Serialize, serde::Deserialize)]
struct Yardsticks {
    hold: f64,
    const_o: Vec<SurgeryOutcome>,
    pop_o: Vec<SurgeryOutcome>,
    mpc_o: Vec<SurgeryOutcome>,
    tuned_j: Vec<f64>,
    oracle_j: Vec<f64>,
    /// The MPC's tuned hold offset (m) and margin (mmHg); absent from
    /// caches written before the residual learner (then tuned again).
    #[serde(default)]
    mpc_params: Option<(f64, f64)>,
    /// The population rule's tuned parameters; absent from caches written
    /// before the residual on it (then tuned again).
    #[serde(default)]
    pop_params: Option<RuleParams>,
}

fn yardsticks(
    spec: &SurgerySpec,
    train_seeds: &[u64],
    test: &[u64],
    sample: &[u64],
    harm_weight_s: f64,
    start: Instant,
) -> anyhow::Result<Yardsticks> {
    let spec = *spec;
    let best_c = tune_hold(&spec, train_seeds, harm_weight_s);
    let mut env = kinematic_env(&spec)?;
    let pop = tune(&mut env, train_seeds, harm_weight_s, POPULATION_SEARCH);
    let nominal = env.core().nominal_tissue().clone();
    let ((m_off, m_margin), _) = tune_mpc(&spec, &nominal, train_seeds, harm_weight_s);
    let hold = best_c.0;
    let const_o = par_map(&spec, test, |e, &s| {
        run(e, &mut ConstantPosition(hold), s, harm_weight_s)
    });
    let pop_o = par_map(&spec, test, |e, &s| {
        run(e, &mut ReactiveRule::new(pop.params), s, harm_weight_s)
    });
    let mpc_o = {
        let nominal = nominal.clone();
        par_map(&spec, test, move |e, &s| {
            run(
                e,
                &mut Mpc::new(nominal.clone(), m_off, m_margin),
                s,
                harm_weight_s,
            )
        })
    };
    eprintln!(
        "[{:.0} s] yardsticks: constant hold {:.2} mm; population rule {:?}; MPC offset {:.0} mm, margin {m_margin} mmHg",
        start.elapsed().as_secs_f64(),
        hold * 1e3,
        pop.params,
        m_off * 1e3
    );
    // The patient-tuned rule and the oracle on the sample.
    let tuned: Vec<(SurgeryOutcome, neuroretract::surgery::rules::RuleParams)> =
        par_map(&spec, sample, |e, &s| {
            let t = tune(
                e,
                &[s],
                harm_weight_s,
                Search {
                    restarts: 2,
                    samples: 30,
                    refine: 3,
                    seed: s,
                },
            );
            (
                run(e, &mut ReactiveRule::new(t.params), s, harm_weight_s),
                t.params,
            )
        });
    let oracle_j: Vec<f64> = {
        let nominal = nominal.clone();
        let (sample, tuned) = (&sample, &tuned);
        par_map(&spec, sample, move |e, &s| {
            let k = sample.iter().position(|&x| x == s).expect("a sample seed");
            let mut warm_c = ConstantPosition(hold);
            let mut warm_m = Mpc::new(nominal.clone(), m_off, m_margin);
            let mut warm_t = ReactiveRule::new(tuned[k].1);
            let warm: &mut [&mut dyn SurgeryController] =
                &mut [&mut warm_c, &mut warm_m, &mut warm_t];
            oracle(e, s, harm_weight_s, warm, 4, 30, 30).j_s
        })
    };
    eprintln!(
        "[{:.0} s] patient-tuned rule and oracle on {} patients",
        start.elapsed().as_secs_f64(),
        sample.len()
    );
    Ok(Yardsticks {
        hold,
        const_o,
        pop_o,
        mpc_o,
        tuned_j: tuned.iter().map(|t| t.0.j_s).collect(),
        oracle_j,
        mpc_params: Some((m_off, m_margin)),
        pop_params: Some(pop.params),
    })
}

pub fn main() -> anyhow::Result<()> {
    let start = Instant::now();
    let deep = crate::args().any(|a| a == "--deep");
    let spec = if deep {
        SurgerySpec::deep_phases()
    } else {
        SurgerySpec::default()
    };
    let n_seeds: u64 = arg("--seeds", 5);
    let episodes: usize = arg("--episodes", 60);
    let n_test: u64 = arg("--test", 1000);
    let n_sample: usize = arg("--sample", 100);
    let wanted: String = arg("--variants", String::new());
    let harm_weight_s = neuroretract::surgery::config(&spec)
        .task
        .clinical
        .map_or(3600.0, |c| c.harm_weight_s);
    let n_train: u64 = arg("--train", 100);
    let train_seeds: Vec<u64> = (0..n_train).collect();
    let test: Vec<u64> = (1_000_000..1_000_000 + n_test).collect();
    let sample: Vec<u64> = test[..n_sample.min(test.len())].to_vec();
    println!(
        "# The learner on the surgery benchmark ({}; harm weight {:.0} min; {} held-out patients, seeds 1000000+)\n",
        if deep { "deep variant" } else { "defaults" },
        harm_weight_s / 60.0,
        test.len()
    );

    // The yardsticks, tuned on the training patients 0-99 as in surgery_need,
    // kept in a file for `--reuse` (the same settings only).
    let cache = std::path::PathBuf::from(format!(
        "runs/surgery_learner_yardsticks_{}_{n_train}_{n_test}_{n_sample}.json",
        if deep { "deep" } else { "default" }
    ));
    let reuse = crate::args().any(|a| a == "--reuse");
    let cached: Option<Yardsticks> = reuse
        .then(|| std::fs::read_to_string(&cache).ok())
        .flatten()
        .and_then(|t| serde_json::from_str(&t).ok());
    let mut y = match cached {
        Some(y) => {
            eprintln!("yardsticks read from {}", cache.display());
            y
        }
        None => {
            let y = yardsticks(&spec, &train_seeds, &test, &sample, harm_weight_s, start)?;
            std::fs::create_dir_all("runs")?;
            std::fs::write(&cache, serde_json::to_string(&y)?)?;
            y
        }
    };
    let nominal = kinematic_env(&spec)?.core().nominal_tissue().clone();
    if y.mpc_params.is_none() {
        // A cache from before the residual learner: tune the MPC, and keep
        // its parameters for the next `--reuse`.
        y.mpc_params = Some(tune_mpc(&spec, &nominal, &train_seeds, harm_weight_s).0);
        std::fs::write(&cache, serde_json::to_string(&y)?)?;
    }
    if y.pop_params.is_none() {
        // A cache from before the residual on the population rule: tune the
        // rule again (the same search, so the same parameters) and keep them.
        let mut env = kinematic_env(&spec)?;
        y.pop_params = Some(tune(&mut env, &train_seeds, harm_weight_s, POPULATION_SEARCH).params);
        std::fs::write(&cache, serde_json::to_string(&y)?)?;
    }
    let Yardsticks {
        hold,
        const_o,
        pop_o,
        mpc_o,
        tuned_j,
        oracle_j,
        mpc_params,
        pop_params,
    } = y;
    let pop_params = pop_params.expect("tuned above");
    let (m_off, m_margin) = mpc_params.expect("tuned above");
    eprintln!("MPC: offset {:.0} mm, margin {m_margin} mmHg", m_off * 1e3);
    let pop_j: Vec<f64> = pop_o.iter().map(|o| o.j_s).collect();
    let mpc_j: Vec<f64> = mpc_o.iter().map(|o| o.j_s).collect();
    let ns = sample.len();
    let tuned_over_pop = percentile(&ratios(&tuned_j, &pop_j[..ns]), 0.5);

    // The learners: every variant from every seed, two runs at a time.
    let base = TrainConfig::preset(Preset::Surgery);
    let customs = customs()?;
    let all_named = wanted.is_empty() && customs.is_empty();
    let chosen: Vec<Chosen> = variants()
        .into_iter()
        .filter(|v| all_named || wanted.split(',').any(|w| w == v.name))
        .map(|v| {
            let mut cfg = base.clone();
            cfg.max_episodes = episodes;
            (v.apply)(&mut cfg);
            Chosen {
                name: v.name.to_string(),
                what: v.what.to_string(),
                cfg,
                residual: v.residual,
            }
        })
        .chain(customs.into_iter().map(|(name, text, mut cfg)| {
            if cfg.max_episodes == base.max_episodes {
                cfg.max_episodes = episodes;
            }
            let range_m = arg("--residual-mm", 2.0) * 1e-3;
            let residual = if name.starts_with("residual-pop") {
                Some((Base::Population, range_m))
            } else if name.starts_with("residual") {
                Some((Base::Mpc, range_m))
            } else {
                None
            };
            Chosen {
                name,
                what: format!("the preset patched by `{}`", text.replace('\n', "; ")),
                cfg,
                residual,
            }
        }))
        .collect();
    let jobs: Vec<(usize, u64)> = (0..chosen.len())
        .flat_map(|v| (0..n_seeds).map(move |s| (v, s)))
        .collect();
    struct Run {
        variant: usize,
        seed: u64,
        init: Vec<SurgeryOutcome>,
        kept: Vec<SurgeryOutcome>,
        last: Vec<SurgeryOutcome>,
        wall_s: f64,
        episodes: usize,
        env_steps: u64,
        stopped_by: String,
    }
    let score_last = crate::args().any(|a| a == "--score-last");
    let next = Mutex::new(0usize);
    let results = Mutex::new(Vec::<Run>::new());
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| {
                loop {
                    let k = {
                        let mut n = next.lock().expect("the job counter");
                        *n += 1;
                        *n - 1
                    };
                    let Some(&(v, seed)) = jobs.get(k) else {
                        break;
                    };
                    let cfg = chosen[v].cfg.clone();
                    let kin = kinematic_env(&spec).expect("the surgery environment builds");
                    let mut env: Box<dyn Env> = match chosen[v].residual {
                        None => Box::new(kin),
                        Some((Base::Mpc, r)) => Box::new(Residual::new(
                            kin,
                            Mpc::new(nominal.clone(), m_off, m_margin),
                            r,
                        )),
                        Some((Base::Population, r)) => {
                            Box::new(Residual::new(kin, ReactiveRule::new(pop_params), r))
                        }
                    };
                    let env = &mut *env;
                    let t0 = Instant::now();
                    let out = train(env, &cfg, seed, None, &mut Quiet);
                    let wall_s = t0.elapsed().as_secs_f64();
                    let task = env.task().clone();
                    let score_on = |env: &mut dyn Env, agent: &Ddpg| -> Vec<SurgeryOutcome> {
                        let mut p = Policy::of(agent, &task);
                        test.iter()
                            .map(|&t| run_env_controller(env, &mut p, t, harm_weight_s))
                            .collect()
                    };
                    let kept = score_on(env, out.kept());
                    // With --score-last, the agent at the end as well: whether
                    // training improved and the choice missed it, or not.
                    let last = if score_last {
                        score_on(env, &out.last)
                    } else {
                        Vec::new()
                    };
                    // The policy as initialised: the same draws as the run's.
                    let init = if seed == 0 {
                        let fresh = neuroretract::train::TrainState::new(
                            cfg.agent.history.input_dim(env.obs_dim()),
                            1,
                            &cfg,
                            seed,
                            None,
                        );
                        score_on(env, &fresh.agent)
                    } else {
                        Vec::new()
                    };
                    eprintln!(
                        "[{:.0} s] {} seed {seed}: {:.0} s of training, {} episodes, kept J p50 {:.0} s",
                        start.elapsed().as_secs_f64(),
                        chosen[v].name,
                        wall_s,
                        out.summary.episodes,
                        percentile(&kept.iter().map(|o| o.j_s).collect::<Vec<_>>(), 0.5)
                    );
                    results.lock().expect("the results").push(Run {
                        variant: v,
                        seed,
                        init,
                        kept,
                        last,
                        wall_s,
                        episodes: out.summary.episodes,
                        env_steps: out.summary.env_steps,
                        stopped_by: format!("{:?}", out.summary.stopped_by),
                    });
                }
            });
        }
    });
    let mut runs = results.into_inner().expect("the results");
    runs.sort_by_key(|r| (r.variant, r.seed));

    println!("Yardsticks (tuned on training patients 0-99; the patient-tuned rule and the oracle on the first {ns} held-out patients):\n");
    header();
    row(
        "best constant action",
        &score(&const_o),
        &pop_j,
        &mpc_j,
        &format!("hold {:.2} mm", hold * 1e3),
    );
    row("population rule", &score(&pop_o), &pop_j, &mpc_j, "");
    row("MPC estimator", &score(&mpc_o), &pop_j, &mpc_j, "");
    println!(
        "\nOn the sample of {ns}: patient-tuned rule J p50 {:.0} s, oracle J p50 {:.0} s; median per-patient J / population rule: patient-tuned {:.3}, oracle {:.3}, MPC {:.3}; the gap a learner may close is 1 - {:.3} = {:.3}.\n",
        percentile(&tuned_j, 0.5),
        percentile(&oracle_j, 0.5),
        tuned_over_pop,
        percentile(&ratios(&oracle_j, &pop_j[..ns]), 0.5),
        percentile(&ratios(&mpc_j[..ns], &pop_j[..ns]), 0.5),
        tuned_over_pop,
        1.0 - tuned_over_pop,
    );

    println!("Learners ({episodes} training episodes at most, each a new patient; kept agent: the best greedy evaluation, on 4 patients unless the variant says otherwise):\n");
    header();
    for (vi, v) in chosen.iter().enumerate() {
        for r in runs.iter().filter(|r| r.variant == vi) {
            if !r.init.is_empty() {
                row(
                    &format!("{} as initialised (seed {})", v.name, r.seed),
                    &score(&r.init),
                    &pop_j,
                    &mpc_j,
                    "0 gradient steps",
                );
            }
            row(
                &format!("{} seed {}", v.name, r.seed),
                &score(&r.kept),
                &pop_j,
                &mpc_j,
                &format!(
                    "{:.0} s, {} episodes, {} steps, {}",
                    r.wall_s, r.episodes, r.env_steps, r.stopped_by
                ),
            );
            if !r.last.is_empty() {
                row(
                    &format!("{} seed {} (the agent at the end)", v.name, r.seed),
                    &score(&r.last),
                    &pop_j,
                    &mpc_j,
                    "",
                );
            }
        }
    }
    println!("\nOver seeds (mean and 95% t-interval of each seed's figure):\n");
    println!("| variant | what | seeds | J p50 (s) | J mean (s) | infarct | median J / population rule | beats the population rule on | gap closed (of {:.3}) | median J / oracle (sample) | median J / MPC | training (s) |", 1.0 - tuned_over_pop);
    println!("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (vi, v) in chosen.iter().enumerate() {
        let rs: Vec<&Run> = runs.iter().filter(|r| r.variant == vi).collect();
        let per = |f: &dyn Fn(&Run) -> f64| interval(&rs.iter().map(|r| f(r)).collect::<Vec<_>>());
        let fmt = |(m, h): (f64, f64), p: usize| format!("{m:.p$} +/- {h:.p$}");
        let j = |r: &Run| r.kept.iter().map(|o| o.j_s).collect::<Vec<f64>>();
        let ratio_pop = |r: &Run| percentile(&ratios(&j(r), &pop_j), 0.5);
        let gap = 1.0 - tuned_over_pop;
        println!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            v.name,
            v.what,
            rs.len(),
            fmt(per(&|r| percentile(&j(r), 0.5)), 0),
            fmt(per(&|r| mean(&j(r))), 0),
            fmt(per(&|r| score(&r.kept).infarct), 3),
            fmt(per(&ratio_pop), 3),
            fmt(
                per(
                    &|r| j(r).iter().zip(&pop_j).filter(|(a, b)| a < b).count() as f64
                        / pop_j.len() as f64
                ),
                2
            ),
            if gap > 0.0 {
                fmt(per(&|r| (1.0 - ratio_pop(r)) / gap), 2)
            } else {
                "no gap".into()
            },
            fmt(
                per(&|r| percentile(&ratios(&j(r)[..ns], &oracle_j), 0.5)),
                3
            ),
            fmt(per(&|r| percentile(&ratios(&j(r), &mpc_j), 0.5)), 3),
            fmt(per(&|r| r.wall_s), 0),
        );
    }
    eprintln!("[{:.0} s] done", start.elapsed().as_secs_f64());
    Ok(())
}
