//! `dtpo-train`: the command-line front end. It only parses arguments and calls the library.

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use dtpo_train::config::{Algo, ObsEncodingConfig, Preset, Selection, TrainConfig};
use dtpo_train::plant::PlantFailure;
use dtpo_train::rpo::{RpoConfig, Variant};
use dtpo_train::{commands, rpo_run, run, sweep};
use std::path::PathBuf;
use std::process::ExitCode;

/// Train, evaluate and inspect decision-tree policies (DTPO-c and DTPO) on gymnasium-exact plants.
#[derive(Debug, Parser)]
#[command(name = "dtpo-train", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Train a tree; writes DIR/tree.json, DIR/metrics.csv, DIR/config.json and a checkpoint.
    Train(Box<TrainArgs>),
    /// Fly the deterministic policy of a tree.json and print its returns as JSON.
    Eval(EvalArgs),
    /// Print a tree as readable rules (or Graphviz with --dot).
    Show(ShowArgs),
    /// Tell whether an f32 tree survives fixed-point observations on a device.
    Check(CheckArgs),
    /// Fly a firmware in the simulated hardware-in-the-loop rig (frames over its stdin/stdout, or a UART in QEMU).
    Fly(FlyArgs),
    /// Tune a DTPO-c tree's leaf means on fixed start states, keeping its structure.
    Polish(PolishArgs),
    /// Run one of the paper's experiment grids (restartable; one run per core).
    Sweep(SweepArgs),
    /// Write DIR/report.md with the paper's tables and plots for a sweep directory.
    Report(ReportArgs),
    /// List the plants `--env` knows: spaces, episode length, solve threshold.
    Envs(EnvsArgs),
    /// Steps per second of a gymnasium env through the bridge against gymnasium's own vector env.
    BenchBridge(BenchBridgeArgs),
}

#[derive(Debug, Args)]
struct BenchBridgeArgs {
    /// The bridged environment.
    #[arg(long = "env", default_value = "gym:CartPole-v1")]
    env_name: String,
    /// Environments stepped per message (and in gymnasium's vector env).
    #[arg(long, default_value_t = 16)]
    envs: usize,
    /// Environment steps to time, in all.
    #[arg(long, default_value_t = 200_000)]
    steps: usize,
    /// Timings of each, in turns; the best of each is reported.
    #[arg(long, default_value_t = 5)]
    repeat: usize,
}

#[derive(Debug, Args)]
struct EnvsArgs {
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// Every algorithm `train` knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum AlgoArg {
    /// DTPO-c: Gaussian leaves on the continuous torque.
    #[value(name = "dtpo-c")]
    DtpoC,
    /// Discrete DTPO on K evenly spaced torques.
    Dtpo,
    /// CleanRL's RPO (neural baseline, Table 5; box action spaces).
    Rpo,
    /// CleanRL's PPO (neural baseline): Gaussian on a box plant, categorical (ppo.py) on a
    /// discrete one.
    Ppo,
}

#[derive(Debug, Args)]
struct SweepArgs {
    /// Which grid.
    #[arg(long, value_enum)]
    study: sweep::Study,
    /// Seeds, e.g. 1-6 or 1,2,3.
    #[arg(long, default_value = "1-6")]
    seeds: String,
    /// The sweep directory (DIR/<setting>/seed<N>).
    #[arg(long)]
    out: PathBuf,
    /// Runs at a time (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Print one command per line instead of running (for GNU parallel or a Slurm array).
    #[arg(long)]
    print_commands: bool,
    /// Reduced budget: iterations of tree runs.
    #[arg(long)]
    max_iterations: Option<usize>,
    /// Reduced budget: steps per iteration of tree runs.
    #[arg(long)]
    simulation_steps: Option<usize>,
    /// Reduced budget: total steps of RPO/PPO runs.
    #[arg(long)]
    total_timesteps: Option<u64>,
    /// Episodes of every final evaluation.
    #[arg(long)]
    evaluation_rollouts: Option<usize>,
    /// Write the report when the sweep ends.
    #[arg(long)]
    report: bool,
}

#[derive(Debug, Args)]
struct PolishArgs {
    /// The tree.json to polish.
    tree: PathBuf,
    /// Where to write the polished tree.json.
    #[arg(long)]
    out: PathBuf,
    /// Search start states (the training selection set of --seed); `--preset best` polishes with
    /// the same number.
    #[arg(long, default_value_t = dtpo_train::polish::DEFAULT_EPISODES)]
    episodes: usize,
    /// Seed of the search and final start states.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Passes over the leaves (as `--preset best`).
    #[arg(long, default_value_t = dtpo_train::polish::DEFAULT_ROUNDS)]
    rounds: usize,
}

#[derive(Debug, Args)]
struct ReportArgs {
    /// The sweep directory.
    dir: PathBuf,
}

#[derive(Debug, Args)]
struct FlyArgs {
    /// The freestanding firmware binary (with --qemu: the firmware's ELF).
    #[arg(long)]
    firmware: PathBuf,
    /// Fly a Cortex-M firmware in `qemu-system-arm -M MACHINE` over its UART (mps2-an386,
    /// microbit) instead of running a host binary.
    #[arg(long, value_name = "MACHINE")]
    qemu: Option<String>,
    /// A tree.json to compare with: every episode's return must equal `dtpo-train eval`'s.
    #[arg(long)]
    tree: Option<PathBuf>,
    /// The plant to fly (`dtpo-train envs`): the tree's by default, else Pendulum-v1.
    #[arg(long)]
    env: Option<String>,
    /// Episodes (start states drawn from --seed like `eval`).
    #[arg(long, default_value_t = 20)]
    episodes: usize,
    /// Seed of the start states.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// A JSON list of the plant's start states instead (Pendulum-v1: [θ, θ̇] pairs).
    #[arg(long, conflicts_with_all = ["episodes", "seed"])]
    initial_states: Option<PathBuf>,
    /// Corrupt this share of the sensor frames.
    #[arg(long)]
    noise: Option<f64>,
    /// Seed of the corruption.
    #[arg(long, default_value_t = 7)]
    noise_seed: u64,
    /// Also print every episode's return.
    #[arg(long)]
    per_episode: bool,
    /// Save the bytes sent to the firmware here (to replay them under callgrind).
    #[arg(long)]
    record: Option<PathBuf>,
}

#[derive(Debug, Args)]
struct TrainArgs {
    /// Output directory.
    #[arg(long, required_unless_present = "resume")]
    out: Option<PathBuf>,
    /// Continue the run in this directory from its checkpoint (other flags are ignored).
    #[arg(long, conflicts_with = "out")]
    resume: Option<PathBuf>,
    /// Starting point: `paper` reproduces the reference, `default` fixes its defects, `best`
    /// adds the measured improvements [default: best, tuned for the plant].
    #[arg(long, value_enum)]
    preset: Option<Preset>,
    /// Algorithm [default: dtpo-c for continuous actions, dtpo for discrete ones].
    #[arg(long, value_enum)]
    algo: Option<AlgoArg>,
    /// Environment.
    #[arg(long = "env", alias = "env-name", default_value = "Pendulum-v1")]
    env_name: String,
    /// Discrete actions K (with --algo dtpo).
    #[arg(long = "actions", alias = "num-discrete-actions")]
    num_discrete_actions: Option<usize>,
    /// Add a zero torque when the K-grid lacks one.
    #[arg(long)]
    add_zero_action: bool,
    /// Depth limit of the tree.
    #[arg(long)]
    max_depth: Option<usize>,
    /// Leaf budget.
    #[arg(long)]
    max_leaf_nodes: Option<usize>,
    /// Iterations.
    #[arg(long)]
    max_iterations: Option<usize>,
    /// Environment steps per iteration.
    #[arg(long)]
    simulation_steps: Option<usize>,
    /// Parallel environments.
    #[arg(long)]
    num_envs: Option<usize>,
    /// Tree candidates per iteration.
    #[arg(long)]
    max_policy_updates: Option<usize>,
    /// PPO clip ε.
    #[arg(long)]
    ppo_epsilon: Option<f64>,
    /// Tree target step η.
    #[arg(long)]
    learning_rate: Option<f64>,
    /// Discount γ.
    #[arg(long)]
    gamma: Option<f64>,
    /// GAE λ.
    #[arg(long)]
    gae_lambda: Option<f64>,
    /// Normalize advantages (true/false).
    #[arg(long)]
    normalize_advantage: Option<bool>,
    /// Entropy early-stop threshold (the paper preset hard-codes 0.01 like the reference).
    #[arg(long)]
    early_stop_entropy: Option<f64>,
    /// Episodes of the final evaluation.
    #[arg(long)]
    evaluation_rollouts: Option<usize>,
    /// Iterations before the first tree update.
    #[arg(long)]
    warmup_iterations: Option<usize>,
    /// Anneal η linearly to 0.
    #[arg(long)]
    anneal_lr: bool,
    /// Linear value function.
    #[arg(long)]
    use_linear_value_function: bool,
    /// Global L2 clip of the gradient matrix (DTPO-c); `none` to disable.
    #[arg(long)]
    grad_clip_norm: Option<String>,
    /// Seed.
    #[arg(long)]
    seed: Option<u64>,
    /// What the tree sees: f32, or fixed:N (N fraction bits, default 16).
    #[arg(long)]
    obs_encoding: Option<ObsEncodingConfig>,
    /// Evaluate every this many iterations (RPO/PPO too, default 1 there; give it again on --resume).
    #[arg(long)]
    eval_interval: Option<usize>,
    /// Episodes per in-training evaluation.
    #[arg(long)]
    eval_episodes: Option<usize>,
    /// Candidate scoring: fresh start states each time (reference) or a fixed set.
    #[arg(long, value_enum)]
    selection: Option<Selection>,
    /// Clip of the value update around V_old, in reward units (reference 0.2); `none` = off.
    #[arg(long)]
    value_clip: Option<String>,
    /// Multiply rewards by this for GAE and the critic.
    #[arg(long)]
    reward_scale: Option<f64>,
    /// DTPO-c leaf σ: the reference's schedule, or learned per leaf.
    #[arg(long, value_parser = ["schedule", "learned"])]
    sigma: Option<String>,
    /// Floor of a learned σ.
    #[arg(long, default_value_t = 0.1)]
    min_std: f64,
    /// Fraction of the run after which the σ schedule decays linearly to 0.1 (reference 0.75).
    #[arg(long)]
    sigma_decay_start: Option<f64>,
    /// Bootstrap with V(final observation) at the time limit instead of treating it as terminal.
    #[arg(long)]
    bootstrap_truncation: Option<bool>,
    /// Also try the current structure with re-estimated leaves each iteration.
    #[arg(long)]
    refine: bool,
    /// Value-function epochs per iteration.
    #[arg(long)]
    value_epochs: Option<usize>,
    /// After training, polish the leaf means on this many search start states (0 = off).
    #[arg(long)]
    polish_episodes: Option<usize>,
    /// Value-function Adam learning rate.
    #[arg(long)]
    value_learning_rate: Option<f64>,
    /// RPO/PPO: total environment steps.
    #[arg(long)]
    total_timesteps: Option<u64>,
    /// RPO/PPO: steps per iteration.
    #[arg(long)]
    num_steps: Option<usize>,
    /// RPO/PPO: minibatches per epoch.
    #[arg(long)]
    num_minibatches: Option<usize>,
    /// RPO/PPO: epochs per iteration.
    #[arg(long)]
    update_epochs: Option<usize>,
    /// RPO/PPO: per-minibatch advantage normalization (true/false).
    #[arg(long)]
    norm_adv: Option<bool>,
    /// RPO/PPO: policy clip.
    #[arg(long)]
    clip_coef: Option<f64>,
    /// RPO/PPO: clipped value loss (true/false).
    #[arg(long)]
    clip_vloss: Option<bool>,
    /// RPO/PPO: entropy coefficient.
    #[arg(long)]
    ent_coef: Option<f64>,
    /// RPO/PPO: value-loss coefficient.
    #[arg(long)]
    vf_coef: Option<f64>,
    /// RPO/PPO: global gradient-norm clip.
    #[arg(long)]
    max_grad_norm: Option<f64>,
    /// RPO/PPO: early stop of the epochs above this approximate KL.
    #[arg(long)]
    target_kl: Option<f64>,
    /// RPO: uniform noise ±alpha on the mean during the update.
    #[arg(long)]
    rpo_alpha: Option<f64>,
    /// RPO/PPO: anneal the learning rate (true/false; default true).
    #[arg(long = "anneal")]
    rpo_anneal_lr: Option<bool>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

impl TrainArgs {
    /// The defaults of the CleanRL script for `--algo` on `--env` (`rpo_continuous_action.py`,
    /// `ppo_continuous_action.py`, or `ppo.py` on a discrete plant), with the flags given.
    fn rpo_config(&self) -> Result<RpoConfig> {
        let variant = if self.algo == Some(AlgoArg::Ppo) {
            Variant::Ppo
        } else {
            Variant::Rpo
        };
        let plant = dtpo_train::registry::make(&self.env_name).map_err(anyhow::Error::msg)?;
        let mut c = RpoConfig::for_plant(variant, plant.as_ref()).map_err(anyhow::Error::msg)?;
        macro_rules! set {
            ($($f:ident),*) => { $( if let Some(v) = self.$f { c.$f = v; } )* };
        }
        set!(
            total_timesteps,
            num_envs,
            num_steps,
            num_minibatches,
            update_epochs,
            norm_adv,
            clip_coef,
            clip_vloss,
            ent_coef,
            vf_coef,
            max_grad_norm,
            learning_rate,
            gamma,
            gae_lambda,
            seed
        );
        if self.rpo_alpha.is_some() {
            c.rpo_alpha = self.rpo_alpha.unwrap_or(c.rpo_alpha);
        }
        if let Some(v) = self.rpo_anneal_lr {
            c.anneal_lr = v;
        }
        c.target_kl = self.target_kl.or(c.target_kl);
        c.validate_for(&c.env_id, &plant.actions())
            .map_err(anyhow::Error::msg)?;
        Ok(c)
    }

    fn config(&self) -> Result<TrainConfig> {
        let preset = self.preset.unwrap_or(Preset::Best);
        let mut c = if dtpo_train::gym::gym_id(&self.env_name).is_some() {
            // A bridged plant: its actions (so its algorithm) are known once the bridge is up.
            let algo = match self.algo {
                Some(AlgoArg::Dtpo) => Algo::Dtpo,
                Some(_) => Algo::DtpoC,
                None => {
                    let plant = dtpo_train::registry::make(&self.env_name).map_err(anyhow::Error::msg)?;
                    dtpo_train::registry::tree_algo_for(&plant.actions())
                }
            };
            TrainConfig::for_env(&self.env_name, preset, algo)
        } else {
            let plant = dtpo_train::registry::lookup(&self.env_name)
                .map_err(|e| anyhow::anyhow!("--env {}: {e}", self.env_name))?;
            let algo = match self.algo {
                Some(AlgoArg::Dtpo) => Algo::Dtpo,
                Some(_) => Algo::DtpoC,
                None => plant.natural_algo(),
            };
            TrainConfig::for_plant(plant, preset, algo)
        };
        macro_rules! set {
            ($($f:ident),*) => { $( if let Some(v) = self.$f { c.$f = v; } )* };
        }
        set!(
            num_discrete_actions,
            max_leaf_nodes,
            max_iterations,
            simulation_steps,
            num_envs,
            max_policy_updates,
            ppo_epsilon,
            learning_rate,
            gamma,
            gae_lambda,
            normalize_advantage,
            early_stop_entropy,
            evaluation_rollouts,
            warmup_iterations,
            seed,
            obs_encoding,
            eval_interval,
            eval_episodes,
            selection,
            reward_scale,
            value_epochs,
            value_learning_rate,
            polish_episodes,
            sigma_decay_start,
            bootstrap_truncation
        );
        if let Some(v) = &self.value_clip {
            c.value_clip = match v.as_str() {
                "none" => None,
                x => Some(
                    x.parse()
                        .with_context(|| format!("--value-clip {x}: expected a number or none"))?,
                ),
            };
        }
        match self.sigma.as_deref() {
            Some("learned") => c.sigma = dtpo_train::config::SigmaMode::Learned { min_std: self.min_std },
            Some(_) => c.sigma = dtpo_train::config::SigmaMode::Schedule,
            None => {}
        }
        c.refine |= self.refine;
        if self.max_depth.is_some() {
            c.max_depth = self.max_depth;
        }
        c.add_zero_action |= self.add_zero_action;
        c.anneal_lr |= self.anneal_lr;
        c.use_linear_value_function |= self.use_linear_value_function;
        if let Some(g) = &self.grad_clip_norm {
            c.grad_clip_norm = match g.as_str() {
                "none" => None,
                v => Some(
                    v.parse()
                        .with_context(|| format!("--grad-clip-norm {v}: expected a number or none"))?,
                ),
            };
        }
        c.validate().map_err(anyhow::Error::msg)?;
        Ok(c)
    }
}

#[derive(Debug, Args)]
struct EvalArgs {
    /// The tree.json to fly.
    tree: PathBuf,
    /// Episodes (start states drawn from --seed like training's final evaluation).
    #[arg(long, default_value_t = 1000)]
    episodes: usize,
    /// Seed of the start states.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// A JSON list of [θ, θ̇] start states instead.
    #[arg(long, conflicts_with_all = ["episodes", "seed"])]
    initial_states: Option<PathBuf>,
    /// Also print every episode's return.
    #[arg(long)]
    per_episode: bool,
}

#[derive(Debug, Args)]
struct ShowArgs {
    /// The tree.json.
    tree: PathBuf,
    /// Graphviz DOT instead of rules.
    #[arg(long)]
    dot: bool,
}

#[derive(Debug, Args)]
struct CheckArgs {
    /// The tree.json.
    tree: PathBuf,
    /// Fraction bits of the device's fixed point.
    #[arg(long, default_value_t = 16)]
    frac_bits: u8,
    /// Closed-loop episodes to visit states with.
    #[arg(long, default_value_t = 100)]
    episodes: usize,
    /// Seed of their start states.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // A plant in another process (the gymnasium bridge) that dies mid-run panics with a
    // `PlantFailure` (its `step` cannot return an error); that is reported like any other error,
    // in one line with exit code 2, and a training run's last checkpoint is intact.
    let resume_hint = match &cli.command {
        Command::Train(a) => a.resume.clone().or_else(|| a.out.clone()),
        _ => None,
    };
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if info.payload().downcast_ref::<PlantFailure>().is_none() {
            default_hook(info);
        }
    }));
    let result = match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| dispatch(cli))) {
        Ok(result) => result,
        Err(payload) => match payload.downcast::<PlantFailure>() {
            Ok(failure) => Err(match resume_hint {
                Some(dir) => anyhow::anyhow!(
                    "{failure}; the run is kept at its last checkpoint: dtpo-train train --resume {}",
                    dir.display()
                ),
                None => anyhow::anyhow!("{failure}"),
            }),
            Err(other) => std::panic::resume_unwind(other),
        },
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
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
        Command::Polish(a) => commands::polish(&a.tree, &a.out, a.episodes, a.seed, a.rounds),
        Command::Report(a) => dtpo_train::report::write_report(&a.dir).map(|p| println!("{}", p.display())),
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
        Command::BenchBridge(a) => commands::bench_bridge(&a.env_name, a.envs, a.steps, a.repeat),
    }
}

fn run_sweep(a: &SweepArgs) -> Result<()> {
    let seeds = sweep::parse_seeds(&a.seeds).map_err(anyhow::Error::msg)?;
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
        println!("{}", dtpo_train::report::write_report(&a.out)?.display());
    }
    Ok(())
}

fn train_rpo(args: &TrainArgs) -> Result<()> {
    let (trainer, dir) = match &args.resume {
        Some(dir) => (rpo_run::resume(dir)?, dir.clone()),
        None => {
            let dir = args.out.clone().context("--out DIR is required")?;
            (rpo_run::start(args.rpo_config()?, &dir)?, dir)
        }
    };
    let total = trainer.config().num_iterations() as u64;
    let bar = if args.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(total)
    };
    let episodes = args.evaluation_rollouts.unwrap_or(1000);
    let every = args.eval_interval.unwrap_or(1);
    let summary = rpo_run::run_to_end_every(trainer, &dir, episodes, every, &mut |t, ret| {
        bar.set_position(t.iteration() as u64);
        if let Some(r) = ret {
            bar.set_message(format!("eval return {r:.1}"));
        }
    })?;
    bar.finish_and_clear();
    let mut summary = summary;
    if let Some(obj) = summary.as_object_mut() {
        obj.remove("returns");
    }
    println!("{summary}");
    Ok(())
}

fn train(args: TrainArgs) -> Result<()> {
    let resuming_rpo = args.resume.as_deref().is_some_and(rpo_run::is_rpo_run);
    if resuming_rpo || (args.resume.is_none() && matches!(args.algo, Some(AlgoArg::Rpo | AlgoArg::Ppo))) {
        return train_rpo(&args);
    }
    let (trainer, dir) = match &args.resume {
        Some(dir) => (run::resume(dir)?, dir.clone()),
        None => {
            let dir = args.out.clone().context("--out DIR is required")?;
            (run::start(args.config()?, &dir)?, dir)
        }
    };
    let mut progress = commands::ProgressBar::new(&trainer, args.quiet);
    let summary = run::run_to_end(trainer, &dir, &mut progress)?;
    progress.finish();
    println!(
        "{}",
        serde_json::json!({
            "tree": dir.join(run::TREE),
            "episodes": summary.episodes,
            "mean_return": summary.mean_return,
            "sem_return": summary.sem_return,
            "iterations": summary.iterations,
            "timesteps": summary.timesteps,
            "wall_seconds": summary.wall_seconds,
            "first_reach_target": summary.first_reach_target.map(|(t, s)| serde_json::json!({"timesteps": t, "wall_seconds": s})),
            "target_return": summary.target_return,
        })
    );
    Ok(())
}
