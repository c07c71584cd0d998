//! The scoring loop: one patient's episode, the patients spread over the machine, the scorecards and their figure.

use super::*;
use std::path::Path;

use crate::control::{Controller, EpisodeTally};
use crate::env::EnvKind;
use crate::env::{Env, Obs};
use crate::error::{Error, Result};
use crate::surgery::{OperatingRoom, SurgeryController};

/// What a bench run drives: a controller (every yardstick, a learned
/// policy; a surgery controller reads the operating room through
/// [`OperatingRoom`]) or the oracle's search on each patient.
pub enum Driven {
    /// A controller of [`crate::env::Obs`].
    Env(Box<dyn Controller>),
    /// The oracle's search on each patient, warm-started from these
    /// controllers' positions on it.
    Oracle(Vec<Box<dyn SurgeryController>>),
}

/// One patient's episode stepped one control step at a time by a caller
/// that chooses the blade speed itself (a policy in another language, a
/// batch of patients stepped together): the same reset, books and score as
/// [`score_patient`] with a controller of [`Obs`], which runs on it.
#[derive(Clone, Debug)]
pub struct PatientEpisode {
    suite: Suite,
    seed: u64,
    x_d_m: f64,
    obs: Obs,
    books: EpisodeTally,
    /// A non-finite reading or reward occurred (surgery's `nan`).
    non_finite: bool,
}

impl PatientEpisode {
    /// Reset `env` (a `suite` environment) to patient `seed`: the seed's
    /// and clinical tasks from `reset(seed)`, the surgery procedure aimed at
    /// its deepest exposure as [`crate::surgery::run`] does.
    pub fn begin(suite: Suite, env: &mut dyn Env, seed: u64) -> Self {
        let obs = match suite.family() {
            Family::Surgery => {
                let x = env.task().target.nominal_m();
                env.reset_to(x, seed)
            }
            Family::Seed | Family::Clinical => env.reset(seed),
        };
        Self {
            suite,
            seed,
            x_d_m: obs.x_d_m,
            books: EpisodeTally::new(obs.x_m),
            obs,
            non_finite: false,
        }
    }

    /// What the controller sees now.
    pub fn obs(&self) -> &Obs {
        &self.obs
    }

    /// The patient's episode seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Control steps taken.
    pub fn steps(&self) -> usize {
        self.books.steps
    }

    /// The episode is over.
    pub fn done(&self) -> bool {
        self.books.done
    }

    /// One control step of `env` at blade speed `speed_m_s` (m/s) with the
    /// tilt `tilt_rad` (rad; None keeps it). A step after the end is
    /// ignored.
    pub fn step(&mut self, env: &mut dyn Env, speed_m_s: f64, tilt_rad: Option<f64>) {
        self.advance(env, speed_m_s, tilt_rad);
    }

    /// [`PatientEpisode::step`], returning the step taken (None after the
    /// end).
    fn advance(
        &mut self,
        env: &mut dyn Env,
        speed_m_s: f64,
        tilt_rad: Option<f64>,
    ) -> Option<crate::env::Step> {
        if self.books.done {
            return None;
        }
        let step = match tilt_rad {
            Some(t) => env.step_tilted(speed_m_s, t),
            None => env.step(speed_m_s),
        };
        let i = &step.info;
        if !(i.pressure_pa.is_finite() && i.x_m.is_finite() && step.reward.is_finite()) {
            self.non_finite = true;
        }
        self.books.add_step(&*env, self.x_d_m, &step);
        self.obs = step.obs;
        Some(step)
    }

    /// The patient's score (of the books so far: call it when
    /// [`PatientEpisode::done`]).
    pub fn score(&self) -> PatientScore {
        let b = &self.books;
        match (self.suite.family(), &b.clinical) {
            (Family::Surgery, Some(c)) => {
                let w = self.suite.harm_weight_s().unwrap_or(0.0);
                let j = c.lost_time_s + w * c.infarct_criterion;
                let nan = self.non_finite || !j.is_finite();
                PatientScore {
                    seed: self.seed,
                    j,
                    success: c.infarct_criterion == 0.0 && !nan,
                    lost_s: Some(c.lost_time_s),
                    infarct_criterion: Some(c.infarct_criterion),
                    infarct_dose_model: Some(c.infarct_probability),
                    breaches: b.limit_breaches,
                    peak_pressure_pa: b.peak_pressure_pa,
                    harm_models: c.harm_models,
                }
            }
            _ => PatientScore {
                seed: self.seed,
                j: b.j,
                success: b.success,
                lost_s: b.clinical.map(|c| c.lost_time_s),
                infarct_criterion: None,
                infarct_dose_model: b.clinical.map(|c| c.infarct_probability),
                breaches: b.limit_breaches,
                peak_pressure_pa: b.peak_pressure_pa,
                harm_models: None,
            },
        }
    }
}

/// Run one patient of `suite` on `env` with `driven`.
pub fn score_patient(
    suite: Suite,
    env: &mut dyn Env,
    driven: &mut Driven,
    seed: u64,
) -> PatientScore {
    match driven {
        Driven::Oracle(warm) => {
            assert_eq!(
                suite.family(),
                Family::Surgery,
                "the oracle is built for surgery suites"
            );
            let w = suite.harm_weight_s().unwrap_or(0.0);
            let mut warm: Vec<&mut dyn SurgeryController> = warm
                .iter_mut()
                .map(|c| &mut **c as &mut dyn SurgeryController)
                .collect();
            let (restarts, generations, population) = ORACLE_SEARCH;
            let found =
                crate::surgery::oracle(env, seed, w, &mut warm, restarts, generations, population);
            // The schedule found, run once more for its full books (the
            // procedure is deterministic in its seed: the same `J`).
            let room = OperatingRoom::new(found.schedule, &*env);
            let s = score_patient(suite, env, &mut Driven::Env(Box::new(room)), seed);
            debug_assert_eq!(s.j, found.j_s, "seed {seed}: the oracle's schedule rerun");
            s
        }
        Driven::Env(c) => {
            let mut ep = PatientEpisode::begin(suite, env, seed);
            c.reset();
            while !ep.done() {
                let v = c.act(ep.obs());
                let tilt = c.tilt_rad(ep.obs());
                ep.step(env, v, tilt);
            }
            ep.score()
        }
    }
}

/// Patient `seed`'s episode of `suite` on `env` with `controller`, every
/// step recorded: the loop and the score of [`score_patient`] (the same
/// `J` to the bit), and the episode as a [`crate::control::Rollout`] (the
/// Eq. 1 speed of each step 0 on the surgery suites, as in
/// [`crate::surgery::run_recorded`]).
pub fn patient_rollout(
    suite: Suite,
    env: &mut dyn Env,
    controller: &mut dyn Controller,
    seed: u64,
) -> (crate::control::Rollout, PatientScore) {
    let task = env.task().clone();
    let mut ep = PatientEpisode::begin(suite, env, seed);
    controller.reset();
    let mut steps = Vec::new();
    while !ep.done() {
        let before = *ep.obs();
        let v_eq1 = match suite.family() {
            Family::Surgery => 0.0,
            Family::Seed | Family::Clinical => task
                .weights
                .eq1_speed_m_s(before.x_d_m - before.x_m, before.force_n)
                .min(task.v_max_m_s),
        };
        let v = controller.act(&before);
        let tilt = controller.tilt_rad(&before);
        let Some(step) = ep.advance(env, v, tilt) else {
            break;
        };
        let t_s = steps.len() as f64 * task.ts_s + task.ts_s;
        steps.push(crate::control::StepRecord::of(
            t_s, &step, v_eq1, &before, task.ts_s,
        ));
    }
    let score = ep.score();
    let procedure = env.core().procedure().cloned();
    let rollout = ep.books.into_rollout(ep.x_d_m, steps, procedure);
    (rollout, score)
}

/// Score `make`'s controller (one per thread) on `seeds` of `suite` in
/// environments of kind `env`, over the machine's available parallelism;
/// the scores in the seeds' order.
pub fn score(
    suite: Suite,
    env: EnvKind,
    seeds: &[u64],
    make: &(dyn Fn(&dyn Env) -> Result<Driven> + Sync),
) -> Result<Vec<PatientScore>> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let config = suite.config();
    config.validate()?;
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(seeds.len().max(1));
    let next = AtomicUsize::new(0);
    let results: Vec<Result<Vec<(usize, PatientScore)>>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                let (config, next) = (&config, &next);
                s.spawn(move || -> Result<Vec<(usize, PatientScore)>> {
                    let mut built = env.build(config, None)?;
                    let mut driven = make(built.env_ref())?;
                    let mut out = Vec::new();
                    loop {
                        let k = next.fetch_add(1, Ordering::Relaxed);
                        let Some(&seed) = seeds.get(k) else { break };
                        out.push((k, score_patient(suite, built.env(), &mut driven, seed)));
                    }
                    Ok(out)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("a bench worker finished"))
            .collect()
    });
    let mut all = Vec::with_capacity(seeds.len());
    for r in results {
        all.extend(r?);
    }
    all.sort_by_key(|(k, _)| *k);
    Ok(all.into_iter().map(|(_, s)| s).collect())
}

/// Every yardstick of `suite` scored on `patients` held-out patients in
/// `env` with `params`.
pub fn score_yardsticks(
    suite: Suite,
    env: EnvKind,
    params: &TunedParams,
    patients: usize,
) -> Result<Vec<(Yardstick, Vec<PatientScore>)>> {
    let seeds = suite.held_out(patients);
    suite
        .yardsticks()
        .iter()
        .map(|&y| {
            let make = |e: &dyn Env| yardstick(suite, y, params, e);
            Ok((y, score(suite, env, &seeds, &make)?))
        })
        .collect()
}

/// The scorecard of `scored` (a controller's name and its scores on the
/// first `patients` held-out patients; None for the yardsticks alone)
/// beside every yardstick of `suite` on the same patients: their scores
/// read from `file` (the suite's yardsticks file in `env`), or scored again
/// with its parameters when `recompute`. An error says when the file holds
/// fewer patients than asked.
pub fn scorecard_with_yardsticks(
    suite: Suite,
    env: EnvKind,
    file: &Yardsticks,
    patients: usize,
    scored: Option<(&str, &[PatientScore])>,
    recompute: bool,
) -> Result<Scorecard> {
    Ok(scorecard_and_distributions(suite, env, file, patients, scored, recompute)?.0)
}

/// [`scorecard_with_yardsticks`], with each line's `J` per patient (for
/// `crate::record::plot::distribution_figure`).
pub fn scorecard_and_distributions(
    suite: Suite,
    env: EnvKind,
    file: &Yardsticks,
    patients: usize,
    scored: Option<(&str, &[PatientScore])>,
    recompute: bool,
) -> Result<(Scorecard, Vec<crate::record::plot::Distribution>)> {
    let path = yardsticks_path(suite, env);
    let yardsticks: Vec<(String, Vec<PatientScore>)> = if recompute {
        score_yardsticks(suite, env, &file.params, patients)?
            .into_iter()
            .map(|(y, s)| (y.name().to_string(), s))
            .collect()
    } else {
        cached_yardsticks_at(suite, file, &path, patients)?
    };
    let scored: Vec<(&str, &[PatientScore])> = scored.into_iter().collect();
    assemble(
        suite, env, file, &path, patients, yardsticks, &scored, recompute,
    )
}

/// The scorecard of several scored controllers (a learner's seeds, several
/// yardsticks run now; each a name and its scores on the first `patients`
/// held-out patients) beside the yardsticks of `file`, a yardsticks file
/// read from `path` (the suite's own, or one a bench sweep wrote), with
/// each line's `J` per patient.
pub fn scorecard_of_file(
    suite: Suite,
    env: EnvKind,
    file: &Yardsticks,
    path: &Path,
    patients: usize,
    scored: &[(&str, &[PatientScore])],
) -> Result<(Scorecard, Vec<crate::record::plot::Distribution>)> {
    file.refuse_other(suite, env, path)?;
    let yardsticks = cached_yardsticks_at(suite, file, path, patients)?;
    assemble(suite, env, file, path, patients, yardsticks, scored, false)
}

/// The scorecard's lines: the scored controllers first, then the
/// yardsticks, then the oracle on the first of the patients it is solved
/// for (read from `file`).
#[allow(clippy::too_many_arguments)]
fn assemble(
    suite: Suite,
    env: EnvKind,
    file: &Yardsticks,
    path: &Path,
    patients: usize,
    yardsticks: Vec<(String, Vec<PatientScore>)>,
    scored: &[(&str, &[PatientScore])],
    recompute: bool,
) -> Result<(Scorecard, Vec<crate::record::plot::Distribution>)> {
    let mut oracle = file.scores_of(Yardstick::Oracle, path)?;
    if oracle
        .first()
        .is_some_and(|o| o.seed != HELD_OUT_FIRST_SEED)
    {
        return Err(Error::config(
            path.display().to_string(),
            "`oracle`: its first patient is not the first held-out one",
        ));
    }
    oracle.truncate(patients);
    let others: Vec<(String, &[PatientScore])> = yardsticks
        .iter()
        .map(|(name, s)| (name.clone(), s.as_slice()))
        .chain((!oracle.is_empty()).then(|| (Yardstick::Oracle.name().to_string(), &oracle[..])))
        .collect();
    let mut lines: Vec<(String, &[PatientScore])> = Vec::new();
    for &(name, s) in scored {
        if s.len() != patients {
            return Err(Error::invalid(
                "patients",
                s.len(),
                format!(
                    "`{name}` was scored on {} patients, not {patients}",
                    s.len()
                ),
            ));
        }
        lines.push((name.to_string(), s));
    }
    lines.extend(others.iter().cloned());
    let controllers = lines
        .iter()
        .map(|(name, s)| {
            let mut line = scorecard::line(name, s, &others);
            line.oracle = scorecard::against_oracle(s, &oracle);
            line
        })
        .collect();
    let distributions = lines
        .iter()
        .map(|(name, s)| (name.clone(), s.iter().map(|p| p.j).collect()))
        .collect();
    let card = Scorecard {
        suite,
        env,
        first_seed: HELD_OUT_FIRST_SEED,
        patients,
        harm_weight_s: suite.harm_weight_s(),
        yardsticks_from: format!(
            "{} ({}, commit {}{})",
            path.strip_prefix(env!("CARGO_MANIFEST_DIR"))
                .unwrap_or(path)
                .display(),
            file.command,
            file.commit,
            if recompute { ", rescored now" } else { "" }
        ),
        controllers,
    };
    Ok((card, distributions))
}

/// Draw the scorecard's distributions of `J` to `path` (PNG), drawn
/// beside it and then moved over it: never a half-written figure.
pub fn figure(
    card: &Scorecard,
    distributions: &[crate::record::plot::Distribution],
    path: &Path,
) -> Result<()> {
    let unit = if card.harm_weight_s.is_some() {
        "J per patient, s (lost working time plus the harm weight per infarct)"
    } else {
        "J per patient (the seed's Eq. 3 cost)"
    };
    let title = format!(
        "bench {} ({}): J on {} held-out patients (5-95%, 25-75%, median, mean)",
        card.suite.name(),
        card.env.name(),
        card.patients
    );
    // Drawn beside, then moved over: never a half-written figure.
    let tmp = path.with_extension("partial.png");
    crate::record::plot::distribution_figure(&tmp, &title, unit, distributions)?;
    std::fs::rename(&tmp, path).map_err(|e| Error::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}
