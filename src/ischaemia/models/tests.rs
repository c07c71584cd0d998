use super::*;
use crate::ischaemia::{IschaemiaParams, IschaemiaState};
use crate::tissue::PA_PER_MMHG;
use rand::{Rng, SeedableRng};
use std::path::Path;

fn studies() -> Studies {
    Studies::bundled().expect("the bundled studies load")
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

#[test]
fn bundled_studies_load_and_match_the_file() {
    let s = studies();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(STUDIES_FILE);
    assert_eq!(Studies::load(&path).unwrap(), s);
    assert!(s.conditions().len() >= 12);
    for id in PERFUSION_CALIBRATION.iter().chain(DOSE_CALIBRATION.iter()) {
        s.condition(id).unwrap();
    }
}

#[test]
fn fits_are_re_derived() {
    let s = studies();
    let q = PressureDoseParams::fit(&s, PRESSURE_DOSE_THRESHOLD_MMHG).unwrap();
    println!("pressure-dose fit: {q:?}");
    assert!(
        rel(q.dose_50_mmhg_min, PRESSURE_DOSE_D50_MMHG_MIN) < 1e-9,
        "{q:?}"
    );
    assert!(rel(q.steepness, PRESSURE_DOSE_STEEPNESS) < 1e-9, "{q:?}");
    let l = LahaParams::fit(&s, LAHA_PERFUSION_FLOOR_MMHG).unwrap();
    println!("laha fit: {l:?}");
    assert!(rel(l.exposure_50_min, LAHA_E50_MIN) < 1e-9, "{l:?}");
    assert!(rel(l.steepness, LAHA_STEEPNESS) < 1e-9, "{l:?}");
}

/// The fit is a maximum: the log-likelihood's gradient vanishes there.
#[test]
fn fit_is_a_stationary_point_of_the_likelihood() {
    let pts = [(300.0, 1, 6), (450.0, 5, 6), (600.0, 6, 6)];
    let (x50, k) = fit_log_logistic(&pts).unwrap();
    let (mut g0, mut g1) = (0.0, 0.0);
    for (x, kk, n) in pts {
        let p = log_logistic(x, x50, k);
        g0 += kk as f64 - n as f64 * p;
        g1 += (kk as f64 - n as f64 * p) * f64::ln(x);
    }
    assert!(g0.abs() < 1e-9 && g1.abs() < 1e-8, "{g0} {g1}");
    // Separable counts have no finite maximum: an error, not a panic.
    assert!(fit_log_logistic(&[(1.0, 0, 6), (2.0, 6, 6)]).is_err());
    assert!(fit_log_logistic(&[(-1.0, 0, 6)]).is_err());
}

#[test]
fn perfusion_wrapper_reproduces_ischaemia_exactly() {
    let s = studies();
    for sc in s.conditions() {
        let c = sc.condition;
        let Some(p) = c.pressure_mmhg else { continue };
        let sched = c.schedule_pa(p);
        let params = IschaemiaParams {
            mean_arterial_mmhg: c.mean_arterial_mmhg,
            ..IschaemiaParams::default()
        };
        let mut state = IschaemiaState::new();
        for &x in &sched {
            state.advance(&params, x, STUDY_STEP_S);
        }
        let got = HarmModel::Perfusion
            .predict(&sched, c.mean_arterial_mmhg, STUDY_STEP_S)
            .unwrap();
        assert_eq!(got.infarct_probability, state.infarct_probability(&params));
        // The flow is the mean over the retracted steps: equal to the
        // constant flow up to the rounding of the sum.
        let f = got.flow_fraction.unwrap();
        assert!(rel(f, flow_fraction(&params, sched[0])) < 1e-12, "{f}");
    }
    // The module's own figures: 15 min at MAP 50, 1/6 and 5/6.
    let p = |mmhg: f64| {
        HarmModel::Perfusion
            .predict(&vec![mmhg * PA_PER_MMHG; 900], 50.0, 1.0)
            .unwrap()
            .infarct_probability
    };
    assert!((p(20.0) - 1.0 / 6.0).abs() < 2e-3, "{}", p(20.0));
    assert!((p(30.0) - 5.0 / 6.0).abs() < 2e-3, "{}", p(30.0));
    assert!((p(40.0) - 0.951).abs() < 2e-3, "{}", p(40.0));
}

#[test]
fn every_model_agrees_with_its_infarct_calibration_arms() {
    // Two constants for three arms: the binomial rule, not an exact fit.
    let s = studies();
    for model in HarmModel::ALL {
        for id in DOSE_CALIBRATION {
            let row = score(model, s.condition(id).unwrap()).unwrap();
            assert!(row.calibration);
            assert_eq!(row.verdict, Verdict::Agrees, "{} on {id}", model.name());
        }
    }
    // Near the counts: 1/6, 5/6, 6/6 within 0.2 (six animals an arm).
    for model in [HarmModel::PressureDose, HarmModel::Laha] {
        for (p, want) in [(20.0, 1.0 / 6.0), (30.0, 5.0 / 6.0), (40.0, 1.0)] {
            let got = model
                .predict(&vec![p * PA_PER_MMHG; 900], 50.0, 1.0)
                .unwrap()
                .infarct_probability;
            assert!((got - want).abs() < 0.2, "{} at {p}: {got}", model.name());
        }
    }
}

#[test]
fn step_size_does_not_change_the_dose_models() {
    for model in HarmModel::ALL {
        let fine = model
            .predict(&vec![30.0 * PA_PER_MMHG; 9000], 50.0, 0.1)
            .unwrap();
        let coarse = model
            .predict(&[30.0 * PA_PER_MMHG; 15], 50.0, 60.0)
            .unwrap();
        assert!(
            (fine.infarct_probability - coarse.infarct_probability).abs() < 1e-9,
            "{}",
            model.name()
        );
    }
}

#[test]
fn intermittent_schedule_has_the_stated_shape() {
    let s = studies();
    let c = s
        .condition("y1983-intermittent-over-continuous")
        .unwrap()
        .condition;
    let sched = c.schedule_pa(20.0);
    let on = sched.iter().filter(|&&p| p > 0.0).count();
    assert_eq!(on, 3600);
    assert_eq!(sched.len(), 3600 + 11 * 60);
    assert_eq!(c.continuous().schedule_pa(20.0).len(), 3600);
}

#[test]
fn bad_inputs_are_errors_not_panics() {
    for model in HarmModel::ALL {
        assert!(model.predict(&[1.0], 50.0, 0.0).is_err());
        assert!(model.predict(&[1.0], f64::NAN, 1.0).is_err());
        let e = model.predict(&[1.0, f64::NAN], 50.0, 1.0).unwrap_err();
        assert!(e.to_string().contains("pressure_pa[1]"), "{e}");
        assert_eq!(
            model.predict(&[], 50.0, 1.0).unwrap().infarct_probability,
            0.0
        );
        assert!(model.predict(&[-5.0, 1e7], 50.0, 1.0).is_ok());
    }
    assert!(HarmModel::from_name("nope").is_err());
    for m in HarmModel::ALL {
        assert_eq!(HarmModel::from_name(m.name()).unwrap(), m);
    }
}

#[test]
fn loader_rejects_bad_values_naming_file_field_and_value() {
    let cases = [
        (
            "pressure_mmhg = 20.0",
            "pressure_mmhg = -3.0",
            "pressure_mmhg",
            "-3",
        ),
        (
            "duration_min = 15.0",
            "duration_min = nan",
            "duration_min",
            "NaN",
        ),
        ("k = 1, n = 6", "k = 7, n = 6", "outcome.k", "7"),
        (
            "mean_arterial_mmhg = 50.0",
            "mean_arterial_mmhg = 0.0",
            "mean_arterial_mmhg",
            "0",
        ),
        (
            "verified = \"abstract\"",
            "verified = \"maybe\"",
            "verified",
            "maybe",
        ),
        (
            "lo = 1.3333, hi = 2.5",
            "lo = 3.0, hi = 2.5",
            "outcome.hi",
            "2.5",
        ),
        ("on_min = 5.0", "on_min = 0.0", "intermittent.on_min", "0"),
    ];
    for (from, to, field, value) in cases {
        let text = BUNDLED_STUDIES.replacen(from, to, 1);
        assert_ne!(text, BUNDLED_STUDIES, "{from}");
        let e = Studies::parse(&text, "studies.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("studies.toml"), "{e}");
        assert!(e.contains(field), "{field}: {e}");
        assert!(e.contains(value), "{value}: {e}");
    }
    let long = BUNDLED_STUDIES.replacen("off_min = 1.0", "off_min = 1000.0", 1);
    let e = Studies::parse(&long, "studies.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("intermittent.off_min") && e.contains("1000"),
        "{e}"
    );
    let dup = BUNDLED_STUDIES.replacen(
        "id = \"rd1985-30mmhg-15min\"",
        "id = \"rd1985-20mmhg-15min\"",
        1,
    );
    let e = Studies::parse(&dup, "studies.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("duplicate") && e.contains("rd1985-20mmhg-15min"),
        "{e}"
    );
    let e = Studies::load(Path::new("/nonexistent/harm.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("/nonexistent/harm.toml"), "{e}");
}

/// Random byte mutations of the studies' file never panic the loader,
/// and a file that still loads scores without panicking.
#[test]
fn fuzz_mutations_never_panic() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(40);
    let base = BUNDLED_STUDIES.as_bytes();
    let alphabet = b"0123456789.-+eE=\"[]{},\n #_abcnfi";
    let mut loaded = 0;
    for i in 0..3000 {
        let mut bytes = base.to_vec();
        for _ in 0..rng.random_range(1..6) {
            let at = rng.random_range(0..bytes.len());
            let c = alphabet[rng.random_range(0..alphabet.len())];
            match rng.random_range(0..3) {
                0 => bytes[at] = c,
                1 => {
                    bytes.remove(at);
                }
                _ => bytes.insert(at, c),
            }
        }
        let text = String::from_utf8_lossy(&bytes);
        if let Ok(s) = Studies::parse(&text, "fuzz.toml") {
            loaded += 1;
            // Scoring is slow (ratio searches); score a sample.
            if i % 100 == 0 {
                let _ = validation_table_of(&s);
            }
        }
    }
    println!("{loaded} of 3000 mutants still loaded");
}

#[test]
fn validation_table_covers_every_model_and_condition() {
    let s = studies();
    let rows = validation_table_of(&s).unwrap();
    assert_eq!(rows.len(), 3 * s.conditions().len());
    for r in &rows {
        assert_eq!(
            r.calibration,
            r.model.calibration().contains(&r.condition_id.as_str())
        );
        if let Some(v) = r.predicted {
            assert!(v.is_finite());
        }
    }
    println!("{}", render_validation_markdown(&rows));
}

#[test]
fn page_tables_are_the_rendered_ones() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/harm_models.md");
    let page = std::fs::read_to_string(&path).expect("docs/harm_models.md");
    for (name, body) in render_page_blocks().unwrap() {
        let got = block(&page, name).unwrap_or_else(|| panic!("block {name} missing"));
        assert!(
            got == body,
            "docs/harm_models.md block `{name}` differs from the rendered one: run \
             `cargo test --release --no-default-features --lib ischaemia::models -- --ignored write_page`"
        );
    }
}

/// Writes the generated blocks into `docs/harm_models.md`.
#[test]
#[ignore]
fn write_page() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/harm_models.md");
    let mut page = std::fs::read_to_string(&path).expect("docs/harm_models.md");
    for (name, body) in render_page_blocks().unwrap() {
        page = replace_block(&page, name, &body).unwrap_or_else(|| panic!("markers of {name}"));
    }
    std::fs::write(&path, page).unwrap();
}
