//! The page of a [`SurgeryNeedReport`]: a table per harm weight, the
//! oracle's agreement, the goals as numbers, the exposure pressures.

use std::fmt::Write as _;

use super::*;
use crate::bench::results::sig;

fn pct(v: f64) -> String {
    format!("{:.1}%", 100.0 * v)
}

fn met(yes: bool) -> &'static str {
    if yes {
        "met"
    } else {
        "not met"
    }
}

fn table(s: &mut String, rows: &[ControllerRow], with_ratio: bool) {
    let _ = writeln!(
        s,
        "| controller | patients | J p05 / p50 / p95 (s) | mean J (s) |{} infarct (criterion) | \
         infarct P (dose model) | injury (dose P > 0.5) | lost (s) | releases | breaches | NaN |\n\
         |---|---:|---|---:|{}---:|---:|---:|---:|---:|---:|---:|",
        if with_ratio {
            " median J / oracle |"
        } else {
            ""
        },
        if with_ratio { "---:|" } else { "" }
    );
    for r in rows {
        let ratio = if with_ratio {
            format!(
                " {} |",
                r.median_j_over_oracle.map_or("-".into(), |v| sig(v, 4))
            )
        } else {
            String::new()
        };
        let _ = writeln!(
            s,
            "| {} | {} | {:.0} / {:.0} / {:.0} | {:.0} |{ratio} {:.3} | {:.3} | {:.3} | {:.0} | \
             {:.1} | {} | {} |",
            r.controller,
            r.patients,
            r.j_p05_s,
            r.j_p50_s,
            r.j_p95_s,
            r.j_mean_s,
            r.infarct_criterion,
            r.infarct_p_dose_model,
            r.injury_dose_model,
            r.lost_s,
            r.releases,
            r.breaches,
            r.nan
        );
    }
}

/// One harm weight's tables and bullets.
fn weight_section(s: &mut String, r: &SurgeryNeedReport, w: &WeightResult) {
    let _ = writeln!(
        s,
        "Held-out patients (seeds {}-{}):\n",
        r.held_out_first_seed,
        r.held_out_first_seed + r.held_out_patients - 1
    );
    table(s, &w.held_out, false);
    let _ = writeln!(
        s,
        "\nThe {} searched patients (the first held-out seeds):\n",
        r.searched_patients
    );
    table(s, &w.searched, true);
    let (g, o, e) = (&w.goals, &w.oracle, &w.mpc_estimate);
    let n = r.searched_patients;
    let restarts: Vec<String> = w
        .population_restarts_j_s
        .iter()
        .map(|j| format!("{j:.0}"))
        .collect();
    let _ = writeln!(
        s,
        "\n- **Goals.**\n  \
         - The patient-tuned rule's median J ({:.0} s) is {} below the population rule's \
         ({:.0} s): goal at least {}, {}.\n  \
         - The best constant hold's ({:.0} s) is {} above the oracle's ({:.0} s): goal at \
         least {}, {}.\n\
         - **The oracle.** All four restarts agree within {} (or {:.0} s) on {} of {n} \
         patients, the three warm ones (from the constant hold, the MPC and the patient-tuned \
         rule) on {}. The best schedule came from the constant hold's start on {}, the MPC's \
         on {}, the patient-tuned rule's on {}, the uniform draw's on {}. A yardstick beats \
         it by more than {} on {} of {n}.\n\
         - **The patient-tuned rule.** Its two restarts agree (same tolerance) on {} of {n} \
         patients.\n\
         - **The MPC estimator** (hold offset {:.1} mm, perfusion margin {:.0} mmHg): its \
         estimate of the stiffness scale at the end (relaxation included) is off the truth by \
         {} (median), {} at p95{}.\n\
         - **The population rule**'s three restarts reach a mean J of {} s on the training \
         patients; **the best constant hold** is at {:.2} mm.",
        g.tuned_median_j_s,
        pct(g.tuned_below_population),
        g.population_median_j_s,
        pct(TUNED_BELOW_POPULATION_GOAL),
        met(g.tuned_met()),
        g.constant_median_j_s,
        pct(g.constant_above_oracle),
        g.oracle_median_j_s,
        pct(CONSTANT_ABOVE_ORACLE_GOAL),
        met(g.constant_met()),
        pct(o.tolerance_fraction),
        o.tolerance_floor_s,
        o.all_agree,
        o.warm_agree,
        o.best_from_constant,
        o.best_from_mpc,
        o.best_from_tuned,
        o.best_from_uniform,
        pct(o.beaten_margin),
        o.beaten,
        w.tuned_restarts_agree,
        w.mpc_offset_m * 1e3,
        w.mpc_margin_mmhg,
        pct(e.median),
        pct(e.p95),
        if e.undefined > 0 {
            format!(
                " ({} patients left out: no model pressure to compare)",
                e.undefined
            )
        } else {
            String::new()
        },
        restarts.join(", "),
        w.best_constant_hold_m * 1e3,
    );
}

/// The page's sentence on what the ceiling leaves of perfusion.
fn perfusion(x: &ExposurePressures) -> String {
    let floor_mmhg = x.lowest_mean_arterial_mmhg - x.ceiling_mmhg;
    let head = format!(
        "The lowest mean arterial pressure drawn is {:.1} mmHg and the ceiling {:.0} mmHg",
        x.lowest_mean_arterial_mmhg, x.ceiling_mmhg
    );
    if floor_mmhg >= x.rpp_threshold_mmhg {
        format!(
            "{head}, so under the ceiling perfusion stays at {floor_mmhg:.1} mmHg or more: \
             the criterion's {:.0} mmHg threshold cannot be crossed.",
            x.rpp_threshold_mmhg
        )
    } else {
        format!(
            "{head}: at the ceiling perfusion can fall to {floor_mmhg:.1} mmHg, under the \
             criterion's {:.0} mmHg threshold, so a controller can cause an infarct.",
            x.rpp_threshold_mmhg
        )
    }
}

/// The page's sentence on a run shorter than the full measurement.
fn reduced(r: &SurgeryNeedReport) -> String {
    if r.held_out_patients >= FULL_HELD_OUT_PATIENTS
        && r.searched_patients >= FULL_SEARCHED_PATIENTS
    {
        return String::new();
    }
    format!(
        " **A shorter run:** the full measurement holds out {FULL_HELD_OUT_PATIENTS} patients \
         and searches {FULL_SEARCHED_PATIENTS}; this one held out {} and searched {} (the \
         machine's time), so the searched patients' figures (the oracle, the patient-tuned rule, \
         the goals) rest on fewer patients.",
        r.held_out_patients, r.searched_patients
    )
}

/// A variant's page.
pub(super) fn render(r: &SurgeryNeedReport, json: &str, title: &str) -> String {
    let mut s = format!("# {title}\n\n");
    let _ = writeln!(s, "{}\n", r.provenance.line(json));
    let x = &r.exposure;
    let _ = writeln!(
        s,
        "The yardsticks on held-out patients: the best constant hold, the 20 mmHg rule, the \
         reactive rule tuned over the patient distribution (the population rule) and the MPC \
         estimator; on the searched patients also the same rule tuned on each known patient \
         (the patient-tuned rule) and the oracle (the best open-loop schedule of holds found \
         for the known patient, from four starts). `J` is the lost working time plus the harm \
         weight times the criterion's infarct probability. What the figures mean is on [the \
         concept page](../surgery_results.md).\n\n\
         {} training patients, {} held out (seeds from {}), the first {} searched per patient; \
         wall time {:.0} min.{}\n\n\
         - **The exposure's pressure** on the held-out patients (each one's deepest exposure, \
         its drawn tissue): {:.1}-{:.1} mmHg unrelaxed (p05 {:.1}, median {:.1}, p95 {:.1}), \
         {:.1}-{:.1} mmHg fully relaxed; {} patients' unrelaxed pressure is over the {:.0} \
         mmHg ceiling.\n\
         - **Perfusion.** {}\n",
        r.training_patients,
        r.held_out_patients,
        r.held_out_first_seed,
        r.searched_patients,
        r.wall_s / 60.0,
        reduced(r),
        x.unrelaxed_min_mmhg,
        x.unrelaxed_max_mmhg,
        x.unrelaxed_p05_p50_p95_mmhg[0],
        x.unrelaxed_p05_p50_p95_mmhg[1],
        x.unrelaxed_p05_p50_p95_mmhg[2],
        x.relaxed_min_mmhg,
        x.relaxed_max_mmhg,
        x.unrelaxed_over_ceiling,
        x.ceiling_mmhg,
        perfusion(x),
    );
    let headline = r.weights.iter().position(|w| w.headline).unwrap_or(0);
    if let Some(w) = r.weights.get(headline) {
        let _ = writeln!(
            s,
            "## Harm weight {:.0} min per infarct{}\n",
            w.harm_weight_s / 60.0,
            if w.headline { " (the headline)" } else { "" }
        );
        weight_section(&mut s, r, w);
    }
    if r.weights.len() > 1 {
        let _ = writeln!(
            s,
            "\n## Every harm weight\n\n\
             Median and mean J on the held-out patients, s, and the two goals on the searched \
             ones (the patient-tuned rule below the population rule; the best constant hold \
             above the oracle). Each weight's full figures are in the JSON.\n"
        );
        let mut head = String::from("| controller |");
        let mut rule = String::from("|---|");
        for w in &r.weights {
            let _ = write!(head, " {:.0} min: J p50 / mean |", w.harm_weight_s / 60.0);
            rule.push_str("---|");
        }
        let _ = writeln!(s, "{head}\n{rule}");
        for (i, row) in r.weights[headline].held_out.iter().enumerate() {
            let mut line = format!("| {} |", row.controller);
            for w in &r.weights {
                match w.held_out.get(i) {
                    Some(x) => {
                        let _ = write!(line, " {:.0} / {:.0} |", x.j_p50_s, x.j_mean_s);
                    }
                    None => line.push_str(" - |"),
                }
            }
            let _ = writeln!(s, "{line}");
        }
        let mut line = String::from("| goals |");
        for w in &r.weights {
            let _ = write!(
                line,
                " {} ({}); {} ({}) |",
                pct(w.goals.tuned_below_population),
                met(w.goals.tuned_met()),
                pct(w.goals.constant_above_oracle),
                met(w.goals.constant_met())
            );
        }
        let _ = writeln!(s, "{line}");
    }
    s
}
