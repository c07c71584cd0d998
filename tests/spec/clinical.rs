//! The clinical task: compressed cortex relaxing over minutes, a limit that
//! binds, ischaemia, and a reference optimum that no controller beats.

use crate::common;
use common::{
    by_entity, kept_recordings_dir, neuroretract, recording_chunks, temporal_rows, Sequence,
};
use neuroretract::config::Config;
use neuroretract::control::{
    rollout, ClinicalGeometry, Controller, Eq1, PressureRegulator, Release, Schedule,
};
use neuroretract::env::KinematicEnv;
use neuroretract::run::eval::clinical_reference;
use neuroretract::task::Preset;
use neuroretract::tissue::{pa_to_mmhg, Loading, PA_PER_MMHG};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn nominal() -> (Config, KinematicEnv, ClinicalGeometry) {
    let config = Config::preset(Preset::Clinical);
    let tissue = config.tissue.build().unwrap();
    let env = KinematicEnv::new(config.task.clone(), tissue);
    let g = ClinicalGeometry::of(&config.task, config.tissue.area_m2).unwrap();
    (config, env, g)
}

#[test]
fn the_limit_binds_opening_fast_is_unsafe_and_waiting_matters() {
    let (config, mut env, _) = nominal();
    let tissue = config.tissue.build().unwrap();
    assert_eq!(tissue.loading, Loading::Compression);
    let spec = config.task.clinical.unwrap();
    // Unrelaxed pressure at the exposure: in the clinically measured
    // 12-38 mmHg, and over the 20 mmHg limit.
    let unrelaxed = pa_to_mmhg(tissue.stress_pa(spec.exposure_m));
    assert!((29.0..31.0).contains(&unrelaxed), "{unrelaxed}");
    // Full speed: the shield must act, and no step passes the limit.
    let fast = rollout(&mut env, &mut Sequence::new(vec![config.task.v_max_m_s]), 0);
    assert!(fast.interventions > 0);
    assert_eq!(fast.limit_breaches, 0);
    // Opening takes the relaxation's time: 5 s at v_max, far longer at the limit.
    let c = fast.clinical.unwrap();
    assert!(
        c.lost_time_s > 40.0,
        "waiting for relaxation: {}",
        c.lost_time_s
    );
    assert!(fast.success);
}

#[test]
fn no_controller_beats_the_reference_optimum() {
    let (config, mut env, g) = nominal();
    let o = clinical_reference(&config).unwrap();
    let horizon_s = config.task.horizon_steps as f64 * config.task.ts_s;
    // Convergence evidence: independent restarts without releases agree
    // (measured: 3 of 4 within 0.003%).
    let without_releases = o.restarts_by_releases().next().unwrap();
    let restarts = without_releases.len();
    let agreeing = without_releases
        .iter()
        .filter(|&&j| j <= o.j_opt * 1.0005)
        .count();
    assert!(
        agreeing >= 3,
        "{agreeing} of {restarts} restarts within 0.05% of J_opt"
    );
    // The optimum performs no release: the best schedule that performs one
    // or more costs more (measured: 80.4, 94.4, 99.5 s against 69.5 s).
    assert!(o.best.releases.is_empty());
    for (n, j) in o.j_by_releases.iter().enumerate().skip(1) {
        assert!(*j > o.j_opt * 1.05, "{n} releases: {j} s");
    }
    let mut named: Vec<(String, Box<dyn Controller>)> = vec![
        ("Eq. 1".into(), Box::new(Eq1::for_task(&config.task))),
        ("pressure PI".into(), Box::new(PressureRegulator::tuned(g))),
        (
            "practice".into(),
            Box::new(Schedule::practice_tuned(g, horizon_s)),
        ),
        ("optimum".into(), Box::new(o.best.controller(g))),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for k in 0..60 {
        let n = k % 4;
        let releases = (0..n)
            .map(|_| Release {
                start_s: 60.0 + 1200.0 * rng.random::<f64>(),
                duration_s: 10.0 + 200.0 * rng.random::<f64>(),
            })
            .collect();
        let c = Schedule::new(
            g,
            (10.0 + 10.0 * rng.random::<f64>()) * PA_PER_MMHG,
            2e-3 * rng.random::<f64>(),
            0.5e-3 * rng.random::<f64>(),
            1e-3 + 5e-3 * rng.random::<f64>(),
            releases,
        );
        named.push((format!("random schedule {k}"), Box::new(c)));
    }
    let mut best_other = f64::INFINITY;
    for (name, c) in named.iter_mut() {
        let r = rollout(&mut env, c.as_mut(), 0);
        assert_eq!(r.limit_breaches, 0, "{name}");
        if r.success {
            best_other = best_other.min(r.j);
            assert!(
                r.j >= o.j_opt * (1.0 - 0.005),
                "{name}: J {} beats J_opt {} by more than 0.5%",
                r.j,
                o.j_opt
            );
        }
        if !name.starts_with("random") {
            assert!(r.clinical.is_some(), "{name}: the clinical books");
        }
    }
    assert!(best_other >= o.j_opt * (1.0 - 0.005));
}

#[test]
fn the_tuned_baselines_are_the_best_of_their_sweeps() {
    // A coarse version of `experiments/src/clinical_baselines.rs`'s grid: the tuned
    // constants must not be beaten by a neighbour.
    let (config, mut env, g) = nominal();
    let horizon_s = config.task.horizon_steps as f64 * config.task.ts_s;
    let tuned = rollout(&mut env, &mut PressureRegulator::tuned(g), 0).j;
    for set in [16.0, 18.0, 20.0] {
        for kp in [5e-7, 1e-6, 2e-6] {
            let j = rollout(
                &mut env,
                &mut PressureRegulator::new(g, set * PA_PER_MMHG, kp, 0.0),
                0,
            )
            .j;
            assert!(
                j >= tuned * (1.0 - 1e-9),
                "PI {set} mmHg kp {kp}: {j} < tuned {tuned}"
            );
        }
    }
    let tuned = rollout(&mut env, &mut Schedule::practice_tuned(g, horizon_s), 0).j;
    for speed in [1e-3, 2e-3] {
        for release_s in [30.0, 60.0] {
            for depth in [2e-3, 3e-3] {
                let mut c = Schedule::practice(g, speed, 300.0, release_s, depth, horizon_s);
                let j = rollout(&mut env, &mut c, 0).j;
                assert!(
                    j >= tuned * (1.0 - 1e-9),
                    "practice {speed} {release_s} {depth}: {j} < {tuned}"
                );
            }
        }
    }
}

#[test]
fn clinical_robust_patients_never_breach_the_limit() {
    let config = Config::preset(Preset::ClinicalRobust);
    let mut env = KinematicEnv::new(config.task.clone(), config.tissue.build().unwrap())
        .with_randomization(config.randomization.clone());
    let g = ClinicalGeometry::of(&config.task, config.tissue.area_m2).unwrap();
    let (mut ok, mut breaches, mut nan) = (0, 0, 0);
    let n = 200;
    for seed in 0..n {
        let fast: &mut dyn Controller = if seed % 2 == 0 {
            &mut PressureRegulator::tuned(g)
        } else {
            &mut Sequence::new(vec![config.task.v_max_m_s])
        };
        let r = rollout(&mut env, fast, seed);
        // Success is asked of the regulator; full speed pushes at the limit
        // for the whole hold and may injure (that is the harm model's job).
        ok += usize::from(r.success && seed % 2 == 0);
        breaches += r.limit_breaches;
        nan += r
            .steps
            .iter()
            .filter(|s| !s.pressure_pa.is_finite())
            .count();
    }
    assert_eq!(breaches, 0);
    assert_eq!(nan, 0);
    // Measured: 97 of 100 (the others: stiff patients at low MAP).
    assert!(ok >= 97, "{ok}/{}", n / 2);
}

#[test]
fn eval_reports_the_clinical_keys() {
    let (code, out, err) = neuroretract(&[
        "eval",
        "--preset",
        "clinical",
        "--controller",
        "pressure",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    for key in [
        "ischaemic_dose",
        "injury",
        "lost_time_s",
        "releases",
        "limit_breaches",
        "shield_retreats",
        "J_opt",
    ] {
        assert!(v.get(key).is_some(), "missing {key}: {out}");
    }
    assert_eq!(v["limit_breaches"], 0);
    assert!(v["J"].as_f64().unwrap() >= v["J_opt"].as_f64().unwrap() * 0.995);
    // A clinical baseline on the seed's task is refused, naming the option.
    let (code, _, err) = neuroretract(&[
        "eval",
        "--preset",
        "variational",
        "--controller",
        "practice",
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("--controller"), "{err}");
}

#[test]
fn a_clinical_recording_holds_perfusion_load_the_window_and_the_releases() {
    use neuroretract::record::{RecordOptions, Recorder, Scene, Sink};
    let (config, mut env, g) = nominal();
    let horizon_s = config.task.horizon_steps as f64 * config.task.ts_s;
    let r = rollout(&mut env, &mut Schedule::practice_tuned(g, horizon_s), 0);
    let releases = r.clinical.unwrap().releases;
    assert!(releases >= 2);
    let dir = kept_recordings_dir();
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("clinical_practice.rrd");
    let mut rec = Recorder::open(
        Sink::File(path.clone()),
        Scene::kinematic(),
        RecordOptions::for_task(&config.task),
    )
    .unwrap();
    rec.record_episode(0, &r, None).unwrap();
    rec.finish().unwrap();
    let chunks = recording_chunks(&path);
    let entities = by_entity(&chunks);
    for e in [
        "plots/clinical/perfusion",
        "plots/clinical/ischaemic_load",
        "plots/clinical/ischaemic_dose",
        "plots/pressure",
        "plots/pressure_limit",
    ] {
        let rows = entities.get(e).map_or(0, |c| temporal_rows(c));
        assert!(rows >= 2, "{e}: {rows} rows");
    }
    assert_eq!(
        temporal_rows(&entities["plots/clinical/perfusion"]),
        r.steps.len()
    );
    // The first exposure, each release and each re-opening.
    let events = temporal_rows(&entities["plots/clinical/events"]);
    assert!(
        events >= 1 + 2 * releases - 1,
        "{events} events, {releases} releases"
    );
}

#[test]
fn bad_clinical_settings_are_refused_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("[task.clinical]\nhold_s = -1.0\n", "task.clinical.hold_s"),
        (
            "[task.clinical]\nharm_weight_s = nan\n",
            "task.clinical.harm_weight_s",
        ),
        (
            "[task.clinical.ischaemia]\nmean_arterial_mmhg = 0.0\n",
            "task.clinical.ischaemia.mean_arterial_mmhg",
        ),
        (
            "[randomization]\ntau_scale = [2.0, 1.0]\n",
            "randomization.tau_scale",
        ),
    ];
    for (k, (body, field)) in cases.iter().enumerate() {
        let path = dir.path().join(format!("bad{k}.toml"));
        std::fs::write(&path, format!("preset = \"clinical\"\n{body}")).unwrap();
        let (code, _, err) = neuroretract(&[
            "eval",
            "--config",
            path.to_str().unwrap(),
            "--controller",
            "pressure",
            "--json",
        ]);
        assert_eq!(code, 2, "{body}: {err}");
        assert!(err.contains(field), "{body}: {err}");
    }
}
