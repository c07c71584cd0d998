//! `neuroretract bench`: a controller's scorecard on a suite's held-out
//! patients beside the suite's yardsticks (`crate::bench`), and `bench tune`,
//! which tunes the yardsticks and writes their file.

use std::path::PathBuf;

use crate::bench::{
    score, score_yardsticks, scorecard, tune, yardstick, yardsticks_path, Driven, Suite, Yardstick,
    Yardsticks, MAX_PATIENTS,
};
use crate::env::EnvKind;
use crate::error::Error;

/// Options of `bench`.
#[derive(Debug, clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct BenchArgs {
    /// `bench tune SUITE`: tune the yardsticks and write their file.
    #[command(subcommand)]
    pub command: Option<BenchCommand>,
    /// The suite.
    #[arg(value_enum, required = true)]
    pub suite: Option<Suite>,
    /// Score this yardstick (run now, not read from the file). The seed's
    /// tasks: eq1, constant, constant-action, untrained; clinical: eq1,
    /// constant, constant-action, pressure, practice, untrained; surgery:
    /// hold, constant-action, rule-20mmhg, population-rule, mpc, untrained,
    /// and oracle (a per-patient search: about 20 s a patient on one core);
    /// surgery-v2 also mpc2 and belief-planner.
    #[arg(long, value_enum, conflicts_with = "agent")]
    pub controller: Option<Yardstick>,
    /// Score a trained agent (its run folder or `.safetensors` file).
    #[arg(long)]
    pub agent: Option<PathBuf>,
    /// Held-out patients (default: 1000 in the kinematic model, 20 in the arm).
    #[arg(long)]
    pub patients: Option<usize>,
    /// Environment.
    #[arg(long, value_enum, default_value = "kinematic")]
    pub env: EnvKind,
    /// Score the yardsticks again (with the file's tuned parameters) instead
    /// of reading their scores from the file.
    #[arg(long)]
    pub recompute: bool,
    /// Print the scorecard as JSON.
    #[arg(long)]
    pub json: bool,
    /// Also write the scorecard's JSON to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write the scorecard as a results page (Markdown, with this
    /// command and the commit) to this file.
    #[arg(long)]
    pub page: Option<PathBuf>,
    /// Also draw the distribution of `J` per controller to this PNG file.
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Also write the scored controller's episodes on the first
    /// `--mcap-patients` held-out patients as an MCAP file of ROS 2
    /// messages (CRTK topics under `/neuroretract`, laid end to end as
    /// `eval --mcap` lays them; docs/recording.md). Needs `--controller`
    /// (not `oracle`) or `--agent`.
    #[arg(long, value_name = "FILE.mcap")]
    pub mcap: Option<PathBuf>,
    /// Held-out patients whose episodes `--mcap` writes.
    #[arg(long, default_value_t = 1, requires = "mcap")]
    pub mcap_patients: usize,
    /// Write over an existing `--out`, `--page`, `--png` or `--mcap` file.
    #[arg(long)]
    pub force: bool,
}

/// Write `--mcap`: the episodes of `make`'s controller on `seeds` (the
/// first held-out patients) of `suite` in `env`, end to end under
/// `/neuroretract`; each episode's `J` is checked against its score.
#[allow(clippy::too_many_arguments)]
fn write_mcap(
    path: &std::path::Path,
    force: bool,
    suite: Suite,
    env: EnvKind,
    seeds: &[u64],
    scores: &[crate::bench::PatientScore],
    controller: &str,
    make: &dyn Fn(&dyn crate::env::Env) -> crate::Result<Driven>,
) -> anyhow::Result<()> {
    use crate::record::{lay_end_to_end, McapEpisode, McapLayout, DEFAULT_NAMESPACE};
    let config = suite.config();
    let mut built = env.build(&config, None)?;
    let Driven::Env(mut c) = make(built.env_ref())? else {
        unreachable!("--mcap refuses the oracle before any work")
    };
    let mut rollouts = Vec::with_capacity(seeds.len());
    // Through the arm each episode is filmed: its links on `/tf`, its
    // joints on `measured_js`, as `eval --mcap` lays them.
    let mut frames = Vec::with_capacity(seeds.len());
    for (&seed, score) in seeds.iter().zip(scores) {
        let (r, s) = match built.env().as_arm_mut() {
            Some(arm) => {
                let mut filming = crate::record::Filming::new(arm);
                let out = crate::bench::patient_rollout(suite, &mut filming, c.as_mut(), seed);
                frames.push(filming.into_frames());
                out
            }
            None => crate::bench::patient_rollout(suite, built.env(), c.as_mut(), seed),
        };
        if s.j.to_bits() != score.j.to_bits() {
            return Err(Error::Record {
                target: path.display().to_string(),
                message: format!(
                    "patient {seed}: the recorded episode's J {} is not the scored {}",
                    s.j, score.j
                ),
            }
            .into());
        }
        rollouts.push(r);
    }
    let layout = match built.env().as_arm_mut() {
        Some(arm) => McapLayout::arm(arm.world()),
        None => McapLayout::kinematic(),
    };
    let groups = rollouts
        .iter()
        .enumerate()
        .map(|(k, r)| {
            let filmed = frames.get(k).map(Vec::as_slice);
            vec![McapEpisode::new(DEFAULT_NAMESPACE, r, filmed)]
        })
        .collect();
    let metadata = crate::record::mcap_metadata(
        &config,
        &layout,
        &[
            ("suite", suite.name().to_string()),
            ("controller", controller.to_string()),
            ("env", env.name().to_string()),
            ("seed", seeds.first().copied().unwrap_or(0).to_string()),
            ("episodes", rollouts.len().to_string()),
        ],
    );
    crate::record::write_mcap(path, force, &lay_end_to_end(groups), &layout, &metadata)?;
    Ok(())
}

/// `bench`'s subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum BenchCommand {
    /// Write every suite's results page (the yardsticks' scorecard as
    /// Markdown, and its figure) from the shipped yardsticks files, the
    /// measurements' pages from their reports in `bench/results/`, and an
    /// index page: `bench_SUITE.md`, `bench_SUITE.png`, `bench.md`.
    Pages {
        /// The folder to write them to.
        #[arg(long, default_value = "docs/results")]
        out: PathBuf,
        /// Write over existing pages.
        #[arg(long)]
        force: bool,
    },
    /// Tune the suite's yardsticks on its training patients (seeds 0-99;
    /// 0-399 on `surgery-v2`), score them on the held-out patients and
    /// write `bench/SUITE.json`.
    Tune {
        /// The suite.
        #[arg(value_enum)]
        suite: Suite,
        /// The environment the yardsticks are scored in (their parameters
        /// are tuned in the kinematic model).
        #[arg(long, value_enum, default_value = "kinematic")]
        env: EnvKind,
        /// Held-out patients to score them on (default: the suite's).
        #[arg(long)]
        patients: Option<usize>,
        /// Held-out patients to solve the oracle for (surgery suites, default
        /// 50; a per-patient search, about 20 s each on one core; 0: none).
        #[arg(long)]
        oracle_patients: Option<usize>,
        /// Write over an existing yardsticks file.
        #[arg(long)]
        force: bool,
    },
}

fn patients_of(suite: Suite, env: EnvKind, n: Option<usize>) -> crate::Result<usize> {
    let n = n.unwrap_or_else(|| suite.default_patients(env));
    if !(1..=MAX_PATIENTS).contains(&n) {
        return Err(Error::invalid(
            "--patients",
            n,
            format!("must be from 1 to {MAX_PATIENTS}"),
        ));
    }
    Ok(n)
}

/// `bench pages`: every suite's page and figure, then the index.
fn pages(out: &std::path::Path, force: bool) -> anyhow::Result<()> {
    let stem = |s: Suite| format!("bench_{}", s.name().replace('-', "_"));
    let mut files = vec![out.join("bench.md")];
    for s in Suite::ALL {
        files.push(out.join(format!("{}.md", stem(s))));
        files.push(out.join(format!("{}.png", stem(s))));
    }
    for p in crate::bench::results::PAGES {
        files.push(out.join(p.file));
    }
    crate::run::dir::refuse_existing("--out", files.iter().map(|p| p.as_path()), force)?;
    // Every file read and every card built before anything is written.
    let mut cards = Vec::new();
    for s in Suite::ALL {
        let file = Yardsticks::load_for(s, EnvKind::Kinematic)?;
        let n = s.default_patients(EnvKind::Kinematic);
        let (card, dist) = crate::bench::scorecard_and_distributions(
            s,
            EnvKind::Kinematic,
            &file,
            n,
            None,
            false,
        )?;
        cards.push((s, file, card, dist));
    }
    let reports = crate::bench::results::dir();
    let results = crate::bench::results::PAGES
        .iter()
        .map(|p| Ok((p, (p.render)(&reports)?)))
        .collect::<crate::Result<Vec<_>>>()?;
    crate::run::dir::prepare_folder(out)?;
    let mut index = String::from(
        "# Bench results\n\nGenerated by `neuroretract bench pages` from the yardsticks files in \
         `bench/` (each made by the `bench tune` command and at the commit its page names). \
         Each suite's yardsticks are tuned on its training patients (episode seeds 0-99; 0-399 on \
         `surgery-v2`, whose rare infarcts 100 patients may not show) and \
         scored on 1000 held-out patients (seeds from 1000000) in the kinematic model; score \
         your own controller beside them with `neuroretract bench SUITE --agent DIR` or \
         `neuroretract.bench.score(policy, suite=...)` in Python.\n\n\
         | suite | task | yardsticks (best median J first) | page |\n|---|---|---|---|\n",
    );
    for (s, file, card, dist) in &cards {
        let md = out.join(format!("{}.md", stem(*s)));
        let png = out.join(format!("{}.png", stem(*s)));
        // The scores are the file's: its commit is theirs.
        let mut text = scorecard::page(card, "neuroretract bench pages", &file.commit);
        text.push_str(&format!(
            "\n![J per patient of each yardstick]({}.png)\n",
            stem(*s)
        ));
        crate::run::dir::write_atomic(&md, text.as_bytes())?;
        crate::bench::figure(card, dist, &png)?;
        let mut ranked: Vec<&crate::bench::ControllerScore> = card
            .controllers
            .iter()
            .filter(|c| c.name != "oracle")
            .collect();
        ranked.sort_by(|a, b| a.j_p50.value.total_cmp(&b.j_p50.value));
        let task = match s {
            Suite::Seed => "open the fold 10 mm (the seed's task)",
            Suite::Goal => "targets 5-15 mm",
            Suite::Robust => "targets 5-15 mm, tissue and sensor noise drawn",
            Suite::Clinical => "a 15-min hold with releases and ischaemia",
            Suite::ClinicalRobust => "the clinical hold, tissue and blood pressure drawn",
            Suite::Surgery => "a 60-min procedure, hidden patient",
            Suite::SurgeryDeep => "the procedure, exposures 8-14 mm under 60 mmHg",
            Suite::SurgeryV2 => {
                "procedures of 14-290 min, hidden tolerance, brain shift, drifting force sensor"
            }
        };
        index.push_str(&format!(
            "| `{}` | {task} | {} | [{}.md]({}.md) |\n",
            s.name(),
            ranked
                .iter()
                .map(|c| {
                    let v = c.j_p50.value;
                    if v.abs() < 0.01 {
                        format!("{} {v:.4e}", c.name)
                    } else {
                        format!("{} {v:.0} s", c.name)
                    }
                })
                .collect::<Vec<_>>()
                .join(", "),
            stem(*s),
            stem(*s)
        ));
    }
    index.push_str(
        "\nThe measurements behind the concept pages, each rendered from its report in \
         `bench/results/`:\n\n",
    );
    for (p, text) in &results {
        crate::run::dir::write_atomic(&out.join(p.file), text.as_bytes())?;
        index.push_str(&format!("- [{}]({})\n", p.title, p.file));
    }
    crate::run::dir::write_atomic(&out.join("bench.md"), index.as_bytes())?;
    eprintln!(
        "wrote {} pages to {}",
        cards.len() + results.len() + 1,
        out.display()
    );
    Ok(())
}

/// Run `bench`.
pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    if let Some(BenchCommand::Pages { out, force }) = &args.command {
        return pages(out, *force);
    }
    if let Some(BenchCommand::Tune {
        suite,
        env,
        patients,
        oracle_patients,
        force,
    }) = args.command
    {
        let n = patients_of(suite, env, patients)?;
        let oracle_patients = oracle_patients.unwrap_or(if suite.has_oracle() {
            crate::bench::ORACLE_PATIENTS.min(n)
        } else {
            0
        });
        if oracle_patients > n || (oracle_patients > 0 && !suite.has_oracle()) {
            return Err(Error::invalid(
                "--oracle-patients",
                oracle_patients,
                if suite.has_oracle() {
                    format!("at most the {n} patients scored")
                } else {
                    format!("the `{}` suite has no oracle: pass 0", suite.name())
                },
            )
            .into());
        }
        let path = yardsticks_path(suite, env);
        crate::run::dir::refuse_existing("SUITE", [path.as_path()], force)?;
        eprintln!(
            "tuning the {} yardsticks on {} training patients",
            suite.name(),
            suite.training_patients()
        );
        let params = tune(suite)?;
        eprintln!("scoring them on {n} held-out patients ({})", env.name());
        let scores = score_yardsticks(suite, env, &params, n)?
            .iter()
            .map(|(y, s)| crate::bench::ScoreColumns::of(*y, s))
            .collect();
        let oracle = if oracle_patients > 0 {
            eprintln!("solving the oracle for {oracle_patients} held-out patients");
            let make = |e: &dyn crate::env::Env| yardstick(suite, Yardstick::Oracle, &params, e);
            let s = score(suite, env, &suite.held_out(oracle_patients), &make)?;
            Some(crate::bench::ScoreColumns::of(Yardstick::Oracle, &s))
        } else {
            None
        };
        let mut command = format!("neuroretract bench tune {}", suite.name());
        if env != EnvKind::Kinematic {
            command.push_str(&format!(" --env {}", env.name()));
        }
        if patients.is_some() {
            command.push_str(&format!(" --patients {n}"));
        }
        if suite.has_oracle() && oracle_patients != crate::bench::ORACLE_PATIENTS {
            command.push_str(&format!(" --oracle-patients {oracle_patients}"));
        }
        let file = Yardsticks {
            suite,
            command,
            commit: crate::bench::commit(),
            training_patients: suite.training_patients(),
            params,
            env,
            scores,
            oracle,
        };
        crate::run::dir::prepare_folder(path.parent().expect("a folder"))?;
        // Compact: the columns of 1000 patients stay a few tens of kB.
        let text = serde_json::to_string(&file)?;
        crate::run::dir::write_atomic(&path, format!("{text}\n").as_bytes())?;
        eprintln!("wrote {}", path.display());
        return Ok(());
    }
    let suite = args.suite.expect("clap requires the suite");
    let n = patients_of(suite, args.env, args.patients)?;
    if let Some(out) = &args.out {
        crate::run::dir::refuse_existing("--out", [out.as_path()], args.force)?;
    }
    if let Some(page) = &args.page {
        crate::run::dir::refuse_existing("--page", [page.as_path()], args.force)?;
    }
    if let Some(png) = &args.png {
        crate::run::dir::refuse_existing("--png", [png.as_path()], args.force)?;
    }
    if let Some(path) = &args.mcap {
        crate::record::check_mcap_target("--mcap", path, args.force)?;
        if args.controller.is_none() && args.agent.is_none() {
            return Err(Error::invalid(
                "--mcap",
                path.display(),
                "records the scored controller's episodes: give --controller or --agent",
            )
            .into());
        }
        if args.controller == Some(Yardstick::Oracle) {
            return Err(Error::invalid(
                "--mcap",
                path.display(),
                "the oracle's per-patient search is not recorded; score another controller",
            )
            .into());
        }
        if !(1..=n).contains(&args.mcap_patients) {
            return Err(Error::invalid(
                "--mcap-patients",
                args.mcap_patients,
                format!("must be from 1 to the {n} patients scored"),
            )
            .into());
        }
    }
    let file = Yardsticks::load_for(suite, args.env)?;
    let seeds = suite.held_out(n);
    let mcap = |name: &str,
                scores: &[crate::bench::PatientScore],
                make: &dyn Fn(&dyn crate::env::Env) -> crate::Result<Driven>|
     -> anyhow::Result<()> {
        match &args.mcap {
            Some(path) => {
                let m = args.mcap_patients;
                write_mcap(
                    path,
                    args.force,
                    suite,
                    args.env,
                    &seeds[..m],
                    &scores[..m],
                    name,
                    make,
                )
            }
            None => Ok(()),
        }
    };
    let scored = match (&args.controller, &args.agent) {
        (Some(y), _) => {
            let make = |e: &dyn crate::env::Env| yardstick(suite, *y, &file.params, e);
            let scores = score(suite, args.env, &seeds, &make)?;
            mcap(y.name(), &scores, &make)?;
            Some((format!("{} (run now)", y.name()), scores))
        }
        (None, Some(dir)) => {
            // Checked once here, so a wrong agent is refused before any work.
            let probe = args.env.build(&suite.config(), None)?;
            crate::bench::agent_policy(dir, probe.env_ref())?;
            let make = |e: &dyn crate::env::Env| -> crate::Result<Driven> {
                Ok(Driven::Env(Box::new(crate::bench::agent_policy(dir, e)?)))
            };
            let scores = score(suite, args.env, &seeds, &make)?;
            mcap("agent", &scores, &make)?;
            Some((format!("agent {}", dir.display()), scores))
        }
        (None, None) => None,
    };
    let (card, distributions) = crate::bench::scorecard_and_distributions(
        suite,
        args.env,
        &file,
        n,
        scored
            .as_ref()
            .map(|(name, s)| (name.as_str(), s.as_slice())),
        args.recompute,
    )?;
    if let Some(png) = &args.png {
        crate::bench::figure(&card, &distributions, png)?;
    }
    let json = serde_json::to_string_pretty(&card)?;
    if let Some(out) = &args.out {
        crate::run::dir::write_atomic(out, json.as_bytes())?;
    }
    if let Some(page) = &args.page {
        let mut command = String::from("neuroretract bench");
        for a in std::env::args().skip(2) {
            if a == "--force" {
                continue;
            }
            command.push(' ');
            command.push_str(&a);
        }
        let text = scorecard::page(&card, &command, &crate::bench::commit());
        crate::run::dir::write_atomic(page, text.as_bytes())?;
    }
    if args.json {
        println!("{json}");
    } else {
        print!("{}", scorecard::table(&card));
    }
    Ok(())
}
