//! The harm-model page's tables (`docs/harm_models.md`), rendered and replaced between markers.

use super::*;
use crate::Result;

/// The validation table as Markdown: one row per model and condition, and a
/// summary of agreements in calibration and in validation per model.
pub fn render_validation_markdown(rows: &[ValidationRow]) -> String {
    let mut s = String::new();
    s.push_str("| model | condition | species | set | prediction | published | verdict |\n");
    s.push_str("|---|---|---|---|---|---|---|\n");
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} |",
            r.model.name(),
            r.condition_id,
            r.species,
            if r.calibration {
                "calibration"
            } else {
                "validation"
            },
            r.predicted_text,
            r.observed_text,
            r.verdict.name()
        );
    }
    s.push('\n');
    s.push_str("| model | calibration: agrees / scored | validation: agrees / scored | validation: n/a |\n");
    s.push_str("|---|---|---|---|\n");
    for model in HarmModel::ALL {
        let count = |cal: bool, v: Verdict| {
            rows.iter()
                .filter(|r| r.model == model && r.calibration == cal && r.verdict == v)
                .count()
        };
        let scored = |cal: bool| count(cal, Verdict::Agrees) + count(cal, Verdict::Disagrees);
        let _ = writeln!(
            s,
            "| {} | {} / {} | {} / {} | {} |",
            model.name(),
            count(true, Verdict::Agrees),
            scored(true),
            count(false, Verdict::Agrees),
            scored(false),
            count(false, Verdict::NotApplicable)
        );
    }
    s
}

/// The studies as a Markdown table: condition, species, pressure, time,
/// MAP (and whether inferred), schedule, outcome, verification.
pub fn render_studies_markdown(studies: &Studies) -> String {
    let mut s = String::new();
    s.push_str("| study | condition | species | pressure (mmHg) | retraction (min) | MAP (mmHg) | schedule | outcome | verified |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|\n");
    for sc in studies.conditions() {
        let c = sc.condition;
        let pressure = c
            .pressure_mmhg
            .map_or_else(|| "sought".to_string(), |p| format!("{p}"));
        let map = match c.mean_arterial_source {
            MeanArterialSource::Reported => format!("{}", c.mean_arterial_mmhg),
            MeanArterialSource::Inferred => format!("{} (inferred)", c.mean_arterial_mmhg),
        };
        let schedule = c.intermittent.map_or_else(
            || "continuous".to_string(),
            |i| format!("{} on / {} off (inferred)", i.on_min, i.off_min),
        );
        let outcome = match c.outcome {
            Outcome::InfarctFraction { k, n } => format!("infarct {k} of {n}"),
            Outcome::FlowFraction { lo, hi } if lo == hi => format!("flow {lo:.2}"),
            Outcome::FlowFraction { lo, hi } => format!("flow {lo:.2}-{hi:.2}"),
            Outcome::InjuryClass { class } => class.name().to_string(),
            Outcome::ToleratedPressureRatio { lo, hi } => {
                format!("tolerated ratio {lo:.2}-{hi:.2}")
            }
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            sc.study.id,
            c.id,
            sc.study.species,
            pressure,
            c.duration_min,
            map,
            schedule,
            outcome,
            c.verified.name()
        );
    }
    s
}

/// Sensitivity to the inferred MAPs, as Markdown: the cats' 50 mmHg arm
/// (injury probability) and the dogs' tolerated-pressure ratio under each
/// model with the MAP filled at 50, 75, 100 and 125 mmHg instead of the
/// file's value. Not part of the verdicts.
pub fn render_sensitivity_markdown(studies: &Studies) -> Result<String> {
    const MAPS_MMHG: [f64; 4] = [50.0, 75.0, 100.0, 125.0];
    let mut s = String::new();
    s.push_str("| model | quantity | MAP 50 | MAP 75 | MAP 100 | MAP 125 |\n");
    s.push_str("|---|---|---|---|---|---|\n");
    let cat = studies.condition("hn1994-50mmhg-30min")?.condition;
    let dog = studies
        .condition("y1983-intermittent-over-continuous")?
        .condition;
    for model in HarmModel::ALL {
        let mut cells = Vec::new();
        for map in MAPS_MMHG {
            let c = Condition {
                mean_arterial_mmhg: map,
                ..cat.clone()
            };
            let p = model.predict_condition(&c, 50.0)?.infarct_probability;
            cells.push(format!("{p:.3}"));
        }
        let _ = writeln!(
            s,
            "| {} | p, cats 50 mmHg 30 min | {} |",
            model.name(),
            cells.join(" | ")
        );
        let mut cells = Vec::new();
        for map in MAPS_MMHG {
            let c = Condition {
                mean_arterial_mmhg: map,
                ..dog.clone()
            };
            let i = model.tolerated_pressure_mmhg(&c)?;
            let k = model.tolerated_pressure_mmhg(&c.continuous())?;
            cells.push(match (i, k) {
                (Some(i), Some(k)) if k > 0.0 => format!("{:.3}", i / k),
                _ => "none".into(),
            });
        }
        let _ = writeln!(
            s,
            "| {} | tolerated ratio, dogs 5 on / 1 off | {} |",
            model.name(),
            cells.join(" | ")
        );
    }
    Ok(s)
}

/// The generated blocks of `docs/harm_models.md`, between their markers.
pub fn render_page_blocks() -> Result<[(&'static str, String); 3]> {
    let studies = Studies::bundled()?;
    Ok([
        ("studies", render_studies_markdown(&studies)),
        (
            "validation",
            render_validation_markdown(&validation_table_of(&studies)?),
        ),
        ("sensitivity", render_sensitivity_markdown(&studies)?),
    ])
}

/// `text` with the block `name` (between `<!-- name:start -->` and
/// `<!-- name:end -->`) replaced by `body`; `None` if a marker is missing.
pub fn replace_block(text: &str, name: &str, body: &str) -> Option<String> {
    let start = format!("<!-- {name}:start -->\n");
    let end = format!("<!-- {name}:end -->");
    let a = text.find(&start)? + start.len();
    let b = a + text[a..].find(&end)?;
    Some(format!("{}{}{}", &text[..a], body, &text[b..]))
}

/// The block `name` of `text`, between its markers.
pub fn block<'a>(text: &'a str, name: &str) -> Option<&'a str> {
    let start = format!("<!-- {name}:start -->\n");
    let end = format!("<!-- {name}:end -->");
    let a = text.find(&start)? + start.len();
    let b = a + text[a..].find(&end)?;
    Some(&text[a..b])
}
