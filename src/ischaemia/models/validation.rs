//! Every model scored on every study condition, with a verdict per outcome kind.

use super::*;
use crate::Result;
use serde::{Deserialize, Serialize};

/// Agreement of a prediction with a published outcome. The rules, by outcome:
/// - infarct fraction `k` of `n`: agrees if neither binomial tail of
///   Binomial(n, p) at `k` is below [`BINOMIAL_TAIL`] (the observed count is
///   inside the central 95% interval of the prediction);
/// - flow range `lo < hi`: agrees if the model's flow is in `[lo, hi]`; a
///   single value: within [`FLOW_POINT_TOLERANCE`]; a model with no flow: not
///   applicable;
/// - injury class: `benign` agrees with `p < 0.5`, `injured` with
///   `p >= 0.5`, `partial` with `p` in [`PARTIAL_BAND`];
/// - tolerated-pressure ratio: agrees if the predicted ratio is in
///   `[lo, hi]`; no tolerated pressure below [`TOLERANCE_SEARCH_MAX_MMHG`]
///   disagrees.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Verdict {
    /// The prediction agrees with the outcome.
    Agrees,
    /// It does not.
    Disagrees,
    /// The model predicts nothing comparable (a flow from a model without
    /// flow).
    NotApplicable,
}

impl Verdict {
    /// `agrees`, `DISAGREES`, `n/a`.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Agrees => "agrees",
            Verdict::Disagrees => "DISAGREES",
            Verdict::NotApplicable => "n/a",
        }
    }
}

/// One model on one study condition.
#[derive(Clone, Debug, PartialEq)]
pub struct ValidationRow {
    /// The model.
    pub model: HarmModel,
    /// The study's id.
    pub study_id: String,
    /// The condition's id.
    pub condition_id: String,
    /// The species.
    pub species: String,
    /// Whether the condition is in the model's calibration set.
    pub calibration: bool,
    /// The model's value comparable with the outcome (a probability, a flow
    /// fraction or a ratio); `None` if it has none.
    pub predicted: Option<f64>,
    /// The prediction, in words (for the table).
    pub predicted_text: String,
    /// The published outcome, in words.
    pub observed_text: String,
    /// The verdict.
    pub verdict: Verdict,
}

/// `P(K = k)` for `K ~ Binomial(n, p)`.
pub(super) fn binomial_pmf(n: u32, k: u32, p: f64) -> f64 {
    if p <= 0.0 {
        return if k == 0 { 1.0 } else { 0.0 };
    }
    if p >= 1.0 {
        return if k == n { 1.0 } else { 0.0 };
    }
    let ln_choose: f64 = (1..=k)
        .map(|i| ((n - k + i) as f64).ln() - (i as f64).ln())
        .sum();
    (ln_choose + k as f64 * p.ln() + (n - k) as f64 * (1.0 - p).ln()).exp()
}

/// Whether `k` of `n` is inside the central interval of Binomial(n, p)
/// ([`BINOMIAL_TAIL`] each side).
pub fn binomial_agrees(k: u32, n: u32, p: f64) -> bool {
    let lower: f64 = (0..=k).map(|j| binomial_pmf(n, j, p)).sum();
    let upper: f64 = (k..=n).map(|j| binomial_pmf(n, j, p)).sum();
    lower >= BINOMIAL_TAIL && upper >= BINOMIAL_TAIL
}

/// Score `model` on one condition.
pub fn score(model: HarmModel, sc: StudyCondition<'_>) -> Result<ValidationRow> {
    let c = sc.condition;
    let calibration = model.calibration().contains(&c.id.as_str());
    let (predicted, predicted_text, observed_text, verdict) = match c.outcome {
        Outcome::InfarctFraction { k, n } => {
            let p = model
                .predict_condition(c, c.pressure_mmhg.unwrap_or(0.0))?
                .infarct_probability;
            (
                Some(p),
                format!("p = {p:.3} ({:.1} of {n})", p * n as f64),
                format!("{k} of {n} infarcted"),
                if binomial_agrees(k, n, p) {
                    Verdict::Agrees
                } else {
                    Verdict::Disagrees
                },
            )
        }
        Outcome::FlowFraction { lo, hi } => {
            let flow = model
                .predict_condition(c, c.pressure_mmhg.unwrap_or(0.0))?
                .flow_fraction;
            let observed = if lo == hi {
                format!("flow {lo:.2} of normal")
            } else {
                format!("flow {lo:.2}-{hi:.2} of normal")
            };
            match flow {
                None => (
                    None,
                    "no flow in the model".into(),
                    observed,
                    Verdict::NotApplicable,
                ),
                Some(f) => {
                    let ok = if lo == hi {
                        (f - lo).abs() <= FLOW_POINT_TOLERANCE
                    } else {
                        (lo..=hi).contains(&f)
                    };
                    (
                        Some(f),
                        format!("flow {f:.3}"),
                        observed,
                        if ok {
                            Verdict::Agrees
                        } else {
                            Verdict::Disagrees
                        },
                    )
                }
            }
        }
        Outcome::InjuryClass { class } => {
            let p = model
                .predict_condition(c, c.pressure_mmhg.unwrap_or(0.0))?
                .infarct_probability;
            let ok = match class {
                InjuryClass::Benign => p < 0.5,
                InjuryClass::Injured => p >= 0.5,
                InjuryClass::Partial => (PARTIAL_BAND[0]..=PARTIAL_BAND[1]).contains(&p),
            };
            (
                Some(p),
                format!("p = {p:.3}"),
                class.name().to_string(),
                if ok {
                    Verdict::Agrees
                } else {
                    Verdict::Disagrees
                },
            )
        }
        Outcome::ToleratedPressureRatio { lo, hi } => {
            let intermittent = model.tolerated_pressure_mmhg(c)?;
            let continuous = model.tolerated_pressure_mmhg(&c.continuous())?;
            let observed = format!("ratio {lo:.2}-{hi:.2}");
            match (intermittent, continuous) {
                (Some(pi), Some(pc)) if pc > 0.0 => {
                    let r = pi / pc;
                    (
                        Some(r),
                        format!("ratio {r:.3} ({pi:.1} / {pc:.1} mmHg)"),
                        observed,
                        if (lo..=hi).contains(&r) {
                            Verdict::Agrees
                        } else {
                            Verdict::Disagrees
                        },
                    )
                }
                _ => (
                    None,
                    format!("no p >= 0.5 up to {TOLERANCE_SEARCH_MAX_MMHG} mmHg"),
                    observed,
                    Verdict::Disagrees,
                ),
            }
        }
    };
    Ok(ValidationRow {
        model,
        study_id: sc.study.id.clone(),
        condition_id: c.id.clone(),
        species: sc.study.species.clone(),
        calibration,
        predicted,
        predicted_text,
        observed_text,
        verdict,
    })
}

/// Every model on every condition of `studies`, model by model.
pub fn validation_table_of(studies: &Studies) -> Result<Vec<ValidationRow>> {
    let mut rows = Vec::new();
    for model in HarmModel::ALL {
        for sc in studies.conditions() {
            rows.push(score(model, sc)?);
        }
    }
    Ok(rows)
}

/// The validation table on the bundled studies ([`Studies::bundled`]).
pub fn validation_table() -> Result<Vec<ValidationRow>> {
    validation_table_of(&Studies::bundled()?)
}
