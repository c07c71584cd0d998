//! The contact map under the blade (`pressure_map`): the 1-D law at the
//! centre of an evenly pressed wide blade, the edge concentration of a
//! rigid punch against the foundation model's exact solution, the tip of a
//! tilted blade, and an adversarial search over poses, shapes and tissues
//! for a map that breaks contact's conditions.

use neuroretract::bench::results::pressure_map::{clinical_fold, EvenBlade, Punch, Strip};
use neuroretract::pressure_map::{
    penetration, shear_stiffness_n_per_m, solve, BladePose, MapConfig,
};
use neuroretract::tissue::{Loading, Tissue};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn an_evenly_pressed_blade_gives_the_1d_law_at_its_centre() {
    // A decay length of 1 mm under a 20 mm blade: the centre is ten decay
    // lengths from any edge (the figure `experiments pressure_map_figures`
    // reports).
    let e = EvenBlade::measure();
    assert_eq!(e.depths_m.len(), 4);
    assert!(e.max_relative_error < 1e-3, "{e:?}");
}

#[test]
fn a_rigid_punch_concentrates_pressure_at_its_edges_as_the_foundation_model_says() {
    // A long sharp-edged strip pressed 1 um (small strain): across the
    // middle of its length the map is the 1-D foundation problem, whose
    // free surface decays as r^n with r + 1/r = 2 + (h / lambda)^2.
    let p = Punch::measure();
    assert!(
        (p.edge_over_centre / p.exact_edge_over_centre - 1.0).abs() < 2e-3,
        "{p:?}"
    );
    assert!((p.centre_pa / p.k_w0_pa - 1.0).abs() < 2e-3, "{p:?}");
    // The discrete excess is G w0 (1 - r) / h, which tends to the
    // continuum's sqrt(k G) w0 as h / lambda -> 0.
    assert!(
        (p.excess_n_per_m / p.discrete_n_per_m - 1.0).abs() < 5e-3,
        "{p:?}"
    );
}

#[test]
fn a_tilted_blade_loads_its_tip() {
    let t = clinical_fold();
    let cfg = MapConfig::default();
    let flat = solve(
        &t,
        &cfg,
        &BladePose {
            depth_m: 5e-3,
            ..Default::default()
        },
        1e-12,
        None,
    );
    let tilted = solve(
        &t,
        &cfg,
        &BladePose {
            depth_m: 5e-3,
            tilt_along_rad: 2f64.to_radians(),
            ..Default::default()
        },
        1e-12,
        None,
    );
    // The last cells' centres at either end.
    let tip_z = 0.5 * cfg.blade_length_m - 0.5 * cfg.cell_m;
    let (tip, heel, centre) = (
        tilted.pressure_at(0.0, tip_z),
        tilted.pressure_at(0.0, -tip_z),
        tilted.pressure_at(0.0, 0.0),
    );
    // The end cells carry the ends' concentration: compare end with end.
    assert!(
        tip > 1.5 * heel && tip > 1.5 * centre,
        "{tip} {centre} {heel}"
    );
    // The peak is at the tip's end, and higher than the flat blade's.
    let half = |m: &neuroretract::pressure_map::PressureMap, tip_side: bool| {
        (0..m.nz)
            .filter(|&k| (m.cell_centre(0, k).1 > 0.0) == tip_side)
            .flat_map(|k| (0..m.nx).map(move |i| k * m.nx + i))
            .map(|j| m.pressure_pa[j])
            .fold(0.0, f64::max)
    };
    assert!(
        half(&tilted, true) == tilted.peak_pa() && half(&tilted, false) < tilted.peak_pa(),
        "{} {} {}",
        half(&tilted, true),
        half(&tilted, false),
        tilted.peak_pa()
    );
    assert!(
        tilted.peak_pa() > flat.peak_pa(),
        "{} {}",
        tilted.peak_pa(),
        flat.peak_pa()
    );
    // The flat blade is symmetric: its two ends agree (to the solver's
    // convergence: sweeps run in one order).
    let a = flat.pressure_at(0.0, tip_z);
    let b = flat.pressure_at(0.0, -tip_z);
    assert!((a / b - 1.0).abs() < 1e-5, "{a} {b}");
}

#[test]
fn no_pose_shape_or_tissue_breaks_the_contact_conditions() {
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let mut worst = 0.0_f64;
    for case in 0..40 {
        let t = Tissue {
            loading: Loading::Compression,
            l0_m: rng.random_range(0.01..0.07),
            ..Tissue::default()
        };
        let cfg = MapConfig {
            cell_m: rng.random_range(1e-3..3e-3),
            margin_m: rng.random_range(0.0..15e-3),
            edge_radius_m: rng.random_range(0.0..1e-3),
            decay_length_over_l0: rng.random_range(0.02..0.5),
            surface_radius_m: if rng.random::<bool>() {
                f64::INFINITY
            } else {
                rng.random_range(0.015..0.1)
            },
            ..MapConfig::default()
        };
        cfg.validate().unwrap();
        let pose = BladePose {
            depth_m: rng.random_range(-2e-3..8e-3),
            tilt_along_rad: rng.random_range(-0.1..0.1),
            tilt_across_rad: rng.random_range(-0.1..0.1),
        };
        let map = solve(&t, &cfg, &pose, 1e-13, None);
        let (_, _, pen) = penetration(&cfg, &pose);
        let g = shear_stiffness_n_per_m(&t, &cfg) / (cfg.cell_m * cfg.cell_m);
        let scale = t.stress_pa(8e-3);
        for k in 0..map.nz {
            for i in 0..map.nx {
                let j = k * map.nx + i;
                let (p, w, d) = (map.pressure_pa[j], map.deflection_m[j], pen[j]);
                assert!(
                    p.is_finite() && p >= 0.0 && w.is_finite(),
                    "case {case}: cell {i},{k}: p {p}, w {w}"
                );
                // Never inside the blade; pressed only where touched.
                assert!(w >= d - 1e-15, "case {case}: cell {i},{k} inside the blade");
                if p > 0.0 {
                    assert!(
                        d > f64::NEG_INFINITY && w == d,
                        "case {case}: pressure off contact"
                    );
                }
                // A free cell is in equilibrium: P(w) + g (4 w - s) = 0.
                if w > d {
                    let at = |ii: isize, kk: isize| {
                        if ii < 0 || kk < 0 || ii >= map.nx as isize || kk >= map.nz as isize {
                            0.0
                        } else {
                            map.deflection_m[kk as usize * map.nx + ii as usize]
                        }
                    };
                    let (ii, kk) = (i as isize, k as isize);
                    let s = at(ii - 1, kk) + at(ii + 1, kk) + at(ii, kk - 1) + at(ii, kk + 1);
                    let f = t.stress_pa(w) + g * (4.0 * w - s);
                    worst = worst.max(f.abs() / scale);
                }
            }
        }
        // No penetration, no force.
        if pen.iter().all(|&d| d <= 0.0) {
            assert_eq!(map.force_n(), 0.0, "case {case}");
        }
    }
    assert!(worst < 3e-7, "{worst}");
}

#[test]
fn bad_map_settings_are_named() {
    for (cfg, field) in [
        (
            MapConfig {
                cell_m: 0.0,
                ..MapConfig::default()
            },
            "map.cell_m",
        ),
        (
            MapConfig {
                cell_m: 1e-6,
                ..MapConfig::default()
            },
            "map.cell_m",
        ),
        (
            MapConfig {
                edge_radius_m: 2e-3,
                ..MapConfig::default()
            },
            "map.edge_radius_m",
        ),
        (
            MapConfig {
                margin_m: f64::NAN,
                ..MapConfig::default()
            },
            "map.margin_m",
        ),
        (
            MapConfig {
                surface_radius_m: 5e-3,
                ..MapConfig::default()
            },
            "map.surface_radius_m",
        ),
        (
            MapConfig {
                decay_length_over_l0: -1.0,
                ..MapConfig::default()
            },
            "map.decay_length_over_l0",
        ),
    ] {
        let err = cfg.validate().unwrap_err().to_string();
        assert!(err.contains(field), "{err}");
    }
}

#[test]
fn a_strip_across_a_20_mm_fold_matches_the_finite_element_solution() {
    // scripts/fem_punch.py (scikit-fem, plane strain, linear triangles of
    // 0.1 mm at the surface): a rigid frictionless 20 mm blade 10 um into a
    // 20 mm layer has its centre pressure at 0.701 (nu 0.45) and 0.696
    // (nu 0.49) of its mean.
    const FEM_CENTRE_OVER_MEAN: f64 = 0.701;
    let ratio = Strip::measure().centre_over_mean;
    // Measured 5.2% above: the foundation's uniform interior (its own
    // centre over mean at the fitted decay length is 0.727), and 0.5 mm
    // cells against a 3.8 mm decay length.
    assert!((ratio / FEM_CENTRE_OVER_MEAN - 1.0).abs() < 0.06, "{ratio}");
}

#[test]
fn the_peak_cell_of_the_clinical_fold_at_three_resolutions() {
    // The edge carries a line load: the peak cell's pressure grows as the
    // cells shrink, towards the limit the edge radius sets.
    let t = Tissue {
        l0_m: 0.060,
        ..clinical_fold()
    };
    let mut peaks = Vec::new();
    for cell_m in [2e-3, 1e-3, 0.5e-3] {
        let cfg = MapConfig {
            cell_m,
            ..MapConfig::default()
        };
        let map = solve(
            &t,
            &cfg,
            &BladePose {
                depth_m: 5e-3,
                ..Default::default()
            },
            1e-12,
            None,
        );
        let (peak, mean) = (map.peak_pa(), map.mean_pa());
        peaks.push(peak / mean);
    }
    assert!(peaks[0] < peaks[1] && peaks[1] < peaks[2], "{peaks:?}");
}

#[test]
fn harm_by_region_is_the_books_harm_on_a_uniform_map_and_more_at_the_peak_cell() {
    // A clinical retraction and a deep surgery procedure: the ischaemia
    // models run on the blade's mean pressure (a map of ratio 1) give the
    // lumped books' own peak load and longest low-perfusion stretch; on the
    // tissue's map the worst region's are at least those, and its load
    // grows with the peak-to-mean ratio.
    use neuroretract::control::{rollout, PressureRegulator};
    use neuroretract::ischaemia::worst_region_harm;
    use neuroretract::pressure_map::RatioTable;
    use neuroretract::surgery::rules::ConstantPosition;
    use neuroretract::surgery::{kinematic_env, run_recorded, SurgerySpec};
    let cfg = MapConfig::default();
    let config = neuroretract::config::Config::preset(neuroretract::task::Preset::Clinical);
    let mut env = neuroretract::env::build::kinematic(&config).unwrap();
    let geometry =
        neuroretract::control::ClinicalGeometry::of(&config.task, config.tissue.area_m2).unwrap();
    let r = rollout(&mut env, &mut PressureRegulator::tuned(geometry), 0);
    let core = neuroretract::env::Env::core(&env);
    let books = core.clinical_outcome().unwrap();
    let params = core.ischaemia_params().unwrap();
    let steps = || r.steps.iter().map(|s| (s.t_s, s.x_m, s.pressure_pa));
    let uniform = worst_region_harm(
        peak_of(&RatioTable::uniform(&cfg)),
        &params,
        |_| params.mean_arterial_mmhg,
        10.0,
        steps(),
    );
    assert!(
        (uniform.peak_load_min - books.peak_load_min).abs() < 1e-12,
        "{} min against the books' {} min",
        uniform.peak_load_min,
        books.peak_load_min
    );
    let tissue = neuroretract::env::Env::tissue(&env).unwrap().clone();
    let max_x = r.steps.iter().map(|s| s.x_m).fold(0.0, f64::max);
    let table = RatioTable::new(&tissue, &cfg, max_x, 8);
    assert!(
        table.one_peak_cell(),
        "the corner cell is the peak at every depth"
    );
    let worst = worst_region_harm(
        peak_of(&table),
        &params,
        |_| params.mean_arterial_mmhg,
        10.0,
        steps(),
    );
    assert!(
        worst.peak_load_min > 2.0 * uniform.peak_load_min,
        "{worst:?} {uniform:?}"
    );
    assert!(worst.infarct_probability >= uniform.infarct_probability);
    assert!(worst.longest_low_rpp_s >= uniform.longest_low_rpp_s);

    // The deep patient on which a constant hold infarcts by the criterion
    // (docs/surgery.md): held at 13.18 mm, its steps recorded.
    use neuroretract::env::Env;
    let mut env = kinematic_env(&SurgerySpec::deep_phases()).unwrap();
    let (hold, r) = run_recorded(&mut env, &mut ConstantPosition(0.01318), 1_000_008, 3600.0);
    let steps: Vec<(f64, f64, f64)> = r
        .steps
        .iter()
        .map(|s| (s.t_s, s.x_m, s.pressure_pa))
        .collect();
    let core = env.core();
    let books = core.clinical_outcome().unwrap();
    assert_eq!(books.longest_low_rpp_s, hold.longest_low_rpp_s);
    let procedure = core.procedure().unwrap().clone();
    let params = core.ischaemia_params().unwrap();
    let map = |t: f64| procedure.mean_arterial_mmhg(t);
    let uniform = worst_region_harm(
        peak_of(&RatioTable::uniform(&cfg)),
        &params,
        map,
        10.0,
        steps.iter().copied(),
    );
    assert!(
        (uniform.longest_low_rpp_s - books.longest_low_rpp_s).abs() < 1e-9,
        "{} s against the books' {} s",
        uniform.longest_low_rpp_s,
        books.longest_low_rpp_s
    );
    assert!((uniform.peak_load_min - books.peak_load_min).abs() < 1e-12);
    let max_x = steps.iter().map(|s| s.1).fold(0.0, f64::max);
    let table = RatioTable::new(env.tissue().unwrap(), &cfg, max_x, 8);
    let worst = worst_region_harm(peak_of(&table), &params, map, 10.0, steps.iter().copied());
    assert!(
        worst.longest_low_rpp_s > uniform.longest_low_rpp_s,
        "{worst:?} {uniform:?}"
    );
    assert!(worst.peak_load_min > uniform.peak_load_min);
}

#[test]
fn harm_on_the_worst_region_is_scored_by_the_books() {
    // `task.clinical.harm_cell_m`: the books run the ischaemia models and
    // the criterion on the peak cell of the actual tissue's map. On a
    // clinical retraction and a deep surgery patient (a drawn tissue) the
    // books equal `worst_region_harm` on the same table to 1e-12, and the
    // cost `J` grows by the harm the mean did not see.
    use neuroretract::control::{rollout, PressureRegulator};
    use neuroretract::env::Env;
    use neuroretract::ischaemia::worst_region_harm;
    use neuroretract::surgery::rules::ConstantPosition;
    use neuroretract::surgery::{run_recorded, SurgerySpec};
    let mut config = neuroretract::config::Config::preset(neuroretract::task::Preset::Clinical);
    let geometry =
        neuroretract::control::ClinicalGeometry::of(&config.task, config.tissue.area_m2).unwrap();
    let mean = {
        let mut env = neuroretract::env::build::kinematic(&config).unwrap();
        assert!(env.core().harm_maps().is_none());
        rollout(&mut env, &mut PressureRegulator::tuned(geometry), 0).j
    };
    config.task.clinical.as_mut().unwrap().harm_cell_m = Some(2e-3);
    config.validate().unwrap();
    let mut env = neuroretract::env::build::kinematic(&config).unwrap();
    let r = rollout(&mut env, &mut PressureRegulator::tuned(geometry), 0);
    let core = env.core();
    let books = core.clinical_outcome().unwrap();
    let params = core.ischaemia_params().unwrap();
    let maps = core.harm_maps().unwrap();
    let steps = r.steps.iter().map(|s| (s.t_s, s.x_m, s.pressure_pa));
    let region = worst_region_harm(
        peak_of(&maps.actual),
        &params,
        |_| params.mean_arterial_mmhg,
        10.0,
        steps,
    );
    assert!(
        (region.peak_load_min - books.peak_load_min).abs() < 1e-12,
        "{region:?} {books:?}"
    );
    assert!((region.infarct_probability - books.infarct_probability).abs() < 1e-12);
    assert!(
        r.j > mean + 1000.0,
        "the corner's harm is scored: {} against {mean}",
        r.j
    );

    // The deep patient 1000008 held at 13.18 mm: a drawn tissue, so the
    // actual map is not the nominal one.
    let spec = SurgerySpec::deep_phases();
    let mut surgery = neuroretract::surgery::config(&spec);
    surgery.task.clinical.as_mut().unwrap().harm_cell_m = Some(2e-3);
    let mut env = neuroretract::env::build::kinematic(&surgery).unwrap();
    let (hold, r) = run_recorded(&mut env, &mut ConstantPosition(0.01318), 1_000_008, 3600.0);
    let core = env.core();
    let books = core.clinical_outcome().unwrap();
    let maps = core.harm_maps().unwrap();
    assert_ne!(maps.actual, maps.nominal, "the drawn patient's own map");
    let procedure = core.procedure().unwrap().clone();
    let params = core.ischaemia_params().unwrap();
    let steps = r.steps.iter().map(|s| (s.t_s, s.x_m, s.pressure_pa));
    let region = worst_region_harm(
        peak_of(&maps.actual),
        &params,
        |t| procedure.mean_arterial_mmhg(t),
        10.0,
        steps,
    );
    assert!((region.longest_low_rpp_s - books.longest_low_rpp_s).abs() < 1e-9);
    assert!((region.peak_load_min - books.peak_load_min).abs() < 1e-12);
    assert_eq!(books.infarct_criterion, 1.0);
    assert_eq!(hold.longest_low_rpp_s, books.longest_low_rpp_s);
}

#[test]
fn the_arm_holds_a_commanded_tilt_and_its_pose_sets_the_map() {
    // Through the arm (the seed's task, Eq. 1 to 10 mm): square to the axis
    // the blade's actual tilt is nil and its map is the flat blade's; with
    // 2 deg commanded (tip deeper) the orientation loop holds it, and the
    // map of the arm's own pose loads the tip's end over the heel's. The
    // tilt is commanded in the fold: at rest the fold's surface passes
    // through the face centre.
    use neuroretract::control::{rollout, Eq1};
    use neuroretract::env::Env;
    use neuroretract::pressure_map::{solve, BladePose};
    let config = neuroretract::config::Config::preset(neuroretract::task::Preset::Variational);
    let mut env = neuroretract::env::EnvKind::Arm
        .build(&config, None)
        .unwrap()
        .boxed();
    let arm = env.as_arm_mut().unwrap();
    let tissue = arm.tissue().unwrap().clone();
    let cfg = MapConfig::default();
    let map_of_pose = |arm: &neuroretract::env::ArmEnv| {
        let (along, across) = arm.world().blade_tilt_rad();
        let pose = BladePose {
            depth_m: arm.sensing().x_true_m,
            tilt_along_rad: along,
            tilt_across_rad: across,
        };
        (solve(&tissue, &cfg, &pose, 1e-10, None), along, across)
    };
    let r = rollout(arm, &mut Eq1::for_task(&config.task), 0);
    assert!(r.success);
    let (flat_of_arm, along, across) = map_of_pose(arm);
    let flat = solve(
        &tissue,
        &cfg,
        &BladePose {
            depth_m: arm.sensing().x_true_m,
            ..BladePose::default()
        },
        1e-10,
        None,
    );
    let rel = (flat_of_arm.peak_pa() - flat.peak_pa()).abs() / flat.peak_pa();
    assert!(
        along.abs() < 1e-4 && across.abs() < 1e-4,
        "{along} {across}"
    );
    assert!(rel < 1e-3, "{rel}");

    // Eq. 1 opens to 10 mm square; then, in the fold, 2 deg for 1 s.
    use neuroretract::control::Controller;
    let tilt = 2f64.to_radians();
    let mut eq1 = Eq1::for_task(&config.task);
    eq1.reset();
    let mut obs = arm.reset_to(config.task.target.nominal_m(), 0);
    for k in 0..200 {
        if k == 150 {
            arm.set_blade_tilt_rad(tilt, 0.0).unwrap();
            assert!((arm.world().held_tilt_rad().0 - tilt).abs() < 1e-12);
            assert!(arm.world().held_tilt_rad().1.abs() < 1e-12);
        }
        let step = arm.step(eq1.act(&obs));
        assert!(!step.terminated, "step {k}: {:?}", step.info);
        obs = step.obs;
    }
    let (map, along, across) = map_of_pose(arm);
    let h = cfg.cell_m;
    let end = 0.5 * cfg.blade_length_m - 0.5 * h;
    let (tip, heel) = (map.pressure_at(0.0, end), map.pressure_at(0.0, -end));
    assert!((along - tilt).abs() < 1e-4, "{along} against {tilt}");
    assert!(across.abs() < 1e-4, "{across}");
    // 0.7 mm more at the tip's end of a 10 mm deep face: 1.15 x the heel's.
    assert!(tip > 1.1 * heel, "{tip} {heel}");
    assert!(map.peak_pa() / map.mean_pa() > flat.peak_pa() / flat.mean_pa());

    // The peak-cell shield's bound is a flat blade's: a tilt is refused.
    let mut peak = config.clone();
    peak.task.shield.peak_cell_m = Some(2e-3);
    let mut env = neuroretract::env::EnvKind::Arm
        .build(&peak, None)
        .unwrap()
        .boxed();
    let e = env
        .as_arm_mut()
        .unwrap()
        .set_blade_tilt_rad(tilt, 0.0)
        .unwrap_err();
    assert!(e.to_string().contains("task.shield.peak_cell_m"), "{e}");
}

/// The region's pressure by `table` (its peak cell), for
/// [`neuroretract::ischaemia::worst_region_harm`].
fn peak_of(table: &neuroretract::pressure_map::RatioTable) -> impl Fn(f64, f64) -> f64 + '_ {
    move |x_m, p_pa| table.peak_cell_pa(x_m, p_pa)
}
