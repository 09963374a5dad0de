//! The command line: the raw flags of every subcommand (clap), grouped in the help, and their
//! translation into validated library configurations with the library's field names spelled
//! as flags in errors.

use anyhow::{Result, bail};
use clap::{Args, Parser, Subcommand};
use dtpo_train::algo::baselines::{BaselineConfig, BaselinePreset, Normalize, Variant};
use dtpo_train::algo::refine::screen_fits;
use dtpo_train::config::{Algo, ObsEncodingConfig, Preset, Selection, SigmaMode, TrainConfig};
use dtpo_train::paper::sweep;
use dtpo_train::sim::{gym, registry};
use dtpo_train::tools::route::{self, Route, Train};
use std::path::PathBuf;

/// Train, evaluate and inspect decision-tree policies (DTPO-c and DTPO) on gymnasium-exact plants.
#[derive(Debug, Parser)]
#[command(name = "dtpo-train", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    /// Seconds the gymnasium bridge may take to answer one request before it is killed (and the
    /// run exits with 2, its last checkpoint kept) [default: $DTPO_BRIDGE_TIMEOUT, else 60].
    #[arg(long, global = true, value_name = "SECS", value_parser = dtpo_train::sim::deadline::parse_seconds)]
    pub bridge_timeout: Option<std::time::Duration>,
    /// Python worker processes of the gymnasium bridge: a message's environments are split over
    /// them, so that several cores step the plant; results are the same for any number
    /// [default: $DTPO_BRIDGE_WORKERS, else 2 on the landers and 1 elsewhere].
    #[arg(long, global = true, value_name = "W", value_parser = dtpo_train::sim::deadline::parse_workers)]
    pub bridge_workers: Option<usize>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Train a tree; writes DIR/tree.json, DIR/metrics.csv, DIR/config.json and a checkpoint.
    Train(Box<TrainArgs>),
    /// Simulate the deterministic policy of a tree.json on its plant and print its returns as JSON.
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
    /// Write DIR/report.md with the paper's tables and plots for a sweep directory, or print
    /// one study's table (--table).
    Report(ReportArgs),
    /// List the plants `--env` knows: spaces, episode length, solve threshold.
    Envs(EnvsArgs),
    /// Steps per second of a gymnasium env through the bridge against gymnasium's own vector env.
    BenchBridge(BenchBridgeArgs),
}

#[derive(Debug, Args)]
pub struct BenchBridgeArgs {
    /// The bridged environment.
    #[arg(long = "env", default_value = "gym:CartPole-v1")]
    pub env_id: String,
    /// Environments stepped per message (and in gymnasium's vector env).
    #[arg(long, default_value_t = 16)]
    pub envs: usize,
    /// Environment steps to time, in all.
    #[arg(long, default_value_t = 200_000)]
    pub steps: usize,
    /// Timings of each, in turns; the best of each is reported.
    #[arg(long, default_value_t = 5)]
    pub repeat: usize,
    /// The bridge's worker processes, one timing each, side by side (e.g. 1,2); the first is
    /// also compared with the vector env.
    #[arg(long, value_delimiter = ',', default_value = "1,2", value_parser = dtpo_train::sim::deadline::parse_workers)]
    pub workers: Vec<usize>,
}

#[derive(Debug, Args)]
pub struct EnvsArgs {
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Every algorithm `train` knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum AlgoArg {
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
    /// Distillation of a PPO/RPO teacher (--teacher DIR, else one trained first in DIR/teacher)
    /// into a tree: VIPER (DAgger with Q-gap resampling; --weighting dagger: plain DAgger).
    Viper,
}

#[derive(Debug, Args)]
pub struct SweepArgs {
    /// Which grid.
    #[arg(long, value_enum)]
    pub study: sweep::Study,
    /// Seeds, e.g. 1-6 or 1,2,3.
    #[arg(long, default_value = "1-6")]
    pub seeds: String,
    /// The sweep directory (DIR/<setting>/seed<N>).
    #[arg(long)]
    pub out: PathBuf,
    /// Runs at a time (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Print one command per line instead of running (for GNU parallel or a Slurm array).
    #[arg(long)]
    pub print_commands: bool,
    /// Reduced budget: iterations of tree runs.
    #[arg(long)]
    pub max_iterations: Option<usize>,
    /// Reduced budget: steps per iteration of tree runs.
    #[arg(long)]
    pub simulation_steps: Option<usize>,
    /// Reduced budget: total steps of RPO/PPO runs.
    #[arg(long)]
    pub total_timesteps: Option<u64>,
    /// Episodes of every final evaluation.
    #[arg(long)]
    pub evaluation_rollouts: Option<usize>,
    /// Write the report when the sweep ends.
    #[arg(long)]
    pub report: bool,
}

#[derive(Debug, Args)]
pub struct PolishArgs {
    /// The tree.json to polish.
    pub tree: PathBuf,
    /// Where to write the polished tree.json.
    #[arg(long)]
    pub out: PathBuf,
    /// Search start states (the training selection set of --seed); `--preset best` polishes with
    /// the same number.
    #[arg(long, default_value_t = dtpo_train::config::POLISH_EPISODES)]
    pub episodes: usize,
    /// Seed of the search and final start states.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Passes over the leaves (as `--preset best`).
    #[arg(long, default_value_t = dtpo_train::config::POLISH_ROUNDS)]
    pub rounds: usize,
    /// Also tune the thresholds (and a discrete tree's leaf actions), judged on return.
    #[arg(long)]
    pub thresholds: bool,
    /// With --thresholds: at most this many candidate trees evaluated.
    #[arg(long, default_value_t = 4000, requires = "thresholds")]
    pub budget: usize,
    /// With --thresholds: judge each candidate first on this many of the --episodes; only one
    /// strictly better there than the current tree runs the rest [default: all, no screening].
    #[arg(long, value_name = "K", requires = "thresholds")]
    pub screen: Option<usize>,
}

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// The sweep directory.
    pub dir: PathBuf,
    /// Print this study's markdown table to stdout instead of writing DIR/report.md.
    #[arg(long, value_enum)]
    pub table: Option<dtpo_train::paper::tables::Table>,
    /// With --table sizes: also write a figure per plant into this directory (PNG and SVG).
    #[arg(long, value_name = "OUTDIR", requires = "table")]
    pub figures: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct FlyArgs {
    /// The freestanding firmware binary (with --qemu: the firmware's ELF).
    #[arg(long)]
    pub firmware: PathBuf,
    /// Fly a Cortex-M firmware in `qemu-system-arm -M MACHINE` over its UART (mps2-an386,
    /// microbit) instead of running a host binary.
    #[arg(long, value_name = "MACHINE")]
    pub qemu: Option<String>,
    /// A tree.json to compare with: every episode's return must equal `dtpo-train eval`'s.
    #[arg(long)]
    pub tree: Option<PathBuf>,
    /// The plant to fly (`dtpo-train envs`): the tree's by default, else Pendulum-v1.
    #[arg(long)]
    pub env: Option<String>,
    /// Episodes (start states drawn from --seed like `eval`).
    #[arg(long, default_value_t = 20)]
    pub episodes: usize,
    /// Seed of the start states.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// A JSON list of the plant's start states instead (Pendulum-v1: [θ, θ̇] pairs).
    #[arg(long, conflicts_with_all = ["episodes", "seed"])]
    pub initial_states: Option<PathBuf>,
    /// Corrupt this share of the sensor frames.
    #[arg(long)]
    pub noise: Option<f64>,
    /// Seed of the corruption.
    #[arg(long, default_value_t = 7)]
    pub noise_seed: u64,
    /// Also print every episode's return.
    #[arg(long)]
    pub per_episode: bool,
    /// Save the bytes sent to the firmware here (to replay them under callgrind).
    #[arg(long)]
    pub record: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Output directory.
    #[arg(long, required_unless_present = "resume", help_heading = "Run")]
    pub out: Option<PathBuf>,
    /// Continue the run in this directory from its checkpoint (other flags are ignored).
    #[arg(long, conflicts_with = "out", help_heading = "Run")]
    pub resume: Option<PathBuf>,
    /// Starting point: `paper` reproduces the reference, `default` fixes its defects, `best`
    /// adds the measured improvements [default: best, tuned for the plant].
    #[arg(long, value_enum, help_heading = "Run")]
    pub preset: Option<Preset>,
    /// Exactly this algorithm, no route [default: the route's; DTPO is dtpo-c on continuous
    /// actions, dtpo on discrete ones].
    #[arg(long, value_enum, help_heading = "Run")]
    pub algo: Option<AlgoArg>,
    /// Which stages to run: `auto` takes the plant's measured best (docs/guide.md, "Routes";
    /// with --preset: dtpo), `dtpo` or `viper` trains only, `+refine` then refines the trained
    /// tree's thresholds and leaves [default: auto].
    #[arg(long, value_enum, help_heading = "Run")]
    pub route: Option<RouteArg>,
    /// Environment.
    #[arg(
        long = "env",
        alias = "env-name",
        default_value = "Pendulum-v1",
        help_heading = "Run"
    )]
    pub env_id: String,
    /// Discrete actions K (with --algo dtpo).
    #[arg(
        long = "actions",
        alias = "num-discrete-actions",
        help_heading = "Tree (--algo dtpo-c, dtpo)"
    )]
    pub num_discrete_actions: Option<usize>,
    /// Add a zero torque when the K-grid lacks one.
    #[arg(long, help_heading = "Tree (--algo dtpo-c, dtpo)")]
    pub add_zero_action: bool,
    /// Depth limit of the tree.
    #[arg(long, help_heading = "Tree (--algo dtpo-c, dtpo)")]
    pub max_depth: Option<usize>,
    /// Leaf budget.
    #[arg(long, help_heading = "Tree (--algo dtpo-c, dtpo)")]
    pub max_leaf_nodes: Option<usize>,
    /// Iterations.
    #[arg(long, help_heading = "Tree (--algo dtpo-c, dtpo)")]
    pub max_iterations: Option<usize>,
    /// Environment steps per iteration.
    #[arg(long, help_heading = "Tree (--algo dtpo-c, dtpo)")]
    pub simulation_steps: Option<usize>,
    /// Parallel environments.
    #[arg(long, help_heading = "Shared by the tree and the neural baselines")]
    pub num_envs: Option<usize>,
    /// Tree candidates per iteration.
    #[arg(long, help_heading = "Tree (--algo dtpo-c, dtpo)")]
    pub max_policy_updates: Option<usize>,
    /// PPO clip ε of the policy surrogate (the tree's, or RPO/PPO's `clip_coef`).
    #[arg(
        long,
        alias = "clip-coef",
        help_heading = "Shared by the tree and the neural baselines"
    )]
    pub ppo_epsilon: Option<f64>,
    /// The learning rate: the tree's target step η (dtpo-c, dtpo), or the networks' Adam rate
    /// (rpo, ppo). The tree's critic has its own, --value-learning-rate.
    #[arg(long, help_heading = "Shared by the tree and the neural baselines")]
    pub learning_rate: Option<f64>,
    /// Discount γ.
    #[arg(long, help_heading = "Shared by the tree and the neural baselines")]
    pub gamma: Option<f64>,
    /// GAE λ.
    #[arg(long, help_heading = "Shared by the tree and the neural baselines")]
    pub gae_lambda: Option<f64>,
    /// Normalize advantages (true/false): over the batch for a tree, per minibatch for RPO/PPO.
    #[arg(
        long,
        alias = "norm-adv",
        help_heading = "Shared by the tree and the neural baselines"
    )]
    pub normalize_advantage: Option<bool>,
    /// Entropy early-stop threshold (the paper preset hard-codes 0.01 like the reference).
    #[arg(long, help_heading = "Tree (--algo dtpo-c, dtpo)")]
    pub early_stop_entropy: Option<f64>,
    /// Episodes of the final evaluation.
    #[arg(long, help_heading = "Run")]
    pub evaluation_rollouts: Option<usize>,
    /// Iterations before the first tree update.
    #[arg(long, help_heading = "Tree (--algo dtpo-c, dtpo)")]
    pub warmup_iterations: Option<usize>,
    /// Anneal the learning rate linearly to 0 (alone: true) [default: false for a tree, true for
    /// RPO/PPO].
    #[arg(long, alias = "anneal", num_args = 0..=1, default_missing_value = "true", help_heading = "Shared by the tree and the neural baselines")]
    pub anneal_lr: Option<bool>,
    /// Linear value function.
    #[arg(long, help_heading = "Tree (--algo dtpo-c, dtpo)")]
    pub use_linear_value_function: bool,
    /// Global L2 clip of the gradient: DTPO-c's per-sample gradient matrix (`none` to disable),
    /// or RPO/PPO's network gradient.
    #[arg(
        long,
        alias = "max-grad-norm",
        help_heading = "Shared by the tree and the neural baselines"
    )]
    pub grad_clip_norm: Option<Limit>,
    /// Seed.
    #[arg(long, help_heading = "Run")]
    pub seed: Option<u64>,
    /// What the tree sees: f32, or fixed:N (N fraction bits, default 16).
    #[arg(long, help_heading = "Tree (--algo dtpo-c, dtpo)")]
    pub obs_encoding: Option<ObsEncodingConfig>,
    /// Evaluate every this many iterations (RPO/PPO too, default 1 there; recorded for --resume).
    #[arg(long, help_heading = "Run")]
    pub eval_interval: Option<usize>,
    /// Episodes per in-training evaluation.
    #[arg(long, help_heading = "Run")]
    pub eval_episodes: Option<usize>,
    /// Candidate scoring: fresh start states each time (reference) or a fixed set.
    #[arg(long, value_enum, help_heading = "Tree (--algo dtpo-c, dtpo)")]
    pub selection: Option<Selection>,
    /// Clip of the value update around V_old, in reward units (reference 0.2); `none` = off.
    #[arg(long, help_heading = "Tree (--algo dtpo-c, dtpo)")]
    pub value_clip: Option<Limit>,
    /// Multiply rewards by this for GAE and the critic.
    #[arg(long, help_heading = "Tree (--algo dtpo-c, dtpo)")]
    pub reward_scale: Option<f64>,
    /// DTPO-c leaf σ: the reference's schedule, or learned per leaf.
    #[arg(long, value_parser = ["schedule", "learned"], help_heading = "Tree (--algo dtpo-c, dtpo)")]
    pub sigma: Option<String>,
    /// Floor of a learned σ.
    #[arg(long, default_value_t = 0.1, help_heading = "Tree (--algo dtpo-c, dtpo)")]
    pub min_std: f64,
    /// Fraction of the run after which the σ schedule decays linearly to 0.1 (reference 0.75).
    #[arg(long, help_heading = "Tree (--algo dtpo-c, dtpo)")]
    pub sigma_decay_start: Option<f64>,
    /// Bootstrap with V(final observation) at the time limit instead of treating it as terminal.
    #[arg(long, help_heading = "Tree (--algo dtpo-c, dtpo)")]
    pub bootstrap_truncation: Option<bool>,
    /// Also try the current structure with re-estimated leaves each iteration.
    #[arg(long, help_heading = "Tree (--algo dtpo-c, dtpo)")]
    pub refine: bool,
    /// Value-function epochs per iteration.
    #[arg(long, help_heading = "Tree (--algo dtpo-c, dtpo)")]
    pub value_epochs: Option<usize>,
    /// After training, polish the leaf means on this many search start states (0 = off).
    #[arg(long, help_heading = "Tree (--algo dtpo-c, dtpo)")]
    pub polish_episodes: Option<usize>,
    /// Value-function Adam learning rate.
    #[arg(long, help_heading = "Tree (--algo dtpo-c, dtpo)")]
    pub value_learning_rate: Option<f64>,
    /// RPO/PPO: total environment steps.
    #[arg(long, help_heading = "Neural baselines (--algo rpo, ppo)")]
    pub total_timesteps: Option<u64>,
    /// RPO/PPO: steps per iteration.
    #[arg(long, help_heading = "Neural baselines (--algo rpo, ppo)")]
    pub num_steps: Option<usize>,
    /// RPO/PPO: minibatches per epoch.
    #[arg(long, help_heading = "Neural baselines (--algo rpo, ppo)")]
    pub num_minibatches: Option<usize>,
    /// RPO/PPO: epochs per iteration.
    #[arg(long, help_heading = "Neural baselines (--algo rpo, ppo)")]
    pub update_epochs: Option<usize>,
    /// RPO/PPO: clipped value loss (true/false).
    #[arg(long, help_heading = "Neural baselines (--algo rpo, ppo)")]
    pub clip_vloss: Option<bool>,
    /// RPO/PPO: entropy coefficient.
    #[arg(long, help_heading = "Neural baselines (--algo rpo, ppo)")]
    pub ent_coef: Option<f64>,
    /// RPO/PPO: value-loss coefficient.
    #[arg(long, help_heading = "Neural baselines (--algo rpo, ppo)")]
    pub vf_coef: Option<f64>,
    /// RPO/PPO: early stop of the epochs above this approximate KL.
    #[arg(long, help_heading = "Neural baselines (--algo rpo, ppo)")]
    pub target_kl: Option<f64>,
    /// RPO: uniform noise ±alpha on the mean during the update.
    #[arg(long, help_heading = "Neural baselines (--algo rpo, ppo)")]
    pub rpo_alpha: Option<f64>,
    /// RPO/PPO: observation and reward normalization: script (CleanRL's: per environment on a
    /// box, none on discrete actions), off, or shared (SB3's VecNormalize over all environments)
    /// [default: the preset's].
    #[arg(
        long,
        value_name = "script|off|shared",
        help_heading = "Neural baselines (--algo rpo, ppo)"
    )]
    pub normalize: Option<Normalize>,
    /// The hyperparameters of the network (of --algo ppo/rpo, and of the teacher --algo viper
    /// trains first): script (the CleanRL script's, with the plant's tuned preset) or zoo (the SB3
    /// rl-baselines3-zoo's PPO: Acrobot-v1 and the two bridged landers) [default: script, or the
    /// route's].
    #[arg(long, value_name = "script|zoo", help_heading = "Distillation (--algo viper)")]
    pub teacher_preset: Option<BaselinePreset>,
    /// The teacher: an RPO/PPO run directory, or a tree (a tree.json, or a run directory holding
    /// one) of a discrete plant, improved by rollouts [default: PPO trained first in DIR/teacher].
    #[arg(long, value_name = "DIR|TREE", help_heading = "Distillation (--algo viper)")]
    pub teacher: Option<PathBuf>,
    /// The algorithm of a teacher trained first [default: ppo on discrete actions, rpo (1 M
    /// steps) on a box, but ppo (the zoo's) on gym:LunarLanderContinuous-v3].
    #[arg(long, value_parser = ["ppo", "rpo"], help_heading = "Distillation (--algo viper)")]
    pub teacher_algo: Option<String>,
    /// How visited states are weighted: viper (resampled by the teacher's Q-gap proxy) or dagger.
    #[arg(long, value_parser = ["viper", "dagger"], help_heading = "Distillation (--algo viper)")]
    pub weighting: Option<String>,
    /// Refine the selected tree's thresholds and leaves with at most this many evaluations.
    #[arg(long, help_heading = "Distillation (--algo viper)")]
    pub refine_budget: Option<usize>,
    /// Rows resampled from the aggregated data set for each fit (viper weighting).
    #[arg(long, help_heading = "Distillation (--algo viper)")]
    pub max_samples: Option<usize>,
    /// The refinement stage of a `+refine` route: at most this many candidate trees evaluated
    /// [default: 4000].
    #[arg(long, help_heading = "Refinement (--route dtpo+refine, viper+refine)")]
    pub budget: Option<usize>,
    /// The refinement stage: its selection episodes (start states of the run's seed that the
    /// final evaluation never sees) [default: 200].
    #[arg(
        long,
        value_name = "N",
        help_heading = "Refinement (--route dtpo+refine, viper+refine)"
    )]
    pub refine_episodes: Option<usize>,
    /// The refinement stage: judge each candidate first on the first K of its episodes, and run
    /// the rest only for one better there than the current tree [default: the route's, else no
    /// screening].
    #[arg(
        long,
        value_name = "K",
        help_heading = "Refinement (--route dtpo+refine, viper+refine)"
    )]
    pub refine_screen: Option<usize>,
    /// The rollout stage of `--route dtpo+refine+rollout`: DAgger iterations [default: 15].
    #[arg(long, help_heading = "Rollout stage (--route dtpo+refine+rollout)")]
    pub rollout_iterations: Option<usize>,
    /// The rollout stage: steps rolled out (each one labelled by rollouts) per iteration
    /// [default: 10000].
    #[arg(long, help_heading = "Rollout stage (--route dtpo+refine+rollout)")]
    pub rollout_steps: Option<usize>,
    /// No progress bar.
    #[arg(long, help_heading = "Run")]
    pub quiet: bool,
    /// The flags given on the command line, as (clap id, long name): see [`given_flags`].
    #[arg(skip)]
    pub given: Vec<(String, String)>,
}

/// The routes `--route` names ([`dtpo_train::tools::route`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum RouteArg {
    /// The plant's row of the route table, else DTPO then refinement.
    Auto,
    /// DTPO with the plant's preset.
    Dtpo,
    /// Distillation of a PPO/RPO teacher.
    Viper,
    /// DTPO, then refinement of the trained tree.
    #[value(name = "dtpo+refine")]
    DtpoRefine,
    /// Distillation, then refinement.
    #[value(name = "viper+refine")]
    ViperRefine,
    /// DTPO, refinement, then the refined tree's rollout policy distilled and refined (a
    /// plant with discrete actions).
    #[value(name = "dtpo+refine+rollout")]
    DtpoRefineRollout,
}

impl RouteArg {
    fn route(self) -> Option<Route> {
        match self {
            RouteArg::Auto => None,
            RouteArg::Dtpo => Some(Route::DTPO),
            RouteArg::Viper => Some(Route::VIPER),
            RouteArg::DtpoRefine => Some(Route::DTPO_REFINE),
            RouteArg::ViperRefine => Some(Route::VIPER_REFINE),
            RouteArg::DtpoRefineRollout => Some(Route::DTPO_REFINE_ROLLOUT),
        }
    }
}

/// The flags of `train` given on the command line (not defaulted), as (clap id, `--long`
/// name without the dashes), from the subcommand's matches.
pub fn given_flags(train: &clap::ArgMatches) -> Vec<(String, String)> {
    use clap::CommandFactory;
    let cmd = Cli::command();
    let Some(sub) = cmd.find_subcommand("train") else {
        return Vec::new();
    };
    sub.get_arguments()
        .filter(|a| train.try_contains_id(a.get_id().as_str()).unwrap_or(false))
        .filter(|a| train.value_source(a.get_id().as_str()) == Some(clap::parser::ValueSource::CommandLine))
        .map(|a| {
            let id = a.get_id().as_str().to_owned();
            let long = a.get_long().map_or_else(|| id.replace('_', "-"), str::to_owned);
            (id, long)
        })
        .collect()
}

/// What a new `train` runs: exactly one algorithm (`--algo`), or a route.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Plan {
    /// `--algo`: that algorithm, no chain (what `train` did before routes).
    Algo(AlgoArg),
    /// A route and its settings.
    Route(route::Plan),
}

/// Flags of every route and algorithm (the run's own).
const RUN_FLAGS: &[&str] = &[
    "out",
    "resume",
    "env_id",
    "seed",
    "quiet",
    "route",
    "algo",
    "bridge_timeout",
    "bridge_workers",
];
/// Flags of the DTPO training stage.
const DTPO_FLAGS: &[&str] = &[
    "preset",
    "num_discrete_actions",
    "add_zero_action",
    "max_depth",
    "max_leaf_nodes",
    "max_iterations",
    "simulation_steps",
    "num_envs",
    "max_policy_updates",
    "ppo_epsilon",
    "learning_rate",
    "gamma",
    "gae_lambda",
    "normalize_advantage",
    "early_stop_entropy",
    "evaluation_rollouts",
    "warmup_iterations",
    "anneal_lr",
    "use_linear_value_function",
    "grad_clip_norm",
    "obs_encoding",
    "eval_interval",
    "eval_episodes",
    "selection",
    "value_clip",
    "reward_scale",
    "sigma",
    "min_std",
    "sigma_decay_start",
    "bootstrap_truncation",
    "refine",
    "value_epochs",
    "polish_episodes",
    "value_learning_rate",
];
/// Flags of the distillation stage (what [`TrainArgs::distill_config`] reads).
const VIPER_FLAGS: &[&str] = &[
    "max_iterations",
    "simulation_steps",
    "max_leaf_nodes",
    "eval_episodes",
    "evaluation_rollouts",
    "refine_budget",
    "max_samples",
    "teacher",
    "teacher_algo",
    "teacher_preset",
    "weighting",
    "total_timesteps",
];
/// Flags of the refinement stage.
const REFINE_FLAGS: &[&str] = &["budget", "refine_episodes", "refine_screen"];
/// Flags of the rollout stage.
const ROLLOUT_FLAGS: &[&str] = &["rollout_iterations", "rollout_steps"];

fn route_accepts(r: Route, id: &str) -> bool {
    let train = match r.train {
        Train::Dtpo => DTPO_FLAGS,
        Train::Viper => VIPER_FLAGS,
    };
    RUN_FLAGS.contains(&id)
        || train.contains(&id)
        || (r.refine && REFINE_FLAGS.contains(&id))
        || (r.rollout && ROLLOUT_FLAGS.contains(&id))
}

/// `Some(v)` of each listed flag overwrites the config's field of the same name (or, with
/// `flag => field`, of that name).
macro_rules! set {
    ($args:expr => $c:expr; $($flag:ident $(=> $field:ident)?),* $(,)?) => {
        $( set!(@one $args, $c, $flag $(, $field)?); )*
    };
    (@one $args:expr, $c:expr, $flag:ident) => {
        if let Some(v) = $args.$flag {
            $c.$flag = v;
        }
    };
    (@one $args:expr, $c:expr, $flag:ident, $field:ident) => {
        if let Some(v) = $args.$flag {
            $c.$field = v;
        }
    };
}

/// A flag's number, or `none` for no limit.
#[derive(Clone, Copy, Debug)]
pub struct Limit(pub Option<f64>);

impl std::str::FromStr for Limit {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "none" => Ok(Limit(None)),
            x => x
                .parse()
                .map(|v| Limit(Some(v)))
                .map_err(|_| format!("expected a number or none, got {x:?}")),
        }
    }
}

/// The flag that sets a configuration field (of [`TrainConfig`] or [`BaselineConfig`]).
pub fn flag(field: &str) -> String {
    let name = match field {
        "env_id" => "env",
        "num_discrete_actions" => "actions",
        "clip_coef" => "ppo-epsilon",
        "norm_adv" => "normalize-advantage",
        "max_grad_norm" => "grad-clip-norm",
        other => return format!("--{}", other.replace('_', "-")),
    };
    format!("--{name}")
}

/// A distillation's field as its flag.
fn flagged_distill(e: &dtpo_train::Error) -> anyhow::Error {
    anyhow::anyhow!(e.with_field_names(|f| match f {
        "iterations" => "--max-iterations".into(),
        "steps_per_iteration" => "--simulation-steps".into(),
        other => flag(other),
    }))
}

/// A library error as the command line says it: configuration fields spelled as flags.
pub fn flagged(e: dtpo_train::Error) -> anyhow::Error {
    anyhow::anyhow!(e.with_field_names(flag))
}

impl TrainArgs {
    /// What a new run runs: `--algo` exactly, else `--route` (auto: the plant's row of the
    /// route table, or with `--preset` plain DTPO). A flag that configures no stage of the route
    /// is an error naming it and the route.
    pub fn plan(&self) -> Result<Plan> {
        if let Some(algo) = self.algo {
            let algo_name =
                clap::ValueEnum::to_possible_value(&algo).map_or_else(String::new, |v| v.get_name().to_owned());
            if let Some(r) = self.route.and_then(RouteArg::route) {
                bail!(
                    "--algo {algo_name} conflicts with --route {}: --algo runs exactly that algorithm, --route a chain of stages; give one",
                    r.name()
                );
            }
            if let Some((_, long)) = self
                .given
                .iter()
                .find(|(id, _)| REFINE_FLAGS.contains(&id.as_str()) || ROLLOUT_FLAGS.contains(&id.as_str()))
            {
                bail!(
                    "--{long} configures a route's refinement or rollout stage; --algo {algo_name} runs neither (use --route dtpo+refine, viper+refine or dtpo+refine+rollout)"
                );
            }
            return Ok(Plan::Algo(algo));
        }
        let (mut plan, why) = match self.route.and_then(RouteArg::route) {
            // A bridged lander's trees have the 32 leaves of its preset on every route, as on
            // the auto one (distillation's own default is 16), and its distillation and
            // refinement the settings measured there.
            Some(r) => (route::Plan::named(r, &self.env_id), format!("--route {}", r.name())),
            None if self.preset.is_some() => (
                route::Plan {
                    route: Route::DTPO,
                    leaves: None,
                    iterations: None,
                    teacher_preset: None,
                    selection_episodes: None,
                    steps_per_iteration: None,
                    budget: route::REFINE_BUDGET,
                    refine_episodes: None,
                    screen: None,
                },
                "the route --preset implies; --route dtpo+refine adds the refinement".to_owned(),
            ),
            None => {
                let plan = route::auto(&self.env_id);
                let why = format!("the auto route of {}; --route or --algo picks another", self.env_id);
                (plan, why)
            }
        };
        if let Some((_, long)) = self.given.iter().find(|(id, _)| !route_accepts(plan.route, id)) {
            bail!("--{long} configures no stage of route {} ({why})", plan.route.name());
        }
        if let Some(b) = self.budget {
            plan.budget = b;
        }
        plan.refine_episodes = self.refine_episodes.or(plan.refine_episodes);
        let episodes = plan.refine_episodes.unwrap_or(dtpo_train::config::POLISH_EPISODES);
        if episodes == 0 {
            bail!("--refine-episodes must be at least 1");
        }
        // The route's own screen applies only below the episodes asked for; a given one is
        // checked as given.
        plan.screen = match self.refine_screen {
            Some(k) => Some(k),
            None => plan.screen.filter(|&k| screen_fits(k, episodes)),
        };
        if let Some(k) = plan.screen.filter(|&k| !screen_fits(k, episodes)) {
            bail!(
                "--refine-screen {k} must be at least 1 and below the refinement's {episodes} selection episodes (--refine-episodes)"
            );
        }
        Ok(Plan::Route(plan))
    }

    /// The algorithm of a new run.
    pub fn is_baseline(&self) -> bool {
        matches!(self.algo, Some(AlgoArg::Rpo | AlgoArg::Ppo))
    }

    /// The defaults of the CleanRL script for `--algo` on `--env` (`rpo_continuous_action.py`,
    /// `ppo_continuous_action.py`, or `ppo.py` on a discrete plant), with the flags given.
    pub fn baseline_config(&self) -> Result<BaselineConfig> {
        let variant = if self.algo == Some(AlgoArg::Ppo) {
            Variant::Ppo
        } else {
            Variant::Rpo
        };
        let plant = registry::make(&self.env_id)?;
        let preset = self.teacher_preset.unwrap_or_default();
        let mut c = BaselineConfig::for_plant_preset(variant, plant.as_ref(), preset).map_err(flagged)?;
        set!(self => c;
            total_timesteps, num_envs, num_steps, num_minibatches, update_epochs,
            normalize_advantage => norm_adv, ppo_epsilon => clip_coef, clip_vloss, ent_coef,
            vf_coef, learning_rate, gamma, gae_lambda, seed, rpo_alpha, anneal_lr, normalize,
        );
        match self.grad_clip_norm {
            Some(Limit(Some(v))) => c.max_grad_norm = v,
            Some(Limit(None)) => bail!("--grad-clip-norm none: RPO/PPO always clip the gradient norm"),
            None => {}
        }
        c.target_kl = self.target_kl.or(c.target_kl);
        c.validate_for(&c.env_id, &plant.action_space()).map_err(flagged)?;
        Ok(c)
    }

    /// A distillation of `--env` with the flags given: `--max-iterations` DAgger iterations of
    /// `--simulation-steps` steps, `--max-leaf-nodes`, `--eval-episodes` selection episodes,
    /// `--total-timesteps` of a teacher trained first.
    pub fn distill_config(&self) -> Result<dtpo_train::algo::distill::DistillConfig> {
        use dtpo_train::algo::distill::{DistillConfig, Weighting};
        if gym::gym_id(&self.env_id).is_none() {
            registry::lookup(&self.env_id).map_err(|e| anyhow::anyhow!("--env {}: {e}", self.env_id))?;
        }
        let plant = registry::make(&self.env_id)?;
        let mut c = DistillConfig::for_actions(&self.env_id, &plant.action_space());
        match self.teacher_algo.as_deref() {
            Some("ppo") => c.teacher_algo = Variant::Ppo,
            Some(_) => c.teacher_algo = Variant::Rpo,
            None => {}
        }
        set!(self => c;
            seed, max_iterations => iterations, simulation_steps => steps_per_iteration,
            max_leaf_nodes, eval_episodes, evaluation_rollouts, refine_budget, max_samples,
        );
        c.teacher_timesteps = self.total_timesteps;
        if self.weighting.as_deref() == Some("dagger") {
            c.weighting = Weighting::Dagger;
        }
        c.validate().map_err(|e| flagged_distill(&e))?;
        Ok(c)
    }

    /// The preset (`--preset`, default `best`) for `--env` and `--algo`, with the flags given.
    pub fn tree_config(&self) -> Result<TrainConfig> {
        let preset = self.preset.unwrap_or(Preset::Best);
        let algo = |natural: &dyn Fn() -> Result<Algo>| match self.algo {
            Some(AlgoArg::Dtpo) => Ok(Algo::Dtpo),
            Some(_) => Ok(Algo::DtpoC),
            None => natural(),
        };
        let mut c = if gym::gym_id(&self.env_id).is_some() {
            // A bridged plant: its actions (so its algorithm) are known once the bridge is up.
            let algo = algo(&|| {
                let plant = registry::make(&self.env_id)?;
                Ok(registry::tree_algo_for(&plant.action_space()))
            })?;
            registry::config_for(&self.env_id, preset, algo)
        } else {
            let plant = registry::lookup(&self.env_id).map_err(|e| anyhow::anyhow!("--env {}: {e}", self.env_id))?;
            plant.config(preset, algo(&|| Ok(plant.natural_algo()))?)
        };
        set!(self => c;
            num_discrete_actions, max_leaf_nodes, max_iterations, simulation_steps, num_envs,
            max_policy_updates, ppo_epsilon, learning_rate, gamma, gae_lambda,
            normalize_advantage, early_stop_entropy, evaluation_rollouts, warmup_iterations,
            seed, obs_encoding, eval_interval, eval_episodes, selection, reward_scale,
            value_epochs, value_learning_rate, polish_episodes, sigma_decay_start,
            bootstrap_truncation, anneal_lr,
        );
        if let Some(Limit(v)) = self.value_clip {
            c.value_clip = v;
        }
        if let Some(Limit(v)) = self.grad_clip_norm {
            c.grad_clip_norm = v;
        }
        match self.sigma.as_deref() {
            Some("learned") => c.sigma = SigmaMode::Learned { min_std: self.min_std },
            Some(_) => c.sigma = SigmaMode::Schedule,
            None => {}
        }
        c.refine |= self.refine;
        if self.max_depth.is_some() {
            c.max_depth = self.max_depth;
        }
        c.add_zero_action |= self.add_zero_action;
        c.use_linear_value_function |= self.use_linear_value_function;
        c.validate().map_err(flagged)?;
        Ok(c)
    }
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The tree.json to evaluate.
    pub tree: PathBuf,
    /// Episodes (start states drawn from --seed like training's final evaluation).
    #[arg(long, default_value_t = 1000)]
    pub episodes: usize,
    /// Seed of the start states.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// A JSON list of the plant's start states instead (Pendulum-v1: [θ, θ̇] pairs).
    #[arg(long, conflicts_with_all = ["episodes", "seed"])]
    pub initial_states: Option<PathBuf>,
    /// Also print every episode's return.
    #[arg(long)]
    pub per_episode: bool,
}

#[derive(Debug, Args)]
pub struct ShowArgs {
    /// The tree.json.
    pub tree: PathBuf,
    /// Graphviz DOT instead of rules.
    #[arg(long)]
    pub dot: bool,
}

#[derive(Debug, Args)]
pub struct CheckArgs {
    /// The tree.json.
    pub tree: PathBuf,
    /// Fraction bits of the device's fixed point.
    #[arg(long, default_value_t = 16)]
    pub frac_bits: u8,
    /// Closed-loop episodes to visit states with.
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    /// Seed of their start states.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The flags only `--algo rpo|ppo` reads: no route has a stage for them.
    const BASELINE_ONLY: &[&str] = &[
        "num_steps",
        "num_minibatches",
        "update_epochs",
        "clip_vloss",
        "ent_coef",
        "vf_coef",
        "target_kl",
        "rpo_alpha",
        "normalize",
    ];

    #[test]
    fn every_train_flag_belongs_to_a_stage_or_to_the_baselines() {
        use clap::CommandFactory;
        let cmd = Cli::command();
        let train = cmd.find_subcommand("train").unwrap();
        let lists = [
            RUN_FLAGS,
            DTPO_FLAGS,
            VIPER_FLAGS,
            REFINE_FLAGS,
            ROLLOUT_FLAGS,
            BASELINE_ONLY,
        ];
        for arg in train.get_arguments() {
            let id = arg.get_id().as_str();
            if id == "help" || id == "given" {
                continue;
            }
            assert!(
                lists.iter().any(|l| l.contains(&id)),
                "--{id}: add it to the list of its stage"
            );
        }
        for id in lists.concat() {
            if id != "bridge_timeout" && id != "bridge_workers" {
                assert!(train.get_arguments().any(|a| a.get_id() == id), "{id}: no such flag");
            }
        }
    }
    fn plan_of(line: &[&str]) -> route::Plan {
        let line = [line, &["--out", "unused"]].concat();
        let cli = Cli::try_parse_from(line).unwrap();
        let Command::Train(args) = cli.command else {
            panic!("not train")
        };
        match args.plan().unwrap() {
            Plan::Route(p) => p,
            Plan::Algo(a) => panic!("{a:?}: not a route"),
        }
    }

    #[test]
    fn an_explicit_route_on_a_bridged_lander_keeps_its_leaf_budget() {
        for env in ["gym:LunarLander-v3", "gym:LunarLanderContinuous-v3"] {
            for route in ["viper", "viper+refine"] {
                let p = plan_of(&["dtpo-train", "train", "--env", env, "--route", route]);
                assert_eq!(p.leaves, Some(32), "{env} --route {route}");
                // The distillation the auto route measured best there, as the auto route has it.
                let auto = route::auto(env);
                assert_eq!(
                    (p.steps_per_iteration, p.selection_episodes),
                    (auto.steps_per_iteration, auto.selection_episodes),
                    "{env} --route {route}"
                );
            }
        }
        let p = plan_of(&[
            "dtpo-train",
            "train",
            "--env",
            "gym:LunarLanderContinuous-v3",
            "--route",
            "viper",
        ]);
        assert_eq!((p.steps_per_iteration, p.selection_episodes), (Some(40_000), Some(100)));

        // The discrete lander's refinement: the budget and screen measured there, unless given.
        let p = plan_of(&[
            "dtpo-train",
            "train",
            "--env",
            "gym:LunarLander-v3",
            "--route",
            "dtpo+refine",
        ]);
        assert_eq!((p.budget, p.screen), (3000, Some(50)));
        let line = [
            "dtpo-train",
            "train",
            "--env",
            "gym:LunarLander-v3",
            "--route",
            "viper+refine",
        ];
        let p = plan_of(&[&line[..], &["--budget", "300", "--refine-screen", "20"]].concat());
        assert_eq!((p.budget, p.screen), (300, Some(20)));
        // Fewer episodes than the route's screen: no screening, rather than a refusal of a
        // flag not given.
        let p = plan_of(&[&line[..], &["--refine-episodes", "50"]].concat());
        assert_eq!((p.refine_episodes, p.screen), (Some(50), None));
        // A native plant's explicit route keeps each stage's own default.
        let p = plan_of(&["dtpo-train", "train", "--env", "CartPole-v1", "--route", "viper+refine"]);
        assert_eq!((p.leaves, p.budget, p.screen), (None, route::REFINE_BUDGET, None));
    }
}
