//! `dtpo-train`: the command-line front end. [`cli`] parses and validates the arguments; this
//! file dispatches each subcommand to the library and turns errors into one line and exit code 2.

mod cli;

use anyhow::{Context, Result};
use cli::{Cli, Command, SweepArgs, TrainArgs};
use dtpo_train::paper::sweep;
use dtpo_train::sim::plant::PlantFailure;
use dtpo_train::store::layout::{RunKind, run_kind};
use dtpo_train::store::stop::{StopFlag, Stopped};
use dtpo_train::store::{baseline_run, distill_run, run};
use dtpo_train::tools::route::Train;
use dtpo_train::tools::{commands, routes};
use std::process::ExitCode;

fn main() -> ExitCode {
    let matches = <Cli as clap::CommandFactory>::command().get_matches();
    let mut cli = <Cli as clap::FromArgMatches>::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    if let (Command::Train(args), Some(("train", train))) = (&mut cli.command, matches.subcommand()) {
        args.given = cli::given_flags(train);
    }
    if let Some(timeout) = cli.bridge_timeout {
        dtpo_train::sim::deadline::set_default_timeout(timeout);
    }
    if let Some(workers) = cli.bridge_workers {
        dtpo_train::sim::deadline::set_default_workers(workers);
    }
    // A plant in another process (the gymnasium bridge) that dies or times out mid-run fails
    // with a `PlantFailure`: returned as an error by the library's run entry points, unwound
    // (without the panic hook) out of the others. Either way it is reported like any other
    // error, in one line with exit code 2, and a training run's last checkpoint is intact.
    let resume_hint = match &cli.command {
        Command::Train(a) => a.resume.clone().or_else(|| a.out.clone()),
        _ => None,
    };
    let result = match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| dispatch(cli))) {
        Ok(result) => result,
        Err(payload) => match payload.downcast::<PlantFailure>() {
            Ok(failure) => Err(anyhow::Error::new(*failure)),
            Err(other) => std::panic::resume_unwind(other),
        },
    };
    let result = result.map_err(|e| match (&resume_hint, e.downcast_ref::<PlantFailure>()) {
        (Some(dir), Some(failure)) => anyhow::anyhow!(
            "{failure}; the run is kept at its last checkpoint: dtpo-train train --resume {}",
            dir.display()
        ),
        _ => e,
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // SIGINT/SIGTERM: one line saying how to resume, and the shell's 130/143.
        Err(e) if e.downcast_ref::<Stopped>().is_some() => {
            eprintln!("dtpo-train: {e}");
            ExitCode::from(e.downcast_ref::<Stopped>().map_or(1, Stopped::exit_code))
        }
        Err(e) => {
            eprintln!("dtpo-train: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn dispatch(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Train(args) => train(*args),
        Command::Eval(a) => commands::eval(&a.tree, a.episodes, a.seed, a.initial_states.as_deref(), a.per_episode),
        Command::Show(a) => commands::show(&a.tree, a.dot),
        Command::Check(a) => commands::check(&a.tree, a.frac_bits, a.episodes, a.seed),
        Command::Sweep(a) => run_sweep(&a),
        Command::Polish(a) if a.thresholds => {
            routes::refine_tree(&a.tree, &a.out, a.episodes, a.seed, a.rounds, a.budget, a.screen)
        }
        Command::Polish(a) => commands::polish(&a.tree, &a.out, a.episodes, a.seed, a.rounds),
        Command::Report(a) => match a.table {
            Some(table) => {
                let md = dtpo_train::paper::tables::table(table, &a.dir)?;
                let figures = match &a.figures {
                    Some(out) => dtpo_train::paper::tables::figures(table, &a.dir, out)?,
                    None => Vec::new(),
                };
                print!("{md}");
                figures.iter().for_each(|png| eprintln!("{}", png.display()));
                Ok(())
            }
            None => dtpo_train::paper::report::write_report(&a.dir).map(|p| println!("{}", p.display())),
        },
        Command::Envs(a) => {
            print!("{}", commands::envs(a.json));
            Ok(())
        }
        Command::Fly(a) => commands::fly(&commands::FlyRequest {
            firmware: &a.firmware,
            qemu: a.qemu.as_deref(),
            tree: a.tree.as_deref(),
            env: a.env.as_deref(),
            episodes: a.episodes,
            seed: a.seed,
            initial_states: a.initial_states.as_deref(),
            noise: a.noise,
            noise_seed: a.noise_seed,
            per_episode: a.per_episode,
            record: a.record.as_deref(),
        }),
        Command::BenchBridge(a) => commands::bench_bridge(&a.env_id, a.envs, a.steps, a.repeat, &a.workers),
    }
}

fn run_sweep(a: &SweepArgs) -> Result<()> {
    let seeds = sweep::parse_seeds(&a.seeds).map_err(cli::flagged)?;
    let budget = sweep::Budget {
        max_iterations: a.max_iterations,
        simulation_steps: a.simulation_steps,
        evaluation_rollouts: a.evaluation_rollouts,
        total_timesteps: a.total_timesteps,
    };
    let jobs = sweep::jobs(a.study, &seeds, &budget);
    if a.print_commands {
        let exe = std::env::current_exe()
            .map(|p| p.display().to_string())
            .unwrap_or_else(|_| "dtpo-train".into());
        for job in &jobs {
            println!("{}", sweep::command_line(&exe, &a.out, job));
        }
        return Ok(());
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let (ran, skipped) = sweep::run(&a.out, &jobs, a.jobs.unwrap_or(cores))?;
    eprintln!("sweep: {ran} runs done, {skipped} were already complete");
    if a.report {
        println!("{}", dtpo_train::paper::report::write_report(&a.out)?.display());
    }
    Ok(())
}

fn train_baseline(args: &TrainArgs, stop: &StopFlag) -> Result<()> {
    let (trainer, dir, evaluations) = match &args.resume {
        Some(dir) => (
            baseline_run::resume(dir)?,
            dir.clone(),
            baseline_run::recorded_evaluations(dir),
        ),
        None => {
            let dir = args.out.clone().context("--out DIR is required")?;
            let trainer = baseline_run::start(args.baseline_config()?, &dir)?;
            let d = baseline_run::Evaluations::default();
            let evaluations = baseline_run::Evaluations {
                eval_interval: args.eval_interval.unwrap_or(d.eval_interval),
                evaluation_rollouts: args.evaluation_rollouts.unwrap_or(d.evaluation_rollouts),
            };
            baseline_run::record_evaluations(&dir, evaluations)?;
            (trainer, dir, evaluations)
        }
    };
    let total = trainer.config().num_iterations() as u64;
    let bar = if args.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(total)
    };
    let (episodes, every) = (evaluations.evaluation_rollouts, evaluations.eval_interval);
    let summary = baseline_run::run_to_end_every_or_stop(
        trainer,
        &dir,
        episodes,
        every,
        &mut |t, ret| {
            bar.set_position(t.iteration() as u64);
            if let Some(r) = ret {
                bar.set_message(format!("eval return {r:.1}"));
            }
        },
        stop,
    );
    bar.finish_and_clear();
    // summary.json without the per-episode returns: one line to read.
    let mut summary = serde_json::to_value(summary?)?;
    if let Some(obj) = summary.as_object_mut() {
        obj.remove("returns");
    }
    println!("{summary}");
    Ok(())
}

fn train(mut args: TrainArgs) -> Result<()> {
    // From here on SIGINT/SIGTERM stop the run after an iteration's checkpoint.
    let stop = dtpo_train::tools::signals::stop_on_signals()?;
    if let Some(dir) = &args.resume
        && let Some(record) = routes::recorded_route(dir)?
    {
        return train_route(&args, dir, &record, true, &stop);
    }
    let plan = match args.resume {
        Some(_) => None,
        None => Some(args.plan()?),
    };
    if let Some(cli::Plan::Route(plan)) = plan {
        let dir = args.out.clone().context("--out DIR is required")?;
        // The table's leaf budget is the training stage's `--max-leaf-nodes`, unless given.
        args.max_leaf_nodes = args.max_leaf_nodes.or(plan.leaves);
        args.max_iterations = args.max_iterations.or(plan.iterations);
        args.teacher_preset = args.teacher_preset.or(plan.teacher_preset);
        if plan.route.train == Train::Viper {
            args.eval_episodes = args.eval_episodes.or(plan.selection_episodes);
            args.simulation_steps = args.simulation_steps.or(plan.steps_per_iteration);
        }
        let mut refine = routes::RefineStage::with_budget(plan.budget);
        refine.episodes = plan.refine_episodes.unwrap_or(refine.episodes);
        refine.screen = plan.screen;
        let mut record = routes::RouteRecord::new(plan.route, refine);
        if let Some(r) = &mut record.rollout {
            r.iterations = args.rollout_iterations.unwrap_or(r.iterations);
            r.steps_per_iteration = args.rollout_steps.unwrap_or(r.steps_per_iteration);
            if r.iterations == 0 || r.steps_per_iteration == 0 {
                anyhow::bail!("--rollout-iterations and --rollout-steps must be at least 1");
            }
        }
        return train_route(&args, &dir, &record, false, &stop);
    }
    let resumed = args.resume.as_deref().and_then(run_kind);
    let resuming_distill = resumed == Some(RunKind::Distill);
    if resuming_distill || (args.resume.is_none() && args.algo == Some(cli::AlgoArg::Viper)) {
        let dir = args
            .resume
            .clone()
            .or_else(|| args.out.clone())
            .context("--out DIR is required")?;
        let config = if resuming_distill {
            None
        } else {
            Some(args.distill_config()?)
        };
        return routes::distill(
            config,
            args.teacher.clone(),
            args.teacher_preset.unwrap_or_default(),
            &dir,
            resuming_distill,
            args.quiet,
            &stop,
        );
    }
    let resuming_baseline = resumed == Some(RunKind::Baseline);
    if resuming_baseline || (args.resume.is_none() && args.is_baseline()) {
        return train_baseline(&args, &stop);
    }
    let (trainer, dir) = match &args.resume {
        Some(dir) => (run::resume(dir)?, dir.clone()),
        None => {
            let dir = args.out.clone().context("--out DIR is required")?;
            (run::start(args.tree_config()?, &dir)?, dir)
        }
    };
    println!("{}", train_tree(trainer, &dir, args.quiet, &stop)?);
    Ok(())
}

/// A tree run to its end, and the line `train` prints for it.
fn train_tree(
    trainer: dtpo_train::store::lock::Locked<dtpo_train::algo::dtpo::Trainer>,
    dir: &std::path::Path,
    quiet: bool,
    stop: &StopFlag,
) -> Result<serde_json::Value> {
    let mut progress = commands::ProgressBar::new(&trainer, quiet);
    let summary = run::run_to_end_or_stop(trainer, dir, &mut progress, stop);
    progress.finish();
    let summary = summary?;
    Ok(serde_json::json!({
        "tree": dir.join(run::TREE),
        "episodes": summary.episodes,
        "mean_return": summary.mean_return,
        "sem_return": summary.sem_return,
        "iterations": summary.iterations,
        "timesteps": summary.timesteps,
        "wall_seconds": summary.wall_seconds,
        "first_reach_target": summary.first_reach_target,
        "target_return": summary.target_return,
    }))
}

/// A route in `dir` (`tools::route`): its training stage, started (config.json then records
/// the route) or resumed unless it is over, then its refinement if it has one.
fn train_route(
    args: &TrainArgs,
    dir: &std::path::Path,
    record: &routes::RouteRecord,
    resume: bool,
    stop: &StopFlag,
) -> Result<()> {
    let route = record.route()?;
    if route.rollout && !resume {
        let plant = dtpo_train::sim::registry::make(&args.env_id)?;
        if plant.action_space().n().is_none() {
            anyhow::bail!(
                "--route {} distils by rollouts over discrete actions; {} has a box of actions",
                route.name(),
                args.env_id
            );
        }
    }
    let line = if resume && routes::trained(dir) {
        None
    } else {
        Some(match route.train {
            Train::Dtpo => {
                let trainer = if resume {
                    run::resume(dir)?
                } else {
                    let trainer = run::start(args.tree_config()?, dir)?;
                    routes::record_route(dir, record)?;
                    trainer
                };
                train_tree(trainer, dir, args.quiet, stop)?
            }
            Train::Viper => {
                let run = if resume {
                    distill_run::resume(dir)?
                } else {
                    let run = distill_run::start_with_preset(
                        args.distill_config()?,
                        args.teacher.clone(),
                        args.teacher_preset.unwrap_or_default(),
                        dir,
                    )?;
                    routes::record_route(dir, record)?;
                    run
                };
                routes::distill_stage(run, dir, args.quiet, stop)?
            }
        })
    };
    let line = match (&record.refine, line) {
        (None, Some(line)) => line,
        (None, None) => anyhow::bail!("{}: a route without refinement keeps no trained tree", dir.display()),
        (Some(stage), _) => {
            if !args.quiet {
                eprintln!("refining the trained tree (at most {} trees evaluated)", stage.budget);
            }
            let line = routes::refine_stage(dir, route, stage, stop)?;
            if route.rollout {
                if !args.quiet {
                    eprintln!("distilling the refined tree's rollout policy");
                }
                let rollout = record.rollout.unwrap_or_default();
                routes::rollout_stage(dir, route, stage, &rollout, stop)?
            } else {
                line
            }
        }
    };
    println!("{line}");
    Ok(())
}
