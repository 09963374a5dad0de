//! Training configuration: every hyperparameter of the paper's Tables 3–4, the presets, and the
//! switches between the reference's behaviour and its fixes.

use crate::error::Error;
use serde::{Deserialize, Serialize};

/// Which algorithm trains the tree.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Algo {
    /// DTPO-c: Gaussian leaves on the continuous torque.
    #[cfg_attr(feature = "cli", value(name = "dtpo-c"))]
    DtpoC,
    /// Discrete DTPO on K evenly spaced torques.
    #[cfg_attr(feature = "cli", value(name = "dtpo"))]
    Dtpo,
}

/// What the tree sees.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ObsEncodingConfig {
    /// Raw `f32` observations.
    F32,
    /// Quantized to signed 32-bit fixed point with this many fraction bits.
    Fixed(u8),
}

impl std::str::FromStr for ObsEncodingConfig {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "f32" => Ok(ObsEncodingConfig::F32),
            "fixed" => Ok(ObsEncodingConfig::Fixed(dtpo_core::FixedPoint::DEFAULT_FRAC_BITS)),
            _ => match s.strip_prefix("fixed:").map(str::parse::<u8>) {
                Some(Ok(n)) if dtpo_core::FixedPoint::new(n).is_some() => Ok(ObsEncodingConfig::Fixed(n)),
                _ => Err(format!("expected f32, fixed or fixed:N with N in 0..=31, got {s:?}")),
            },
        }
    }
}

impl std::fmt::Display for ObsEncodingConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ObsEncodingConfig::F32 => f.write_str("f32"),
            ObsEncodingConfig::Fixed(n) => write!(f, "fixed:{n}"),
        }
    }
}

/// How candidate trees are scored every `eval_interval` iterations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Selection {
    /// The reference: fresh random start states each time (so the best tree is partly the luckiest draw).
    Fresh,
    /// The same start states every time (common random numbers), disjoint from the final evaluation's.
    Fixed,
}

/// Where the leaves' σ comes from (DTPO-c).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SigmaMode {
    /// The reference: σ = 1 until 75 % of the run, then linear to 0.1; the fitted log σ is discarded.
    Schedule,
    /// Keep each leaf's fitted log σ (the paper's future work), clipped to `[ln min_std, 2]`.
    Learned {
        /// The floor that keeps exploration alive.
        min_std: f64,
    },
}

/// Search start states of a leaf polish, in `--preset best` and in `dtpo-train polish`: the one
/// setting the README's polish figures were measured with.
pub const POLISH_EPISODES: usize = 200;

/// Passes of a leaf polish over the leaves, likewise.
pub const POLISH_ROUNDS: usize = 4;

/// Where the reference's σ schedule starts to decay.
pub const PAPER_SIGMA_DECAY_START: f64 = 0.75;

/// The most episodes an in-training evaluation may have (`--eval-episodes`): their start states
/// are drawn when a run starts or resumes, so a checkpoint asking for 2^40 would otherwise abort
/// the trainer for want of memory.
pub const MAX_EVAL_EPISODES: usize = 100_000;

fn paper_sigma_decay_start() -> f64 {
    PAPER_SIGMA_DECAY_START
}

/// Every knob of a training run. Names follow the paper's tables.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// The plant's id: a registered plant (`dtpo-train envs`) or the caller's own. (Read from
    /// `env_name` too, the key of config.json files written before it was renamed.)
    #[serde(alias = "env_name")]
    pub env_id: String,
    /// Algorithm.
    pub algo: Algo,
    /// Discrete actions K (DTPO only).
    pub num_discrete_actions: usize,
    /// Add a zero torque when the K-grid lacks one (DTPO only).
    pub add_zero_action: bool,
    /// Tree depth limit.
    pub max_depth: Option<usize>,
    /// Leaf budget.
    pub max_leaf_nodes: usize,
    /// Environment steps per iteration (the batch), across all environments.
    pub simulation_steps: usize,
    /// Parallel environments in the rollout.
    pub num_envs: usize,
    /// Iterations.
    pub max_iterations: usize,
    /// Tree candidates per iteration.
    pub max_policy_updates: usize,
    /// PPO clip ε of the policy surrogate. (The reference uses the same ε for the value clip;
    /// here that is [`TrainConfig::value_clip`], 0.2 in `paper` and `default` whatever ε is.)
    pub ppo_epsilon: f64,
    /// Tree target step η.
    pub learning_rate: f64,
    /// Discount.
    pub gamma: f64,
    /// GAE λ (hard-coded 0.95 in the reference).
    pub gae_lambda: f64,
    /// Normalize advantages over the batch.
    pub normalize_advantage: bool,
    /// Entropy threshold for the early stop.
    pub early_stop_entropy: f64,
    /// Episodes of the final evaluation.
    pub evaluation_rollouts: usize,
    /// Iterations before the first tree update.
    pub warmup_iterations: usize,
    /// Anneal η linearly to 0.
    pub anneal_lr: bool,
    /// Linear value function instead of the 3-64-64-1 MLP.
    pub use_linear_value_function: bool,
    /// Global L2 clip of the per-sample gradient matrix (DTPO-c).
    pub grad_clip_norm: Option<f64>,
    /// Seed.
    pub seed: u64,
    /// What the tree sees.
    pub obs_encoding: ObsEncodingConfig,
    /// Evaluate every this many iterations.
    pub eval_interval: usize,
    /// Episodes per in-training evaluation (the reference: simulation_steps / 200).
    pub eval_episodes: usize,
    /// How candidates are scored.
    pub selection: Selection,
    /// Honour `early_stop_entropy` (the reference hard-codes 0.01).
    pub honour_early_stop_flag: bool,
    /// Value-function Adam learning rate.
    pub value_learning_rate: f64,
    /// Value-function epochs per iteration.
    pub value_epochs: usize,
    /// Value-function minibatch size.
    pub value_minibatch: usize,
    /// Clip of the value update around `V_old` (the reference: ε = 0.2, in reward units); `None` = off.
    pub value_clip: Option<f64>,
    /// Rewards are multiplied by this for GAE and the critic (advantages are normalized anyway).
    pub reward_scale: f64,
    /// Where σ comes from.
    pub sigma: SigmaMode,
    /// Fraction of the run after which the σ schedule starts its linear decay to 0.1 (the reference: 0.75).
    #[serde(default = "paper_sigma_decay_start")]
    pub sigma_decay_start: f64,
    /// At a time-limit done, bootstrap with V(final observation) instead of treating it as terminal
    /// (the reference treats it as terminal; Pendulum never terminates, so every done is a time limit).
    #[serde(default)]
    pub bootstrap_truncation: bool,
    /// Also try the current tree's structure with re-estimated leaves as a candidate.
    pub refine: bool,
    /// After training, polish the leaf means on this many search start states (0 = off).
    pub polish_episodes: usize,
    /// Passes of the polish over the leaves.
    pub polish_rounds: usize,
}

/// Named starting points for a configuration.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Preset {
    /// The paper's settings with the reference's behaviour, defects included where they shape results.
    Paper,
    /// The paper's settings with the reference's defects fixed (see the README's deviations).
    Default,
    /// `default` plus the measured improvements (README, "Beyond the paper"): a critic that learns
    /// (no value clip, rewards × 0.1), η = 0.5, three tree candidates per iteration, 600
    /// iterations, and the leaf means polished on 200 search start states at the end.
    Best,
}

impl TrainConfig {
    /// Table 4 (DTPO-c) or Table 3 (DTPO, discretization study) under a preset, on Pendulum-v1.
    /// [`registry::config_for`](crate::sim::registry::config_for) adds a plant's adjustments.
    pub fn preset(preset: Preset, algo: Algo) -> Self {
        let discrete = algo == Algo::Dtpo;
        let faithful = preset == Preset::Paper;
        let best = preset == Preset::Best;
        TrainConfig {
            env_id: "Pendulum-v1".into(),
            algo,
            num_discrete_actions: 2,
            add_zero_action: false,
            max_depth: None,
            max_leaf_nodes: if discrete { 16 } else { 32 },
            simulation_steps: 10_000,
            num_envs: 1,
            max_iterations: match (discrete, best) {
                (_, true) => 600,
                (true, false) => 1500,
                (false, false) => 2000,
            },
            max_policy_updates: if best { 3 } else { 1 },
            ppo_epsilon: 0.2,
            // Measured with the learning critic: η = 0.5 halves the fit noise in the leaf means
            // (unpolished seeds 1–5: −177…−197 against −200…−216 with η = 1) at no cost in speed.
            learning_rate: if best { 0.5 } else { 1.0 },
            gamma: 0.99,
            gae_lambda: 0.95,
            normalize_advantage: true,
            early_stop_entropy: 0.01,
            evaluation_rollouts: 1000,
            warmup_iterations: 0,
            anneal_lr: false,
            use_linear_value_function: false,
            grad_clip_norm: if discrete { None } else { Some(100.0) },
            seed: 1,
            obs_encoding: ObsEncodingConfig::F32,
            eval_interval: 10,
            eval_episodes: 50,
            selection: if faithful { Selection::Fresh } else { Selection::Fixed },
            honour_early_stop_flag: !faithful,
            value_learning_rate: 2.5e-4,
            value_epochs: 4,
            value_minibatch: 64,
            value_clip: if best { None } else { Some(0.2) },
            reward_scale: if best { 0.1 } else { 1.0 },
            sigma: SigmaMode::Schedule,
            sigma_decay_start: PAPER_SIGMA_DECAY_START,
            bootstrap_truncation: !faithful,
            refine: false,
            polish_episodes: if best && !discrete { POLISH_EPISODES } else { 0 },
            polish_rounds: POLISH_ROUNDS,
        }
    }

    /// Checks the combination is usable, naming the offending field.
    pub fn validate(&self) -> Result<(), Error> {
        let fail = |field, reason: &str| Err(Error::config(field, reason));
        if self.max_leaf_nodes < 2 {
            return fail("max_leaf_nodes", "must be at least 2");
        }
        if self.num_envs == 0 || self.simulation_steps < self.num_envs {
            return fail(
                "simulation_steps",
                "must be at least `num_envs`, and `num_envs` at least 1",
            );
        }
        if !self.simulation_steps.is_multiple_of(self.num_envs) {
            return fail("simulation_steps", "must be a multiple of `num_envs`");
        }
        if self.max_iterations == 0 {
            return fail("max_iterations", "must be at least 1");
        }
        if self.max_policy_updates == 0 {
            return fail("max_policy_updates", "must be at least 1");
        }
        if !(self.gamma > 0.0 && self.gamma <= 1.0 && (0.0..=1.0).contains(&self.gae_lambda)) {
            return fail("gamma", "must be in (0, 1] and `gae_lambda` in [0, 1]");
        }
        if self.algo == Algo::Dtpo && !(2..=255).contains(&self.num_discrete_actions) {
            return fail("num_discrete_actions", "must be between 2 and 255");
        }
        for (field, n) in [
            ("eval_interval", self.eval_interval),
            ("eval_episodes", self.eval_episodes),
            ("evaluation_rollouts", self.evaluation_rollouts),
        ] {
            if n == 0 {
                return fail(field, "must be at least 1");
            }
        }
        if self.eval_episodes > MAX_EVAL_EPISODES {
            return fail("eval_episodes", &format!("must be at most {MAX_EVAL_EPISODES}"));
        }
        if !(self.reward_scale.is_finite() && self.reward_scale > 0.0) {
            return fail("reward_scale", "must be a positive number");
        }
        if let SigmaMode::Learned { min_std } = self.sigma
            && !(min_std > 0.0 && min_std <= 7.0)
        {
            return fail("min_std", "must be in (0, 7]");
        }
        if !(0.0..=1.0).contains(&self.sigma_decay_start) {
            return fail("sigma_decay_start", "must be in [0, 1]");
        }
        if self.value_minibatch == 0 {
            return fail("value_minibatch", "must be at least 1");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_paper_preset_keeps_the_references_terminal_time_limit_and_eta() {
        for algo in [Algo::DtpoC, Algo::Dtpo] {
            let paper = TrainConfig::preset(Preset::Paper, algo);
            assert!(!paper.bootstrap_truncation);
            assert_eq!(paper.sigma_decay_start, 0.75);
            assert_eq!(paper.learning_rate, 1.0);
            assert!(TrainConfig::preset(Preset::Default, algo).bootstrap_truncation);
            let best = TrainConfig::preset(Preset::Best, algo);
            assert!(best.bootstrap_truncation);
            assert_eq!(best.learning_rate, 0.5);
        }
    }

    #[test]
    fn a_config_json_written_before_the_new_fields_still_reads_as_the_reference() {
        let paper = TrainConfig::preset(Preset::Paper, Algo::DtpoC);
        let mut json = serde_json::to_value(&paper).unwrap();
        let map = json.as_object_mut().unwrap();
        assert!(map.remove("sigma_decay_start").is_some());
        assert!(map.remove("bootstrap_truncation").is_some());
        let name = map.remove("env_id").unwrap();
        map.insert("env_name".into(), name);
        let back: TrainConfig = serde_json::from_value(json).unwrap();
        assert_eq!(back, paper);
    }
}
