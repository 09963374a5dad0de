//! `dtpo-train`: the command-line front end. It only parses arguments and calls the library.

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use dtpo_train::config::{Algo, ObsEncodingConfig, Preset, Selection, TrainConfig};
use dtpo_train::{commands, run};
use std::path::PathBuf;
use std::process::ExitCode;

/// Train, evaluate and inspect decision-tree policies (DTPO-c and DTPO) on Pendulum-v1.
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
    /// Fly a firmware binary in the simulated hardware-in-the-loop rig (frames over its stdin/stdout).
    Fly(FlyArgs),
}

#[derive(Debug, Args)]
struct FlyArgs {
    /// The freestanding firmware binary.
    #[arg(long)]
    firmware: PathBuf,
    /// A tree.json to compare with: every episode's return must equal `dtpo-train eval`'s.
    #[arg(long)]
    tree: Option<PathBuf>,
    /// Episodes (start states drawn from --seed like `eval`).
    #[arg(long, default_value_t = 20)]
    episodes: usize,
    /// Seed of the start states.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// A JSON list of [θ, θ̇] start states instead.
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
    /// Starting point: `paper` reproduces the reference, `default` fixes its defects.
    #[arg(long, value_enum, default_value = "default")]
    preset: Preset,
    /// Algorithm.
    #[arg(long, value_enum, default_value = "dtpo-c")]
    algo: Algo,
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
    /// Evaluate every this many iterations.
    #[arg(long)]
    eval_interval: Option<usize>,
    /// Episodes per in-training evaluation.
    #[arg(long)]
    eval_episodes: Option<usize>,
    /// Candidate scoring: fresh start states each time (reference) or a fixed set.
    #[arg(long, value_enum)]
    selection: Option<Selection>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

impl TrainArgs {
    fn config(&self) -> Result<TrainConfig> {
        let mut c = TrainConfig::preset(self.preset, self.algo);
        c.env_name = self.env_name.clone();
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
            selection
        );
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
    let result = match cli.command {
        Command::Train(args) => train(*args),
        Command::Eval(a) => commands::eval(&a.tree, a.episodes, a.seed, a.initial_states.as_deref(), a.per_episode),
        Command::Show(a) => commands::show(&a.tree, a.dot),
        Command::Check(a) => commands::check(&a.tree, a.frac_bits, a.episodes, a.seed),
        Command::Fly(a) => commands::fly(&commands::FlyRequest {
            firmware: &a.firmware,
            tree: a.tree.as_deref(),
            episodes: a.episodes,
            seed: a.seed,
            initial_states: a.initial_states.as_deref(),
            noise: a.noise,
            noise_seed: a.noise_seed,
            per_episode: a.per_episode,
            record: a.record.as_deref(),
        }),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("dtpo-train: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn train(args: TrainArgs) -> Result<()> {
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
            "first_reach_minus_200": summary.first_reach_200.map(|(t, s)| serde_json::json!({"timesteps": t, "wall_seconds": s})),
        })
    );
    Ok(())
}
