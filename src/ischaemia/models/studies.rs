//! The studies file (`assets/harm_studies.toml`): its conditions, outcomes and provenance, and its loader.

use super::*;
use crate::tissue::PA_PER_MMHG;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::path::Path;

/// Where a number was checked.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verified {
    /// In the study's abstract.
    Abstract,
    /// In the full text.
    FullText,
    /// Not checked in the original.
    Unverified,
}

impl Verified {
    /// The name used in the studies' file.
    pub fn name(self) -> &'static str {
        match self {
            Verified::Abstract => "abstract",
            Verified::FullText => "full_text",
            Verified::Unverified => "unverified",
        }
    }
}

/// Whether a condition's MAP was reported by the study or inferred.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeanArterialSource {
    /// Reported by the study.
    Reported,
    /// Not reported; the condition's `mean_arterial_note` says how it was filled.
    Inferred,
}

/// A qualitative outcome.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InjuryClass {
    /// No harm seen.
    Benign,
    /// Function disturbed but recovered.
    Partial,
    /// Lasting harm (poor recovery, barrier leak, infarct).
    Injured,
}

impl InjuryClass {
    /// The name used in the studies' file.
    pub fn name(self) -> &'static str {
        match self {
            InjuryClass::Benign => "benign",
            InjuryClass::Partial => "partial",
            InjuryClass::Injured => "injured",
        }
    }
}

/// A published outcome of a study condition.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Outcome {
    /// `k` of `n` with an infarct.
    InfarctFraction {
        /// Infarcted.
        k: u32,
        /// In the arm.
        n: u32,
    },
    /// Flow under the blade, fraction of normal, from `lo` to `hi`
    /// (`lo == hi`: a single published value).
    FlowFraction {
        /// Lowest, fraction of normal flow.
        lo: f64,
        /// Highest, fraction of normal flow.
        hi: f64,
    },
    /// A qualitative outcome.
    InjuryClass {
        /// The class.
        class: InjuryClass,
    },
    /// Pressure tolerated with the condition's intermittent schedule over the
    /// pressure tolerated continuously for the same retraction time, from
    /// `lo` to `hi`.
    ToleratedPressureRatio {
        /// Lowest ratio.
        lo: f64,
        /// Highest ratio.
        hi: f64,
    },
}

/// An intermittent schedule: retracted `on_min`, released `off_min`,
/// repeated until the condition's `duration_min` of retraction is reached.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intermittent {
    /// Minutes retracted in a cycle.
    pub on_min: f64,
    /// Minutes released in a cycle.
    pub off_min: f64,
}

/// One arm of a study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Condition {
    /// Unique id.
    pub id: String,
    /// Retraction pressure, mmHg; absent for a tolerated-pressure ratio (the
    /// pressure is what is sought).
    #[serde(default)]
    pub pressure_mmhg: Option<f64>,
    /// Retraction time, min (time retracted, releases excluded).
    pub duration_min: f64,
    /// Mean arterial pressure, mmHg (reported or inferred, `mean_arterial_source`).
    pub mean_arterial_mmhg: f64,
    /// Whether `mean_arterial_mmhg` was reported.
    pub mean_arterial_source: MeanArterialSource,
    /// How an inferred MAP was filled, and why.
    #[serde(default)]
    pub mean_arterial_note: Option<String>,
    /// Intermittent schedule; absent: continuous.
    #[serde(default)]
    pub intermittent: Option<Intermittent>,
    /// The published outcome.
    pub outcome: Outcome,
    /// Where the outcome was checked.
    pub verified: Verified,
    /// Anything else.
    #[serde(default)]
    pub note: Option<String>,
}

/// A study with scorable conditions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Study {
    /// Unique id.
    pub id: String,
    /// Authors, year, title, journal.
    pub citation: String,
    /// PubMed id, when known.
    #[serde(default)]
    pub pmid: Option<String>,
    /// DOI, when known.
    #[serde(default)]
    pub doi: Option<String>,
    /// Species.
    pub species: String,
    /// Where the study's numbers were checked.
    pub verified: Verified,
    /// Anything else.
    #[serde(default)]
    pub note: Option<String>,
    /// The arms.
    pub condition: Vec<Condition>,
}

/// A study that bears on the models but has no scorable condition.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContextStudy {
    /// Unique id.
    pub id: String,
    /// Authors, year, title, journal.
    pub citation: String,
    /// PubMed id, when known.
    #[serde(default)]
    pub pmid: Option<String>,
    /// DOI, when known.
    #[serde(default)]
    pub doi: Option<String>,
    /// Species.
    pub species: String,
    /// Where the finding was checked.
    pub verified: Verified,
    /// What the study found.
    pub finding: String,
    /// Why no condition of it is scored.
    pub why_not_scored: String,
}

/// The studies' file: scorable studies and context.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Studies {
    /// Studies with scorable conditions.
    pub study: Vec<Study>,
    /// Studies without.
    #[serde(default)]
    pub context: Vec<ContextStudy>,
}

/// A condition with its study.
#[derive(Clone, Copy, Debug)]
pub struct StudyCondition<'a> {
    /// The study.
    pub study: &'a Study,
    /// The arm.
    pub condition: &'a Condition,
}

impl Studies {
    /// The studies of `assets/harm_studies.toml`, as compiled in.
    pub fn bundled() -> Result<Self> {
        Self::parse(BUNDLED_STUDIES, STUDIES_FILE)
    }

    /// Read and check a studies' file. Errors name the file, the field and
    /// the value.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::io(path.display().to_string(), e.to_string()))?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parse and check TOML text; `source` names it in errors.
    pub fn parse(text: &str, source: &str) -> Result<Self> {
        let table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| Error::config(source, e.message().to_string()))?;
        let studies: Studies = serde_path_to_error::deserialize(toml::Value::Table(table))
            .map_err(|e: serde_path_to_error::Error<toml::de::Error>| {
                Error::config(source, format!("`{}`: {}", e.path(), e.inner().message()))
            })?;
        studies.validate().map_err(|e| e.in_source(source))?;
        Ok(studies)
    }

    /// Check every field: ids unique and non-empty, numbers finite and in
    /// range. Errors name the field as `study[i].condition[j].<field>`.
    pub fn validate(&self) -> Result<()> {
        let mut ids = HashSet::new();
        let mut unique = |field: String, id: &str| -> Result<()> {
            if id.trim().is_empty() {
                return Err(Error::invalid(
                    field,
                    format!("{id:?}"),
                    "must not be empty",
                ));
            }
            if !ids.insert(id.to_string()) {
                return Err(Error::invalid(field, id, "duplicate id"));
            }
            Ok(())
        };
        if self.study.is_empty() {
            return Err(Error::invalid("study", "[]", "at least one study"));
        }
        for (i, s) in self.study.iter().enumerate() {
            unique(format!("study[{i}].id"), &s.id)?;
            if s.condition.is_empty() {
                return Err(Error::invalid(
                    format!("study[{i}].condition"),
                    "[]",
                    "at least one condition",
                ));
            }
            for (j, c) in s.condition.iter().enumerate() {
                let f = |name: &str| format!("study[{i}].condition[{j}].{name}");
                unique(f("id"), &c.id)?;
                let in_range = |name: &str, v: f64, lo: f64, hi: f64, open_lo: bool| {
                    let ok = v.is_finite() && v <= hi && if open_lo { v > lo } else { v >= lo };
                    if ok {
                        Ok(())
                    } else {
                        let bracket = if open_lo { "(" } else { "[" };
                        Err(Error::invalid(
                            f(name),
                            v,
                            format!("must be a finite number in {bracket}{lo}, {hi}]"),
                        ))
                    }
                };
                in_range("duration_min", c.duration_min, 0.0, 1440.0, true)?;
                in_range("mean_arterial_mmhg", c.mean_arterial_mmhg, 0.0, 250.0, true)?;
                if let Some(p) = c.pressure_mmhg {
                    in_range("pressure_mmhg", p, 0.0, 250.0, false)?;
                }
                if let Some(s) = c.intermittent {
                    in_range("intermittent.on_min", s.on_min, 0.0, c.duration_min, true)?;
                    in_range("intermittent.off_min", s.off_min, 0.0, 1440.0, true)?;
                    // The schedule's length: at most 10,000 cycles and two
                    // days from first retraction to last.
                    let cycles = (c.duration_min / s.on_min).ceil();
                    if cycles > 10_000.0 {
                        return Err(Error::invalid(
                            f("intermittent.on_min"),
                            s.on_min,
                            "at most 10000 cycles in duration_min",
                        ));
                    }
                    let elapsed_min = c.duration_min + (cycles - 1.0).max(0.0) * s.off_min;
                    if elapsed_min > 2880.0 {
                        return Err(Error::invalid(
                            f("intermittent.off_min"),
                            s.off_min,
                            format!("the schedule would last {elapsed_min} min; at most 2880"),
                        ));
                    }
                }
                match c.outcome {
                    Outcome::InfarctFraction { k, n } => {
                        if n == 0 || n > 100_000 {
                            return Err(Error::invalid(
                                f("outcome.n"),
                                n,
                                "must be in [1, 100000]",
                            ));
                        }
                        if k > n {
                            return Err(Error::invalid(f("outcome.k"), k, "must not exceed n"));
                        }
                    }
                    Outcome::FlowFraction { lo, hi } => {
                        in_range("outcome.lo", lo, 0.0, 2.0, false)?;
                        in_range("outcome.hi", hi, lo, 2.0, false)?;
                    }
                    Outcome::InjuryClass { .. } => {}
                    Outcome::ToleratedPressureRatio { lo, hi } => {
                        in_range("outcome.lo", lo, 0.0, 100.0, true)?;
                        in_range("outcome.hi", hi, lo, 100.0, false)?;
                        if c.intermittent.is_none() {
                            return Err(Error::invalid(
                                f("intermittent"),
                                "absent",
                                "a tolerated-pressure ratio needs an intermittent schedule",
                            ));
                        }
                    }
                }
                let needs_pressure = !matches!(c.outcome, Outcome::ToleratedPressureRatio { .. });
                if needs_pressure && c.pressure_mmhg.is_none() {
                    return Err(Error::invalid(
                        f("pressure_mmhg"),
                        "absent",
                        "this outcome needs a retraction pressure",
                    ));
                }
            }
        }
        for (i, s) in self.context.iter().enumerate() {
            unique(format!("context[{i}].id"), &s.id)?;
        }
        Ok(())
    }

    /// Every condition with its study, in file order.
    pub fn conditions(&self) -> Vec<StudyCondition<'_>> {
        self.study
            .iter()
            .flat_map(|study| {
                study
                    .condition
                    .iter()
                    .map(move |condition| StudyCondition { study, condition })
            })
            .collect()
    }

    /// The condition with id `id`.
    pub fn condition(&self, id: &str) -> Result<StudyCondition<'_>> {
        self.conditions()
            .into_iter()
            .find(|c| c.condition.id == id)
            .ok_or_else(|| Error::invalid("condition id", id, "not in the studies"))
    }
}

impl Condition {
    /// The condition's pressure schedule at `pressure_mmhg` held while
    /// retracted, Pa, one value per [`STUDY_STEP_S`]: continuous for
    /// `duration_min`, or `on_min` retracted and `off_min` released in turn
    /// until `duration_min` of retraction (no release after the last).
    pub fn schedule_pa(&self, pressure_mmhg: f64) -> Vec<f64> {
        let p_pa = pressure_mmhg * PA_PER_MMHG;
        let steps = |min: f64| (min * 60.0 / STUDY_STEP_S).round().max(0.0) as usize;
        let total_on = steps(self.duration_min);
        match self.intermittent {
            None => vec![p_pa; total_on],
            Some(s) => {
                let on = steps(s.on_min).max(1);
                let off = steps(s.off_min);
                let mut out = Vec::with_capacity(total_on + off * (total_on / on + 1));
                let mut done = 0;
                while done < total_on {
                    let n = on.min(total_on - done);
                    out.extend(std::iter::repeat_n(p_pa, n));
                    done += n;
                    if done < total_on {
                        out.extend(std::iter::repeat_n(0.0, off));
                    }
                }
                out
            }
        }
    }

    /// The same condition retracted continuously.
    pub fn continuous(&self) -> Condition {
        Condition {
            intermittent: None,
            ..self.clone()
        }
    }
}
