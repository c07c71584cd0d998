//! The results page of the seed's DDPG with memory on `surgery-v2`, from
//! the scorecards `neuroretract bench surgery-v2 --agent DIR --out DIR/scorecard.json` wrote
//! for each training seed (`bench/agents/surgery-v2-ddpg-seedK/scorecard.json`):
//! per seed and over the seeds (mean, standard deviation, range), the
//! mean `J`, the infarct rate under each harm model, the per-patient wins
//! against the hold and the MPC; the yardsticks beside them, from the
//! first scorecard.
//!
//! `cargo run --release -p experiments -- surgery_v2_learner_page [--force]`
//! writes `docs/results/bench_surgery_v2_ddpg.md`.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context};
use serde_json::Value;

/// The training seeds whose agents the page scores.
const SEEDS: [u64; 5] = [0, 1, 2, 3, 4];

/// The page.
const PAGE: &str = "docs/results/bench_surgery_v2_ddpg.md";

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the experiments crate sits in the repository")
        .to_path_buf()
}

fn num(v: &Value, path: &[&str]) -> anyhow::Result<f64> {
    let mut x = v;
    for p in path {
        x = x.get(p).ok_or_else(|| anyhow!("no `{}`", path.join(".")))?;
    }
    x.as_f64()
        .ok_or_else(|| anyhow!("`{}` is not a number", path.join(".")))
}

/// One controller's figures on a scorecard.
#[derive(Clone, Debug)]
struct Line {
    name: String,
    j_mean: f64,
    j_p50: f64,
    lost: f64,
    /// criterion, perfusion, pressure-dose, laha.
    harm: [f64; 4],
    breaches: f64,
    /// (better, tied, worse) against the hold and the MPC.
    vs_hold: [f64; 3],
    vs_mpc: [f64; 3],
}

fn line(c: &Value) -> anyhow::Result<Line> {
    let name = c["name"].as_str().unwrap_or("?").to_string();
    let mut harm = [f64::NAN; 4];
    if let Some(h) = c["harm_models"].as_array() {
        for (k, model) in ["criterion", "perfusion", "pressure-dose", "laha"]
            .iter()
            .enumerate()
        {
            if let Some(r) = h.iter().find(|r| r["model"].as_str() == Some(model)) {
                harm[k] = num(r, &["rate", "value"])?;
            }
        }
    }
    let wins = |against: &str| -> [f64; 3] {
        c["wins"]
            .as_array()
            .and_then(|w| w.iter().find(|x| x["against"].as_str() == Some(against)))
            .map_or([f64::NAN; 3], |x| {
                ["better", "tied", "worse"].map(|k| x[k].as_f64().unwrap_or(f64::NAN))
            })
    };
    Ok(Line {
        j_mean: num(c, &["j_mean", "value"])?,
        j_p50: num(c, &["j_p50", "value"])?,
        lost: c["lost_s_mean"].as_f64().unwrap_or(f64::NAN),
        breaches: c["breaches"].as_f64().unwrap_or(f64::NAN),
        vs_hold: wins("hold"),
        vs_mpc: wins("mpc"),
        harm,
        name,
    })
}

/// The surgery-v2 scorecard `DIR/scorecard.json` under `root`.
fn scorecard(root: &Path, dir: &str) -> anyhow::Result<Value> {
    let path = root.join(dir).join("scorecard.json");
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "{}: run `neuroretract bench surgery-v2 --agent {dir} --out {dir}/scorecard.json`",
            path.display()
        )
    })?;
    let card: Value = serde_json::from_str(&text).with_context(|| format!("{}", path.display()))?;
    if card["suite"].as_str() != Some("surgery-v2") || !card["controllers"][0].is_object() {
        return Err(anyhow!("{}: not a surgery-v2 scorecard", path.display()));
    }
    Ok(card)
}

fn stats(v: &[f64]) -> (f64, f64, f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let sd = if v.len() > 1 {
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (m, sd, lo, hi)
}

fn pct(x: f64) -> String {
    format!("{:.2}%", 100.0 * x)
}

fn row(l: &Line) -> String {
    let w = |x: [f64; 3]| {
        if x[0].is_nan() {
            "-".to_string()
        } else {
            format!("{:.0} / {:.0} / {:.0}", x[0], x[1], x[2])
        }
    };
    format!(
        "| {} | {:.1} | {:.0} | {:.1} | {} | {} | {} | {} | {} | {} | {:.0} |\n",
        l.name,
        l.j_mean,
        l.j_p50,
        l.lost,
        pct(l.harm[0]),
        pct(l.harm[1]),
        pct(l.harm[2]),
        pct(l.harm[3]),
        w(l.vs_hold),
        w(l.vs_mpc),
        l.breaches
    )
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    format!("{cpu}, {cores} cores, {}", std::env::consts::OS)
}

fn date_utc() -> String {
    std::process::Command::new("date")
        .args(["-u", "+%Y-%m-%d %H:%M UTC"])
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown date".into())
}

pub fn main() -> anyhow::Result<()> {
    let force = std::env::args().any(|a| a == "--force");
    let root = root();
    let page = root.join(PAGE);
    neuroretract::run::dir::refuse_existing("--force", [page.as_path()], force)?;
    let mut agents = Vec::new();
    let mut inits = Vec::new();
    let mut yardsticks: Vec<Line> = Vec::new();
    let mut meta = String::new();
    for seed in SEEDS {
        // The learner as initialised, from the same seed.
        let dir = format!("bench/agents/surgery-v2-ddpg-init-seed{seed}");
        let card = scorecard(&root, &dir)?;
        let mut a = line(&card["controllers"][0])?;
        a.name = format!("DDPG + memory as initialised, seed {seed}");
        inits.push(a);
    }
    for seed in SEEDS {
        let dir = format!("bench/agents/surgery-v2-ddpg-seed{seed}");
        let card = scorecard(&root, &dir)?;
        let controllers = card["controllers"]
            .as_array()
            .ok_or_else(|| anyhow!("{dir}/scorecard.json: no controllers"))?;
        let mut a = line(&controllers[0])?;
        a.name = format!("DDPG + memory, seed {seed}");
        agents.push(a);
        if yardsticks.is_empty() {
            meta = format!(
                "{} held-out patients (episode seeds from {}) in the {} model; yardsticks: {}",
                card["patients"],
                card["first_seed"],
                card["env"].as_str().unwrap_or("?"),
                card["yardsticks_from"].as_str().unwrap_or("?")
            );
            for c in &controllers[1..] {
                yardsticks.push(line(c)?);
            }
        }
    }
    let mut out = format!(
        "# Bench: the seed's DDPG with memory on `surgery-v2`, 5 seeds\n\n\
         Generated by `cargo run --release -p experiments -- surgery_v2_learner_page` at commit \
         `{}` on {} ({}), from the scorecards `scorecard.json` of the folders surgery-v2-ddpg-seed0 to seed4 in `bench/agents` \
         (each `neuroretract bench surgery-v2 --agent DIR --out DIR/scorecard.json`): {meta}.\n\n\
         The learner (`assets/surgery_v2.toml`, chosen before any held-out score from the learner \
         page's finding that only the window with gamma 0.999 was consistent across seeds): the \
         `surgery` preset's DDPG, a memory of 8 past observations and actions 30 s apart \
         (`train.agent.history`), gamma 0.999, 30 training episodes of whole procedures (the \
         compute the run had; the learner page's runs had 100), each a training patient of the \
         suite (`train.episode_seeds = 400`: seeds 0-399, never a held-out one), trained by \
         `neuroretract train --config assets/surgery_v2.toml --seed K --max-episodes 30 --out DIR` \
         for K = 0-4 ([bench/agents](../../bench/agents/README.md)); the kept agent is each run's \
         best greedy evaluation on training patients 0-3. Each seed's initialisation is scored \
         too (the same configuration with one episode of random actions and no gradient step, \
         `[train] max_episodes = 1, warmup_steps = 20000`: folders \
         surgery-v2-ddpg-init-seed0 to seed4); the suite's own `untrained` yardstick is the \
         memoryless `surgery` preset's actor.\n\n\
         `J` is the lost working time plus 3600 s per infarct by the human criterion; the harm \
         columns are the criterion's infarct rate and each harm model's mean infarct probability \
         ([harm models](../harm_models.md)). Wins are patients better / tied / worse than the \
         yardstick on the same patient.\n\n",
        neuroretract::bench::commit(),
        machine(),
        date_utc(),
    );
    let head = "| controller | J mean (s) | J p50 (s) | lost (s) | criterion | perfusion | pressure-dose | laha | vs hold | vs mpc | breaches |\n\
                |---|---|---|---|---|---|---|---|---|---|---|\n";
    out.push_str(
        "## Over the five seeds\n\nMean +/- standard deviation over the seeds [range]:\n\n",
    );
    out.push_str("| figure | mean +/- sd [min, max] |\n|---|---|\n");
    /// A figure of the seeds' table: its name, how it is read, whether a share.
    type Figure = (&'static str, fn(&Line) -> f64, bool);
    let figs: Vec<Figure> = vec![
        ("J mean (s)", |l: &Line| l.j_mean, false),
        ("J p50 (s)", |l: &Line| l.j_p50, false),
        ("lost (s)", |l: &Line| l.lost, false),
        ("infarct, criterion", |l: &Line| l.harm[0], true),
        ("infarct, perfusion", |l: &Line| l.harm[1], true),
        ("infarct, pressure-dose", |l: &Line| l.harm[2], true),
        ("infarct, laha", |l: &Line| l.harm[3], true),
        (
            "patients better than the hold",
            |l: &Line| l.vs_hold[0],
            false,
        ),
        (
            "patients worse than the hold",
            |l: &Line| l.vs_hold[2],
            false,
        ),
        (
            "patients better than the MPC",
            |l: &Line| l.vs_mpc[0],
            false,
        ),
        ("patients worse than the MPC", |l: &Line| l.vs_mpc[2], false),
        ("breaches", |l: &Line| l.breaches, false),
    ];
    for (name, f, percent) in &figs {
        let v: Vec<f64> = agents.iter().map(f).collect();
        let (m, sd, lo, hi) = stats(&v);
        if *percent {
            out.push_str(&format!(
                "| {name} | {} +/- {} [{}, {}] |\n",
                pct(m),
                pct(sd),
                pct(lo),
                pct(hi)
            ));
        } else {
            out.push_str(&format!(
                "| {name} | {m:.1} +/- {sd:.1} [{lo:.1}, {hi:.1}] |\n"
            ));
        }
    }
    let init_j: Vec<f64> = inits.iter().map(|l| l.j_mean).collect();
    let (m, sd, lo, hi) = stats(&init_j);
    out.push_str(&format!(
        "| J mean (s), the same seeds as initialised | {m:.1} +/- {sd:.1} [{lo:.1}, {hi:.1}] |\n"
    ));
    out.push_str(
        "\n## Each seed, trained and as initialised, and the yardsticks on the same patients\n\n",
    );
    out.push_str(head);
    for a in agents.iter().chain(&inits).chain(&yardsticks) {
        out.push_str(&row(a));
    }
    out.push_str(
        "\nThe oracle's line is on its first 50 patients only (a per-patient search); the others \
         on all the patients scored.\n",
    );
    neuroretract::run::dir::write_atomic(&page, out.as_bytes())?;
    eprintln!("wrote {}", page.display());
    Ok(())
}
