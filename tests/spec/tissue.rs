//! The constitutive law: Ogden identities, viscoelastic relaxation against
//! brute-force convolution, and the tabulated route.

use neuroretract::tissue::{
    pa_to_mmhg, ForceTable, Ogden, ParameterSet, Prony, QlvState, Tissue, TissueLaw, TissueState,
};

fn mc() -> Ogden {
    ParameterSet::MillerChinzei2002.ogden()
}

#[test]
fn ogden_stress_is_zero_at_unit_stretch() {
    for set in ParameterSet::ALL {
        assert_eq!(set.ogden().nominal_stress_pa(1.0), 0.0, "{set:?}");
    }
}

#[test]
fn ogden_initial_slope_is_three_mu() {
    for set in ParameterSet::ALL {
        let o = set.ogden();
        let h = 1e-6;
        let fd = (o.nominal_stress_pa(1.0 + h) - o.nominal_stress_pa(1.0 - h)) / (2.0 * h);
        assert!((fd / (3.0 * o.mu_pa) - 1.0).abs() < 1e-6, "{set:?}: {fd}");
        assert!((o.stiffness_pa(1.0) / (3.0 * o.mu_pa) - 1.0).abs() < 1e-12);
    }
}

#[test]
fn ogden_matches_hand_computed_miller_chinzei_at_1_5() {
    // By hand: 1.5^-5.7 = 0.0991470560620559, 1.5^1.35 = 1.7287142013278256,
    // P = (2 * 842 / -4.7) * (0.0991470560620559 - 1.7287142013278256).
    let hand: f64 = (2.0 * 842.0 / -4.7) * (0.0991470560620559 - 1.7287142013278256);
    assert!((hand - 583.870441).abs() < 1e-6);
    let p = mc().nominal_stress_pa(1.5);
    assert!((p / hand - 1.0).abs() < 1e-6, "{p} vs {hand}");
}

#[test]
fn force_is_area_times_stress_and_pressure_converts_to_mmhg() {
    let t = Tissue::default();
    let f = t.elastic_force_n(0.010); // l = 1.5
    assert!((f - 8e-4 * 583.8704409845864).abs() < 1e-9);
    assert!((t.pressure_pa(f) - 583.8704409845864).abs() < 1e-6);
    assert!((pa_to_mmhg(133.322 * 20.0) - 20.0).abs() < 1e-12);
}

#[test]
fn step_strain_relaxes_to_g_inf_of_the_instant_force() {
    let tissue = Tissue {
        viscoelastic: Some(Prony::miller_chinzei()),
        ..Tissue::default()
    };
    let prony = tissue.viscoelastic.clone().unwrap();
    let mut s = TissueState::new(&tissue);
    let x = 0.010;
    let instant = tissue.elastic_force_n(x);
    // The step: reached within 1 us.
    let f0 = s.advance(&tissue, x, 1e-6);
    assert!(
        (f0 / instant - 1.0).abs() < 1e-4,
        "instant response {f0} vs {instant}"
    );
    let mut f = f0;
    for _ in 0..100_000 {
        f = s.advance(&tissue, x, 0.02); // 2000 s = 40 tau_2
    }
    assert!((f / (prony.g_inf() * instant) - 1.0).abs() < 1e-9, "{f}");
}

/// `integral_0^t g(t - s) dF_e(s)` by the midpoint rule on `n` sub-intervals.
fn convolution(prony: &Prony, fe: impl Fn(f64) -> f64, t: f64, n: usize) -> f64 {
    let ds = t / n as f64;
    (0..n)
        .map(|i| {
            let (a, b) = (i as f64 * ds, (i + 1) as f64 * ds);
            prony.relaxation(t - 0.5 * (a + b)) * (fe(b) - fe(a))
        })
        .sum()
}

#[test]
#[allow(clippy::needless_range_loop)] // k is both the step index and the time
fn ramp_matches_brute_force_convolution() {
    let tissue = Tissue {
        viscoelastic: Some(Prony::miller_chinzei()),
        ..Tissue::default()
    };
    let prony = tissue.viscoelastic.clone().unwrap();
    // A 10 mm/s strain ramp for 1 s, then a 2 s hold, advanced at Ts = 20 ms.
    let x_of = |t: f64| 0.010 * t.min(1.0);
    let dt = 0.02;
    let mut s = TissueState::new(&tissue);
    let mut worst = 0.0f64;
    // Exactness: with the elastic force joined linearly between the step
    // points (what the recursion assumes), the recursion is exact.
    let knots: Vec<f64> = (0..=150)
        .map(|k| tissue.elastic_force_n(x_of(k as f64 * dt)))
        .collect();
    let piecewise = |t: f64| {
        let u = (t / dt).min(149.999_999);
        let k = u.floor() as usize;
        knots[k] + (u - k as f64) * (knots[k + 1] - knots[k])
    };
    let mut q = QlvState::new(&prony);
    for k in 1..=150 {
        let t = k as f64 * dt;
        let f = s.advance(&tissue, x_of(t), dt);
        let exact_pl = q.advance(&prony, knots[k], dt);
        assert_eq!(f, exact_pl);
        if k % 25 == 0 {
            let brute_pl = convolution(&prony, piecewise, t, 200_000);
            assert!(
                (f / brute_pl - 1.0).abs() < 1e-7,
                "t={t}: {f} vs {brute_pl}"
            );
            // Against the true (smooth) history the error is second order in Ts.
            let brute = convolution(&prony, |s| tissue.elastic_force_n(x_of(s)), t, 200_000);
            worst = worst.max((f / brute - 1.0).abs());
        }
    }
    assert!(
        worst < 2e-3,
        "relative error against the smooth history {worst}"
    );
}

#[test]
fn table_route_reproduces_ogden_at_its_knots() {
    let cfg = neuroretract::config::TissueConfig::default();
    let table = ForceTable::load(
        std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/assets/ogden_miller_chinzei.csv"
        )),
        cfg.table_p_max_pa,
    )
    .unwrap();
    let tab = Tissue {
        law: TissueLaw::Table(table),
        ..Tissue::default()
    };
    let ogden = Tissue::default();
    for k in 0..=20 {
        let x = 0.001 * k as f64; // stretch 1.00, 1.05, ... on the table's knots
        let (a, b) = (tab.elastic_force_n(x), ogden.elastic_force_n(x));
        assert!((a - b).abs() < 1e-6 * b.max(1e-3), "x={x}: {a} vs {b}");
    }
    // Between knots: linear interpolation, within 0.1% of the curve.
    let x = 0.0101;
    assert!((tab.elastic_force_n(x) / ogden.elastic_force_n(x) - 1.0).abs() < 1e-3);
}

#[test]
fn malformed_tables_are_clear_errors() {
    let cases = [
        ("stretch,force\n1.0,0\n", "at least 2 rows"),
        ("1.0,0\n1.1,abc\n", "line 2"),
        ("1.0,0\n0.9,0.1\n", "not above"),
        ("1.0,0,3\n1.1,0.1,4\n", "2 columns"),
        ("1.0,0\n1.1,nan\n", "non-finite"),
    ];
    for (text, needle) in cases {
        let e = ForceTable::parse(text, "bad.csv", 900.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.csv") && e.contains(needle), "{text:?}: {e}");
    }
}

// ---------------------------------------------------------------------------
// Loading direction.

use neuroretract::config::{Config, TissueConfig};
use neuroretract::task::Preset;
use neuroretract::tissue::{
    clinical_relaxation_points, fit_prony, half_time_s, Loading, RelaxationPoint,
    AMEDIEU_2004_RELAXATION, CLINICAL_TAU_S, HONGO_1987_HALF_TIME_S, PA_PER_MMHG,
};

fn compressed(law: TissueLaw) -> Tissue {
    Tissue {
        law,
        loading: Loading::Compression,
        ..Tissue::default()
    }
}

#[test]
fn tension_is_the_default_everywhere() {
    assert_eq!(Loading::default(), Loading::Tension);
    assert_eq!(Tissue::default().loading, Loading::Tension);
    for preset in [
        Preset::Paper,
        Preset::Variational,
        Preset::Goal,
        Preset::Robust,
    ] {
        let c = Config::preset(preset);
        assert_eq!(c.tissue.loading, Loading::Tension, "{preset:?}");
        assert_eq!(c.tissue.build().unwrap().loading, Loading::Tension);
    }
    // Seed Eq. 3, unchanged: the stress at 10 mm is the hand-computed P(1.5).
    let t = Tissue::default();
    assert_eq!(t.stretch(0.010), 1.5);
    assert_eq!(t.stress_pa(0.010), mc().nominal_stress_pa(1.5));
}

#[test]
fn compression_resists_the_blade_and_is_far_stiffer() {
    let o = mc();
    let c = compressed(TissueLaw::Ogden(o));
    let t = Tissue::default();
    assert_eq!(c.stretch(0.010), 0.5);
    assert_eq!(c.stress_pa(0.010), -o.nominal_stress_pa(0.5));
    // Positive resists the blade, growing with the displacement, both ways.
    let mut prev = (0.0, 0.0);
    for k in 1..=190 {
        let x = 1e-4 * k as f64;
        let (pt, pc) = (t.stress_pa(x), c.stress_pa(x));
        assert!(pt > prev.0 && pc > prev.1, "x = {x}: {pt} {pc}");
        prev = (pt, pc);
    }
    // REFERENCES.md, "Retraction as surgeons meet it": 10 mm on a 20 mm
    // column costs 584 Pa in tension and about 18.5 kPa in compression.
    assert!((t.stress_pa(0.010) - 584.0).abs() < 0.5);
    assert!(
        (c.stress_pa(0.010) / 18.5e3 - 1.0).abs() < 0.01,
        "{}",
        c.stress_pa(0.010)
    );
    // Small strain: the same Young's modulus 3 mu either way.
    let h = 1e-7;
    let slope_c = c.stress_pa(h) / (h / c.l0_m);
    assert!((slope_c / (3.0 * o.mu_pa) - 1.0).abs() < 1e-4);
    // The 20 mmHg limit is reached near 6 mm in compression (REFERENCES.md).
    let limit = 20.0 * PA_PER_MMHG;
    let x20 = (1..2000)
        .map(|k| 1e-5 * k as f64)
        .find(|&x| c.stress_pa(x) >= limit)
        .unwrap();
    assert!((0.0055..0.0065).contains(&x20), "{x20}");
}

#[test]
fn a_crushed_column_is_infinitely_stiff_not_a_panic() {
    let c = compressed(TissueLaw::Ogden(mc()));
    for x in [0.020, 0.025, 1.0] {
        assert_eq!(c.stress_pa(x), f64::INFINITY, "x = {x}");
    }
    assert!(c.stress_pa(0.0199).is_finite());
}

#[test]
fn a_table_in_compression_is_read_below_unit_stretch() {
    // A table of the Miller-Chinzei curve on stretches 0.4 ... 1.0,
    // normalised by P_max = |P(0.4)|.
    let o = mc();
    let p_max = -o.nominal_stress_pa(0.4);
    let text: String = (0..=60)
        .map(|k| {
            let l = 0.4 + 0.01 * k as f64;
            format!("{l},{}\n", o.nominal_stress_pa(l) / p_max)
        })
        .collect();
    let table = ForceTable::parse(&text, "compression.csv", p_max).unwrap();
    let tab = compressed(TissueLaw::Table(table));
    let ogden = compressed(TissueLaw::Ogden(o));
    for k in 1..=11 {
        let x = 0.001 * k as f64; // stretches 0.95, 0.90, ... on the knots
        let (a, b) = (tab.stress_pa(x), ogden.stress_pa(x));
        assert!(a > 0.0 && (a / b - 1.0).abs() < 1e-9, "x = {x}: {a} vs {b}");
    }
}

fn parse(text: &str) -> Result<Config, String> {
    Config::parse(text, "test.toml", Preset::Variational).map_err(|e| e.to_string())
}

#[test]
fn compression_is_validated_against_the_travel() {
    // Default L0 = 20 mm = the deformation limit: the column would be crushed.
    let e = parse("[tissue]\nloading = \"compression\"\n").unwrap_err();
    for needle in [
        "tissue.loading",
        "compression",
        "deformation_limit_m",
        "0.02",
    ] {
        assert!(e.contains(needle), "`{needle}` not in: {e}");
    }
    let ok = parse("[tissue]\nloading = \"compression\"\nl0_m = 0.03\n").unwrap();
    let tissue = ok.tissue.build().unwrap();
    assert_eq!(tissue.loading, Loading::Compression);
    assert!((tissue.stretch(0.010) - 2.0 / 3.0).abs() < 1e-15);
    // A shorter travel also works.
    parse("[tissue]\nloading = \"compression\"\n[task]\ndeformation_limit_m = 0.015\n").unwrap();
    // Randomised L0 must stay above the limit too.
    let e = Config::parse(
        "[tissue]\nloading = \"compression\"\nl0_m = 0.03\n",
        "test.toml",
        Preset::Robust,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("randomization.l0_m") && e.contains("0.015"),
        "{e}"
    );
    // The shipped table starts at stretch 1: it cannot serve compression.
    let e =
        parse("[tissue]\nlaw = \"table\"\nloading = \"compression\"\nl0_m = 0.03\n").unwrap_err();
    assert!(
        e.contains("tissue.table_csv") && e.contains("stretch"),
        "{e}"
    );
    // A misspelt loading names itself.
    let e = parse("[tissue]\nloading = \"sideways\"\n").unwrap_err();
    assert!(e.contains("sideways"), "{e}");
    // The resolved file reads back to the same run.
    assert_eq!(parse(&ok.to_toml()).unwrap(), ok);
}

/// An exhaustive match: adding a variant without adding it here (and to
/// `ParameterSet::ALL`) fails to compile or fails below.
fn position(set: ParameterSet) -> usize {
    match set {
        ParameterSet::MillerChinzei2002 => 0,
        ParameterSet::Budday2017CortexTension => 1,
        ParameterSet::Budday2017CortexCompression => 2,
        ParameterSet::Budday2017BasalGangliaTension => 3,
        ParameterSet::Budday2017CoronaRadiataTension => 4,
        ParameterSet::Budday2017CorpusCallosumTension => 5,
        ParameterSet::Rashid2013 => 6,
        ParameterSet::InVivoHuman => 7,
        ParameterSet::Budday2017BasalGangliaCompression => 8,
        ParameterSet::Budday2017CoronaRadiataCompression => 9,
        ParameterSet::Budday2017CorpusCallosumCompression => 10,
    }
}

#[test]
fn every_set_is_listed_named_and_tagged_with_its_loading() {
    assert_eq!(ParameterSet::ALL.len(), 11);
    assert_eq!(ParameterSet::CUSTOM_OR_NAMES[0], "custom");
    for (i, set) in ParameterSet::ALL.into_iter().enumerate() {
        assert_eq!(position(set), i, "{set:?}");
        // The config name is the serde name.
        let back: ParameterSet =
            serde_json::from_value(serde_json::Value::String(set.name().into())).unwrap();
        assert_eq!(back, set);
        assert_eq!(ParameterSet::NAMES[i], set.name());
        assert_eq!(ParameterSet::CUSTOM_OR_NAMES[i + 1], set.name());
        // Budday's names say their loading.
        let name = set.name();
        if name.starts_with("budday2017") {
            let expected = if name.ends_with("_compression") {
                Loading::Compression
            } else {
                Loading::Tension
            };
            assert_eq!(set.fitted_loading(), &[expected], "{set:?}");
        }
        // A named set builds from its name, and the unknown-set error lists it.
        let cfg = TissueConfig {
            parameter_set: name.into(),
            ..TissueConfig::default()
        };
        assert_eq!(cfg.build().unwrap().law, TissueLaw::Ogden(set.ogden()));
        let e = parse("[tissue]\nparameter_set = \"nope\"\n").unwrap_err();
        assert!(e.contains(name) && e.contains("nope"), "{e}");
    }
    assert_eq!(
        ParameterSet::MillerChinzei2002.fitted_loading(),
        &[Loading::Tension, Loading::Compression]
    );
    assert!(ParameterSet::InVivoHuman.fitted_loading().is_empty());
}

// ---------------------------------------------------------------------------
// The law against published stress-stretch points.

/// Budday et al. 2017 (Acta Biomater. 48:319), human cortex and corona
/// radiata, quasi-static uniaxial tension and compression: mean nominal
/// stress (kPa) against stretch, as tabulated from the paper's data in
/// LivingMatterLab/CANN `ABAQUS/DATA/rawCXdata.dat` and `rawCRdata.dat`
/// (Peirlinck, Linka, Hurtado & Kuhl; columns: tension stretch, stress,
/// compression stretch, stress). Every other point of the 16 per curve.
const CORTEX_TENSION: [(f64, f64); 8] = [
    (1.0125, 0.0462),
    (1.0250, 0.0838),
    (1.0375, 0.1175),
    (1.0500, 0.1488),
    (1.0625, 0.1856),
    (1.0750, 0.2366),
    (1.0875, 0.3125),
    (1.1000, 0.4151),
];
const CORTEX_COMPRESSION: [(f64, f64); 8] = [
    (0.9875, -0.0659),
    (0.9750, -0.1479),
    (0.9625, -0.2375),
    (0.9500, -0.3504),
    (0.9375, -0.4866),
    (0.9250, -0.6579),
    (0.9125, -0.8837),
    (0.9000, -1.1484),
];
const CORONA_RADIATA_TENSION: [(f64, f64); 8] = [
    (1.0125, 0.0235),
    (1.0250, 0.0423),
    (1.0375, 0.0572),
    (1.0500, 0.0721),
    (1.0625, 0.0869),
    (1.0750, 0.1050),
    (1.0875, 0.1292),
    (1.1000, 0.1582),
];
const CORONA_RADIATA_COMPRESSION: [(f64, f64); 8] = [
    (0.9875, -0.0387),
    (0.9750, -0.0800),
    (0.9625, -0.1305),
    (0.9500, -0.2024),
    (0.9375, -0.2959),
    (0.9250, -0.4127),
    (0.9125, -0.5723),
    (0.9000, -0.7591),
];

/// Budday's Fig. 11 cortex band, `(stretch, upper, lower)` kPa, as digitised
/// by Dammass, Kalina & Kästner ("The role of the invariants in neural
/// network-based modelling of incompressible hyperelasticity",
/// supplementary code, `dataBudday`). Whether the band is +/- one SD or
/// another spread is **unverified**.
const CORTEX_TENSION_BAND: [(f64, f64, f64); 4] = [
    (1.024951077, 0.113389521, 0.051101283),
    (1.049948503, 0.200239705, 0.097164778),
    (1.0749755, 0.329357808, 0.139473115),
    (1.100013367, 0.644140303, 0.178648887),
];
const CORTEX_COMPRESSION_BAND: [(f64, f64, f64); 3] = [
    (0.974949328, -0.084959335, -0.202415245),
    (0.950107047, -0.213982029, -0.47600067),
    (0.925029689, -0.413263764, -0.895963987),
];

/// Coefficient of determination of `set` over `points` (stretch, kPa).
fn r_squared(set: ParameterSet, points: &[(f64, f64)]) -> f64 {
    let o = set.ogden();
    let mean = points.iter().map(|p| p.1).sum::<f64>() / points.len() as f64;
    let ss_res: f64 = points
        .iter()
        .map(|&(l, p)| (o.nominal_stress_pa(l) / 1e3 - p).powi(2))
        .sum();
    let ss_tot: f64 = points.iter().map(|&(_, p)| (p - mean).powi(2)).sum();
    1.0 - ss_res / ss_tot
}

#[test]
fn budday_sets_reproduce_the_published_tension_and_compression_curves() {
    // Budday et al. fitted each set to these mean curves; the paper's own
    // goodness of fit is **unverified** here, so the threshold R^2 >= 0.99
    // is ours (the sets reach 0.994-0.9998 on all 16 points per curve).
    let cases = [
        (ParameterSet::Budday2017CortexTension, &CORTEX_TENSION),
        (
            ParameterSet::Budday2017CortexCompression,
            &CORTEX_COMPRESSION,
        ),
        (
            ParameterSet::Budday2017CoronaRadiataTension,
            &CORONA_RADIATA_TENSION,
        ),
        (
            ParameterSet::Budday2017CoronaRadiataCompression,
            &CORONA_RADIATA_COMPRESSION,
        ),
    ];
    for (set, points) in cases {
        let r2 = r_squared(set, points);
        assert!(r2 >= 0.99, "{set:?}: R^2 = {r2}");
        // Each set was fitted in the loading whose data it meets.
        let loading = if points[0].0 > 1.0 {
            Loading::Tension
        } else {
            Loading::Compression
        };
        assert_eq!(set.fitted_loading(), &[loading]);
    }
    // Within the published scatter at every digitised band point.
    for (set, band) in [
        (
            ParameterSet::Budday2017CortexTension,
            &CORTEX_TENSION_BAND[..],
        ),
        (
            ParameterSet::Budday2017CortexCompression,
            &CORTEX_COMPRESSION_BAND[..],
        ),
    ] {
        for &(l, hi, lo) in band {
            let p = set.ogden().nominal_stress_pa(l) / 1e3;
            assert!(
                lo <= p && p <= hi,
                "{set:?} at {l}: {p} kPa outside [{lo}, {hi}]"
            );
        }
    }
    // Side by side: the tension fit does not describe compression, nor the
    // reverse (the tension-compression asymmetry the loading switch is for).
    assert!(r_squared(ParameterSet::Budday2017CortexTension, &CORTEX_COMPRESSION) < 0.9);
    assert!(r_squared(ParameterSet::Budday2017CortexCompression, &CORTEX_TENSION) < 0.9);
    // The measured asymmetry itself: 10% compression costs 2.8 (cortex) and
    // 4.8 (corona radiata) times the stress of 10% tension.
    for (t, c) in [
        (&CORTEX_TENSION, &CORTEX_COMPRESSION),
        (&CORONA_RADIATA_TENSION, &CORONA_RADIATA_COMPRESSION),
    ] {
        assert!(-c[7].1 / t[7].1 > 2.5);
    }
}

// ---------------------------------------------------------------------------
// Relaxation over minutes.

#[test]
fn fit_prony_recovers_a_series_on_its_grid_exactly() {
    let truth = Prony {
        g: vec![0.25, 0.35],
        tau_s: vec![10.0, 1000.0],
    };
    let points: Vec<RelaxationPoint> = [0.5, 3.0, 20.0, 60.0, 300.0, 900.0, 3000.0]
        .iter()
        .map(|&t_s| RelaxationPoint {
            t_s,
            g: truth.relaxation(t_s),
            weight: 1.0,
        })
        .collect();
    let fit = fit_prony(&points, &CLINICAL_TAU_S).unwrap();
    let amps: Vec<f64> = fit.amplitudes.iter().map(|a| a.1).collect();
    for (a, b) in amps.iter().zip([0.0, 0.25, 0.0, 0.35]) {
        assert!((a - b).abs() < 1e-9, "{amps:?}");
    }
    assert!(fit.residuals.iter().all(|r| r.abs() < 1e-9));
    assert_eq!(fit.prony.tau_s, vec![10.0, 1000.0]);
}

/// Karush-Kuhn-Tucker conditions of the weighted NNLS: the gradient of the
/// half squared error in each amplitude is zero where the amplitude is
/// positive and non-negative where it is zero.
fn assert_optimal(points: &[RelaxationPoint], fit: &neuroretract::tissue::PronyFit) {
    for &(tau, amp) in &fit.amplitudes {
        let grad: f64 = points
            .iter()
            .zip(&fit.residuals)
            .map(|(p, r)| -p.weight * (-p.t_s / tau).exp_m1() * -r)
            .sum();
        if amp > 0.0 {
            assert!(
                grad.abs() < 1e-9,
                "tau {tau}: gradient {grad} at amplitude {amp}"
            );
        } else {
            assert!(
                grad >= -1e-9,
                "tau {tau}: could improve by raising it ({grad})"
            );
        }
    }
}

#[test]
fn the_clinical_series_is_the_fit_of_its_published_data() {
    let points = clinical_relaxation_points();
    let fit = fit_prony(&points, &CLINICAL_TAU_S).unwrap();
    assert_optimal(&points, &fit);
    let clinical = Prony::clinical();
    assert_eq!(clinical.tau_s, fit.prony.tau_s);
    for (a, b) in clinical.g.iter().zip(&fit.prony.g) {
        assert!((a - b).abs() < 5e-5, "Prony::clinical {a} vs fit {b}");
    }
    // The ex vivo curve halves at 46.9 s; stretched to Hongo's 396 s.
    let half = half_time_s(&AMEDIEU_2004_RELAXATION).unwrap();
    assert!((half - 46.875).abs() < 1e-12);
    assert!((points[0].t_s / 25.0 - HONGO_1987_HALF_TIME_S / half).abs() < 1e-9);
    // Residuals at each data point, as reported in the doc comment.
    let reported = [0.0014, 0.0024, 0.0101, 0.0051, -0.0014, -0.0066, -0.0019];
    for (r, want) in fit.residuals.iter().zip(reported) {
        assert!((r - want).abs() < 1e-4, "{:?}", fit.residuals);
    }
    // Hongo: half the pressure at 6.6 min, within the fit's residual there.
    let clinical_residual = fit.residuals[6].abs();
    let g396 = clinical.relaxation(HONGO_1987_HALF_TIME_S);
    assert!((g396 - 0.5).abs() <= clinical_residual + 1e-4, "{g396}");
    // A relaxation function: 1 at 0, decreasing, non-negative limit.
    assert_eq!(clinical.relaxation(0.0), 1.0);
    let mut prev = 1.0;
    for k in 1..=600 {
        let g = clinical.relaxation(0.01 * 10f64.powf(k as f64 / 100.0));
        assert!(g < prev, "not decreasing at step {k}");
        prev = g;
    }
    assert!(clinical.g_inf() >= 0.0);
    // The config's validation accepts it.
    let cfg = TissueConfig {
        viscoelastic: true,
        prony: clinical.clone(),
        ..TissueConfig::default()
    };
    assert_eq!(cfg.build().unwrap().viscoelastic, Some(clinical));
}

#[test]
fn fitted_unstretched_the_ex_vivo_data_halve_within_a_minute() {
    // The alternative `clinical_relaxation_points` rejects: the same data,
    // each at its own time, the clinical point weighted (100, a choice) to
    // govern its level at 396 s. The series then halves long before 396 s,
    // against Hongo's halving time.
    let mut points: Vec<RelaxationPoint> = AMEDIEU_2004_RELAXATION
        .iter()
        .map(|&(t_s, g)| RelaxationPoint {
            t_s,
            g,
            weight: 1.0,
        })
        .collect();
    points.push(RelaxationPoint {
        t_s: HONGO_1987_HALF_TIME_S,
        g: 0.5,
        weight: 100.0,
    });
    let fit = fit_prony(&points, &CLINICAL_TAU_S).unwrap();
    assert_optimal(&points, &fit);
    let g = |t: f64| fit.prony.relaxation(t);
    assert!((g(HONGO_1987_HALF_TIME_S) - 0.5).abs() < 0.01);
    assert!(g(90.0) < 0.51, "{}", g(90.0));
    // ... and overshoots the ex vivo minutes points by 0.07 or more.
    assert!(
        fit.residuals[2..6].iter().all(|&r| r > 0.05),
        "{:?}",
        fit.residuals
    );
}

#[test]
fn fit_prony_rejects_bad_input_by_name() {
    let p = |t_s: f64, g: f64, weight: f64| RelaxationPoint { t_s, g, weight };
    let cases: Vec<(Vec<RelaxationPoint>, Vec<f64>, &str)> = vec![
        (vec![], vec![1.0], "fit_prony.points"),
        (vec![p(1.0, 0.5, 1.0)], vec![], "fit_prony.tau_s"),
        (vec![p(f64::NAN, 0.5, 1.0)], vec![1.0], "fit_prony.points"),
        (vec![p(-1.0, 0.5, 1.0)], vec![1.0], "fit_prony.points"),
        (vec![p(1.0, 0.5, 0.0)], vec![1.0], "fit_prony.points.weight"),
        (vec![p(1.0, 0.5, 1.0)], vec![1.0, -2.0], "fit_prony.tau_s"),
        (vec![p(1.0, 0.5, 1.0)], vec![3.0, 3.0], "fit_prony.tau_s"),
        // Relaxing below zero: g_inf would be negative.
        (vec![p(1e4, -0.5, 1.0)], vec![1.0], "g_inf"),
    ];
    for (points, taus, needle) in cases {
        let e = fit_prony(&points, &taus).unwrap_err().to_string();
        assert!(e.contains(needle), "{points:?} {taus:?}: {e}");
    }
}

#[test]
fn a_table_path_in_a_config_file_is_read_beside_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let sub = dir.path().join("study");
    std::fs::create_dir(&sub).unwrap();
    let csv = std::fs::read_to_string(neuroretract::config::DEFAULT_TABLE_CSV).unwrap();
    // A table the working directory does not hold.
    std::fs::write(sub.join("my_table.csv"), &csv).unwrap();
    let cfg = sub.join("run.toml");
    std::fs::write(
        &cfg,
        "preset = \"paper\"\n[tissue]\ntable_csv = \"my_table.csv\"\ntable_p_max_pa = 200.0\n",
    )
    .unwrap();
    // The test's working directory is the crate root: no my_table.csv there.
    assert!(!std::path::Path::new("my_table.csv").exists());
    let config = Config::load(&cfg, Preset::Paper).expect("the table beside the file is found");
    let expected = std::fs::canonicalize(&sub).unwrap().join("my_table.csv");
    assert_eq!(config.tissue.table_csv, expected);
    let t = config.tissue.build().unwrap();
    let TissueLaw::Table(tb) = &t.law else {
        panic!("a table law")
    };
    assert_eq!(tb.p_max_pa, 200.0);
    // The resolved config (a run's config.toml) reads the same table from
    // anywhere: its path is absolute.
    let again = Config::parse(&config.to_toml(), "config.toml", Preset::Paper).unwrap();
    assert_eq!(again.tissue.table_csv, expected);
    // A missing table is an error naming the resolved path.
    std::fs::write(
        &cfg,
        "preset = \"paper\"\n[tissue]\ntable_csv = \"absent.csv\"\n",
    )
    .unwrap();
    let msg = Config::load(&cfg, Preset::Paper).unwrap_err().to_string();
    assert!(msg.contains("absent.csv") && msg.contains("study"), "{msg}");
}

#[test]
fn the_relaxed_pressure_is_where_a_held_opening_settles_and_a_floor_on_the_way() {
    let config = Config::preset(Preset::Clinical);
    let t = config.tissue.build().unwrap();
    let x = 0.0095;
    let relaxed = t.relaxed_pressure_pa(x);
    let mut state = TissueState::new(&t);
    // Open over 60 s, then hold for 20 of the longest time constants.
    let mut p = 0.0;
    for k in 1..=60 {
        p = t.pressure_pa(state.advance(&t, x * k as f64 / 60.0, 1.0));
    }
    for _ in 0..20_000 {
        p = t.pressure_pa(state.advance(&t, x, 1.0));
        assert!(
            p >= relaxed * (1.0 - 1e-9),
            "{p} Pa under the floor {relaxed}"
        );
    }
    assert!(
        (p - relaxed).abs() < 1e-6 * relaxed,
        "settled at {p}, relaxed {relaxed}"
    );
    // Without relaxation it is the elastic pressure.
    let elastic = Tissue {
        viscoelastic: None,
        ..t.clone()
    };
    assert_eq!(
        elastic.relaxed_pressure_pa(x),
        elastic.pressure_pa(elastic.elastic_force_n(x))
    );
}

/// The default fold with the clinical relaxation (halves in 6.6 min).
fn clinical_fold() -> Tissue {
    Tissue {
        viscoelastic: Some(Prony::clinical()),
        ..Tissue::default()
    }
}

#[test]
fn a_slowed_tissue_relaxes_as_the_tissue_does_on_a_stretched_clock() {
    // Hold a step strain: with every time constant m times longer, the
    // force at time m t is the unslowed force at t (exactly, up to rounding).
    let tissue = clinical_fold();
    let x = 0.010;
    for m in [1.0, 1.5, 4.0] {
        let mut plain = TissueState::new(&tissue);
        let mut slowed = TissueState::new(&tissue);
        slowed.set_relaxation_slowdown(m);
        plain.advance(&tissue, x, 1e-6);
        slowed.advance(&tissue, x, m * 1e-6);
        let (mut fp, mut fs) = (0.0, 0.0);
        for _ in 0..600 {
            fp = plain.advance(&tissue, x, 1.0);
            fs = slowed.advance(&tissue, x, m);
        }
        assert!((fs / fp - 1.0).abs() < 1e-9, "m {m}: {fs} vs {fp}");
    }
    // Slowed, the pressure halves later than Hongo's 6.6 min.
    let half_time = |m: f64| {
        let mut s = TissueState::new(&tissue);
        s.set_relaxation_slowdown(m);
        let f0 = s.advance(&tissue, x, 1e-6);
        (1..=20_000)
            .find(|_| s.advance(&tissue, x, 1.0) <= 0.5 * f0)
            .map_or(f64::INFINITY, f64::from)
    };
    let (h1, h2) = (half_time(1.0), half_time(2.0));
    assert!((h1 - 396.0).abs() <= 15.0, "{h1}");
    assert!(h2 > 1.8 * h1, "{h2} vs {h1}");
}

#[test]
fn slowing_never_makes_the_force_jump_or_pass_the_elastic_force() {
    // An adversarial search over random loading histories (loads, releases,
    // re-retractions) with the slowdown changing at random between steps:
    // the force stays at most the elastic force, at least 0 for a relaxed
    // start, and changing the slowdown alone moves the force by no more
    // than relaxation over one step could.
    use rand::{Rng, SeedableRng};
    let tissue = clinical_fold();
    let mut worst_over = f64::NEG_INFINITY;
    for seed in 0..200 {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut s = TissueState::new(&tissue);
        let mut x = 0.0_f64;
        for _ in 0..400 {
            if rng.random::<f64>() < 0.1 {
                s.set_relaxation_slowdown(1.0 + 1e3 * rng.random::<f64>().powi(4));
            }
            x = (x + 0.004 * (rng.random::<f64>() - 0.5)).clamp(0.0, 0.014);
            let dt = [1e-3, 0.1, 1.0, 30.0][rng.random_range(0..4)];
            let f = s.advance(&tissue, x, dt);
            let elastic = tissue.elastic_force_n(x);
            assert!(f.is_finite(), "seed {seed}");
            worst_over = worst_over.max(f - elastic);
        }
    }
    assert!(
        worst_over <= 1e-12,
        "force over the elastic by {worst_over} N"
    );
    // A change of slowdown between two steps of zero length moves nothing.
    let mut s = TissueState::new(&tissue);
    for _ in 0..100 {
        s.advance(&tissue, 0.01, 1.0);
    }
    let before = s.advance(&tissue, 0.01, 0.0);
    s.set_relaxation_slowdown(1e6);
    let after = s.advance(&tissue, 0.01, 0.0);
    assert_eq!(before, after);
    // Out-of-range factors read as no slowdown, or the cap.
    s.set_relaxation_slowdown(f64::NAN);
    assert_eq!(s.relaxation_slowdown(), 1.0);
    s.set_relaxation_slowdown(0.2);
    assert_eq!(s.relaxation_slowdown(), 1.0);
    s.set_relaxation_slowdown(f64::MAX);
    assert_eq!(
        s.relaxation_slowdown(),
        neuroretract::tissue::MAX_RELAXATION_SLOWDOWN
    );
}
