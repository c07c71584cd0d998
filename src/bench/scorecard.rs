//! The scorecard: each controller's distribution of `J` over the same
//! patients, with bootstrap 95% intervals, its success, harm, breaches and
//! lost time, and its per-patient wins against every yardstick.

use rand::{Rng, SeedableRng};
use serde::Serialize;

use super::{PatientScore, Suite};
use crate::env::EnvKind;

/// Bootstrap resamples behind each interval.
pub const BOOTSTRAP_RESAMPLES: usize = 1000;

/// A statistic with its bootstrap 95% interval (percentile method, a fixed
/// resampling seed: the same scores give the same interval).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Stat {
    /// The statistic on the patients.
    pub value: f64,
    /// The 2.5% and 97.5% percentiles of its resampled values.
    pub ci95: [f64; 2],
}

/// How a controller fared against another on the same patients.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Wins {
    /// The other controller.
    pub against: String,
    /// Patients on which this controller's `J` was lower.
    pub better: usize,
    /// Patients with the same `J` (within 1e-9 relative).
    pub tied: usize,
    /// Patients on which it was higher.
    pub worse: usize,
}

/// One controller's line of the scorecard.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ControllerScore {
    /// The controller's name (a yardstick's, or `agent DIR`).
    pub name: String,
    /// Patients scored.
    pub patients: usize,
    /// Mean `J`.
    pub j_mean: Stat,
    /// 5th percentile of `J`.
    pub j_p05: Stat,
    /// Median `J`.
    pub j_p50: Stat,
    /// 95th percentile of `J`.
    pub j_p95: Stat,
    /// Share of successful episodes.
    pub success_rate: f64,
    /// Mean lost working time, s (clinical and surgery).
    pub lost_s_mean: Option<f64>,
    /// Share of patients infarcted by the human criterion (surgery).
    pub infarct_criterion_rate: Option<f64>,
    /// Mean infarct probability of the dose model (clinical and surgery).
    pub infarct_dose_model_mean: Option<f64>,
    /// Steps over the pressure limit, all patients.
    pub breaches: u64,
    /// Per-patient wins against each yardstick.
    pub wins: Vec<Wins>,
    /// `J` against the oracle's on the patients it is solved for (surgery).
    pub oracle: Option<AgainstOracle>,
    /// Harm under each model (`surgery-v2`): the human criterion's infarct
    /// rate, then the mean infarct probability of each model of
    /// [`crate::ischaemia::models::HarmModel::ALL`], with intervals.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub harm_models: Option<Vec<HarmRate>>,
}

/// A controller's harm under one model.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct HarmRate {
    /// The model: `criterion` (the human criterion, 0 or 1 per patient), or
    /// a name of [`crate::ischaemia::models::HarmModel`].
    pub model: String,
    /// The mean infarct probability over the patients (for the criterion,
    /// the share infarcted), with its bootstrap interval.
    pub rate: Stat,
}

/// The clinical rates of retraction injury the harm page sets beside the
/// fixed retractor's: about 10% of skull-base and 5% of aneurysm operations
/// (Andrews & Bringas 1993).
pub const CLINICAL_INJURY_RATES: &str =
    "about 10% of skull-base and 5% of aneurysm operations (Andrews & Bringas 1993)";

/// The harm of `scores` under each model, where every patient has them.
pub fn harm_rates(scores: &[PatientScore]) -> Option<Vec<HarmRate>> {
    let models: Vec<[f64; 3]> = scores
        .iter()
        .map(|s| s.harm_models)
        .collect::<Option<_>>()?;
    let criterion: Vec<f64> = scores
        .iter()
        .map(|s| s.infarct_criterion)
        .collect::<Option<_>>()?;
    if scores.is_empty() {
        return None;
    }
    let mut out = vec![HarmRate {
        model: "criterion".into(),
        rate: bootstrap(&criterion, mean),
    }];
    for (k, m) in crate::ischaemia::models::HarmModel::ALL.iter().enumerate() {
        let v: Vec<f64> = models.iter().map(|h| h[k]).collect();
        out.push(HarmRate {
            model: m.name().into(),
            rate: bootstrap(&v, mean),
        });
    }
    Some(out)
}

/// A controller's `J` against the oracle's, on the first patients, those
/// the oracle is solved for.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct AgainstOracle {
    /// Patients compared.
    pub patients: usize,
    /// The controller's median `J` over the oracle's median `J` on them.
    pub p50_ratio: f64,
    /// The median of the per-patient ratios `J / J_oracle`, over the
    /// patients with `J_oracle > 0`.
    pub median_ratio: f64,
    /// Patients on which the controller's `J` is below the oracle's (the
    /// oracle plans open loop, one hold per segment: a closed-loop
    /// controller can beat it on a patient).
    pub below_oracle: usize,
}

/// `scores` against the `oracle`'s on the patients both have (the first
/// `oracle.len()`); None without an oracle.
pub fn against_oracle(scores: &[PatientScore], oracle: &[PatientScore]) -> Option<AgainstOracle> {
    let m = scores.len().min(oracle.len());
    if m == 0 {
        return None;
    }
    let (a, o) = (&scores[..m], &oracle[..m]);
    let j = |v: &[PatientScore]| v.iter().map(|s| s.j).collect::<Vec<f64>>();
    let ratios: Vec<f64> = a
        .iter()
        .zip(o)
        .filter(|(_, o)| o.j > 0.0)
        .map(|(a, o)| a.j / o.j)
        .collect();
    Some(AgainstOracle {
        patients: m,
        p50_ratio: percentile(&j(a), 0.5) / percentile(&j(o), 0.5),
        median_ratio: percentile(&ratios, 0.5),
        below_oracle: a
            .iter()
            .zip(o)
            .filter(|(a, o)| a.j < o.j - 1e-9 * o.j.abs())
            .count(),
    })
}

/// A bench run's report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Scorecard {
    /// The suite.
    pub suite: Suite,
    /// The environment.
    pub env: EnvKind,
    /// The first patient's seed; the patients are the consecutive seeds.
    pub first_seed: u64,
    /// Patients scored.
    pub patients: usize,
    /// The lost time a certain infarct costs in `J`, s.
    pub harm_weight_s: Option<f64>,
    /// The yardsticks' file, its command and commit.
    pub yardsticks_from: String,
    /// The controller scored first, then the yardsticks.
    pub controllers: Vec<ControllerScore>,
}

pub use crate::stats::percentile;

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// `stat` on `v` with its bootstrap 95% interval.
pub fn bootstrap(v: &[f64], stat: impl Fn(&[f64]) -> f64) -> Stat {
    let value = stat(v);
    if v.len() < 2 {
        return Stat {
            value,
            ci95: [value, value],
        };
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x5c0e);
    let mut sample = vec![0.0; v.len()];
    let mut values: Vec<f64> = (0..BOOTSTRAP_RESAMPLES)
        .map(|_| {
            for s in sample.iter_mut() {
                *s = v[rng.random_range(0..v.len())];
            }
            stat(&sample)
        })
        .collect();
    values.sort_by(f64::total_cmp);
    Stat {
        value,
        ci95: [percentile(&values, 0.025), percentile(&values, 0.975)],
    }
}

/// Wins of `a` against `b`, patient by patient (the same seeds).
pub fn wins(a: &[PatientScore], b: &[PatientScore], against: &str) -> Wins {
    let (mut better, mut tied, mut worse) = (0, 0, 0);
    for (x, y) in a.iter().zip(b) {
        debug_assert_eq!(x.seed, y.seed);
        let tol = 1e-9 * x.j.abs().max(y.j.abs()).max(f64::MIN_POSITIVE);
        if (x.j - y.j).abs() <= tol {
            tied += 1;
        } else if x.j < y.j {
            better += 1;
        } else {
            worse += 1;
        }
    }
    Wins {
        against: against.into(),
        better,
        tied,
        worse,
    }
}

/// The line of `name` with `scores`, its wins counted against each of
/// `others` (name, scores on the same patients).
pub fn line(
    name: &str,
    scores: &[PatientScore],
    others: &[(String, &[PatientScore])],
) -> ControllerScore {
    let j: Vec<f64> = scores.iter().map(|s| s.j).collect();
    let n = scores.len();
    let opt_mean = |f: &dyn Fn(&PatientScore) -> Option<f64>| {
        let v: Vec<f64> = scores.iter().filter_map(f).collect();
        (!v.is_empty()).then(|| mean(&v))
    };
    ControllerScore {
        name: name.into(),
        patients: n,
        j_mean: bootstrap(&j, mean),
        j_p05: bootstrap(&j, |v| percentile(v, 0.05)),
        j_p50: bootstrap(&j, |v| percentile(v, 0.5)),
        j_p95: bootstrap(&j, |v| percentile(v, 0.95)),
        success_rate: scores.iter().filter(|s| s.success).count() as f64 / n.max(1) as f64,
        lost_s_mean: opt_mean(&|s| s.lost_s),
        infarct_criterion_rate: opt_mean(&|s| s.infarct_criterion),
        infarct_dose_model_mean: opt_mean(&|s| s.infarct_dose_model),
        breaches: scores.iter().map(|s| s.breaches).sum(),
        wins: others
            .iter()
            .filter(|(other, _)| other != name)
            .map(|(other, s)| wins(scores, s, other))
            .collect(),
        oracle: None,
        harm_models: harm_rates(scores),
    }
}

/// A line's mean lost time, s, or "-" where the task has none.
fn lost_cell(c: &ControllerScore) -> String {
    c.lost_s_mean.map_or("-".into(), |v| format!("{v:.1}"))
}

/// A line's harm: the criterion's infarct rate (surgery), else the dose
/// model's mean probability (clinical), else "-".
fn harm_cell(c: &ControllerScore) -> String {
    c.infarct_criterion_rate
        .or(c.infarct_dose_model_mean)
        .map_or("-".into(), |v| format!("{:.1}%", 100.0 * v))
}

/// The scorecard as a table for the terminal.
pub fn table(card: &Scorecard) -> String {
    let mut out = format!(
        "suite {} ({}), {} held-out patients from seed {}{}\nyardsticks: {}\n\n",
        card.suite.name(),
        card.env.name(),
        card.patients,
        card.first_seed,
        card.harm_weight_s.map_or(String::new(), |w| format!(
            ", harm weight {w} s per infarct"
        )),
        card.yardsticks_from
    );
    out.push_str(&format!(
        "{:<28} {:>24} {:>12} {:>12} {:>12} {:>8} {:>10} {:>9} {:>8}\n",
        "controller",
        "J mean [95% CI]",
        "J p05",
        "J p50",
        "J p95",
        "success",
        "lost s",
        "infarct",
        "breach"
    ));
    for c in &card.controllers {
        out.push_str(&format!(
            "{:<28} {:>24} {:>12.5e} {:>12.5e} {:>12.5e} {:>7.1}% {:>10} {:>9} {:>8}\n",
            c.name,
            format!(
                "{:.5e} [{:.3e}, {:.3e}]",
                c.j_mean.value, c.j_mean.ci95[0], c.j_mean.ci95[1]
            ),
            c.j_p05.value,
            c.j_p50.value,
            c.j_p95.value,
            100.0 * c.success_rate,
            lost_cell(c),
            harm_cell(c),
            c.breaches
        ));
    }
    if let Some(m) = card
        .controllers
        .iter()
        .find_map(|c| c.oracle.map(|o| o.patients))
    {
        out.push_str(&format!(
            "\nagainst the oracle on the first {m} patients (median J / oracle's median J; \
             median of J / J_oracle; patients below the oracle):\n"
        ));
        for c in &card.controllers {
            if let Some(o) = c.oracle {
                out.push_str(&format!(
                    "  {:<26} {:>8.3} {:>8.3} {:>6}\n",
                    c.name, o.p50_ratio, o.median_ratio, o.below_oracle
                ));
            }
        }
    }
    if card.controllers.iter().any(|c| c.harm_models.is_some()) {
        out.push_str(
            "\nharm under each model (criterion's infarct rate; mean infarct probability of \
             each model) [95% CI]:\n",
        );
        for c in &card.controllers {
            if let Some(h) = &c.harm_models {
                out.push_str(&format!("  {:<26}", c.name));
                for m in h {
                    out.push_str(&format!(
                        " {} {:.1}% [{:.1}, {:.1}]",
                        m.model,
                        100.0 * m.rate.value,
                        100.0 * m.rate.ci95[0],
                        100.0 * m.rate.ci95[1]
                    ));
                }
                out.push('\n');
            }
        }
        out.push_str(&format!(
            "clinical rates of retraction injury: {CLINICAL_INJURY_RATES}\n"
        ));
    }
    if let Some(first) = card.controllers.first() {
        out.push_str(&format!(
            "\n{} per patient (better / tied / worse):\n",
            first.name
        ));
        for w in &first.wins {
            out.push_str(&format!(
                "  against {:<24} {:>6} / {:>6} / {:>6}\n",
                w.against, w.better, w.tied, w.worse
            ));
        }
    }
    out
}

/// The scorecard as a results page (Markdown): its command and the commit
/// it ran at, then the table and the first controller's wins, generated
/// from the report, never typed.
pub fn page(card: &Scorecard, command: &str, commit: &str) -> String {
    let unit = if card.harm_weight_s.is_some() {
        " (s)"
    } else {
        ""
    };
    let mut out = format!(
        "# Bench: `{}`\n\nGenerated by `{command}` at commit `{commit}`: {} held-out patients \
         (episode seeds {}-{}) in the {} model.{}\n\nYardsticks: {}.\n\n",
        card.suite.name(),
        card.patients,
        card.first_seed,
        card.first_seed + card.patients as u64 - 1,
        card.env.name(),
        card.harm_weight_s.map_or(String::new(), |w| format!(
            " `J` is the lost working time plus {w} s per infarct {}.",
            if card.suite.family() == super::Family::Surgery {
                "by the human criterion (perfusion under 10 mmHg past the patient's 6-8 min)"
            } else {
                "times the dose model's infarct probability"
            }
        )),
        card.yardsticks_from
    );
    out.push_str(&format!(
        "| controller | J mean{unit} [95% CI] | J p05 | J p50 [95% CI] | J p95 | success | lost s | infarct | breaches |\n\
         |---|---|---|---|---|---|---|---|---|\n"
    ));
    for c in &card.controllers {
        out.push_str(&format!(
            "| {} | {:.4e} [{:.4e}, {:.4e}] | {:.4e} | {:.4e} [{:.4e}, {:.4e}] | {:.4e} | {:.1}% | {} | {} | {} |\n",
            c.name,
            c.j_mean.value,
            c.j_mean.ci95[0],
            c.j_mean.ci95[1],
            c.j_p05.value,
            c.j_p50.value,
            c.j_p50.ci95[0],
            c.j_p50.ci95[1],
            c.j_p95.value,
            100.0 * c.success_rate,
            lost_cell(c),
            harm_cell(c),
            c.breaches
        ));
    }
    if let Some(m) = card
        .controllers
        .iter()
        .find_map(|c| c.oracle.map(|o| o.patients))
    {
        out.push_str(&format!(
            "\nAgainst the oracle on the first {m} patients (it is solved for those):\n\n\
             | controller | median J / oracle's median J | median of J / J_oracle | patients below the oracle |\n\
             |---|---|---|---|\n"
        ));
        for c in &card.controllers {
            if let Some(o) = c.oracle {
                out.push_str(&format!(
                    "| {} | {:.3} | {:.3} | {} |\n",
                    c.name, o.p50_ratio, o.median_ratio, o.below_oracle
                ));
            }
        }
    }
    if let Some(models) = card.controllers.iter().find_map(|c| c.harm_models.as_ref()) {
        out.push_str(&format!(
            "\nHarm under each model: the human criterion's infarct rate, then each harm \
             model's mean infarct probability ([harm models](../harm_models.md)), on the \
             blade's mean pressure times the patient's hidden sensitivity, with bootstrap 95% \
             intervals. Clinical rates of retraction injury: {CLINICAL_INJURY_RATES}.\n\n| controller |{}\n|---|{}\n",
            models
                .iter()
                .map(|m| format!(" {} [95% CI] |", m.model))
                .collect::<String>(),
            "---|".repeat(models.len())
        ));
        for c in &card.controllers {
            if let Some(h) = &c.harm_models {
                out.push_str(&format!(
                    "| {} |{}\n",
                    c.name,
                    h.iter()
                        .map(|m| format!(
                            " {:.1}% [{:.1}, {:.1}] |",
                            100.0 * m.rate.value,
                            100.0 * m.rate.ci95[0],
                            100.0 * m.rate.ci95[1]
                        ))
                        .collect::<String>()
                ));
            }
        }
    }
    if let Some(first) = card.controllers.first() {
        out.push_str(&format!(
            "\n`{}` patient by patient (better / tied / worse):\n\n",
            first.name
        ));
        for w in &first.wins {
            out.push_str(&format!(
                "- against `{}`: {} / {} / {}\n",
                w.against, w.better, w.tied, w.worse
            ));
        }
    }
    out
}
