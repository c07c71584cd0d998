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
    assert!((prony.g_inf() - 0.185).abs() < 1e-12);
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
