//! The hyperparameters of CleanRL's `rpo_continuous_action.py` / `ppo_continuous_action.py`
//! (the paper's Table 5) and `ppo.py` (discrete actions), and their checks.

use crate::error::Error;
use crate::sim::plant::Plant;
use dtpo_core::env::ActionSpace;
use serde::{Deserialize, Serialize};

/// Which CleanRL script is reproduced.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Variant {
    /// Robust Policy Optimization: PPO plus `U(−rpo_alpha, rpo_alpha)` noise on the action mean
    /// in every update forward pass.
    Rpo,
    /// Plain PPO (no noise; `rpo_alpha` must be 0).
    Ppo,
}

/// How observations and rewards are normalized during training (and observations, frozen, at
/// evaluation and when teaching).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Normalize {
    /// The CleanRL script's: on a box plant NormalizeObservation and NormalizeReward(γ) inside
    /// each environment's stack (so one environment: the evaluation freezes its statistics); on
    /// a discrete plant none (`ppo.py`). What every configuration written before this field
    /// existed means.
    #[default]
    Script,
    /// None at all: raw observations and rewards (a box plant keeps ClipAction). SB3's default
    /// (the zoo's entries without `normalize: true`).
    Off,
    /// SB3's `VecNormalize` (the zoo's `normalize: true`): one running statistic of the
    /// observations and one of the discounted returns, shared by all `num_envs` environments
    /// and updated with each step's batch of them (observations clipped to ±10, rewards divided
    /// by the returns' std and clipped to ±10, ε 1e-8); the return of an environment restarts
    /// at every done.
    Shared,
}

impl std::str::FromStr for Normalize {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "script" => Ok(Normalize::Script),
            "off" => Ok(Normalize::Off),
            "shared" => Ok(Normalize::Shared),
            x => Err(format!("expected script, off or shared, got {x:?}")),
        }
    }
}

/// Which hyperparameters an RPO/PPO run (and a teacher trained first) starts from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BaselinePreset {
    /// The CleanRL script's defaults, with the plant's tuned preset where it has one
    /// ([`plant_tune`]).
    #[default]
    Script,
    /// The SB3 rl-baselines3-zoo's PPO settings for the plant ([`zoo_tune`]); an error on a
    /// plant (or with an algorithm) the zoo has none for here.
    Zoo,
}

impl BaselinePreset {
    /// The name the command line and config.json spell it with.
    pub fn name(self) -> &'static str {
        match self {
            BaselinePreset::Script => "script",
            BaselinePreset::Zoo => "zoo",
        }
    }
}

impl std::str::FromStr for BaselinePreset {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "script" => Ok(BaselinePreset::Script),
            "zoo" => Ok(BaselinePreset::Zoo),
            x => Err(format!("expected script or zoo, got {x:?}")),
        }
    }
}

/// Every hyperparameter of Table 5 that changes the computation. Names are CleanRL's `Args`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BaselineConfig {
    /// RPO or PPO.
    pub variant: Variant,
    /// Environment id: a registered plant's (`BaselineTrainer::new`), or the id of the plant given to
    /// `BaselineTrainer::with_plant`.
    pub env_id: String,
    /// Environment steps of the whole run; also the horizon of the learning-rate annealing.
    pub total_timesteps: u64,
    /// Adam learning rate at the first iteration.
    pub learning_rate: f64,
    /// Parallel environments (a box plant: only 1, as in Table 5; `ppo.py` uses 4).
    pub num_envs: usize,
    /// Steps per environment per iteration (the batch).
    pub num_steps: usize,
    /// Anneal the learning rate linearly towards 0 over `num_iterations`.
    pub anneal_lr: bool,
    /// Discount (also the discount of the reward normalizer's return accumulator).
    pub gamma: f64,
    /// GAE λ.
    pub gae_lambda: f64,
    /// Minibatches per epoch.
    pub num_minibatches: usize,
    /// Epochs over the batch per iteration.
    pub update_epochs: usize,
    /// Normalize advantages per minibatch.
    pub norm_adv: bool,
    /// PPO ratio clip, and the value clip when `clip_vloss`.
    pub clip_coef: f64,
    /// Clip the value loss around the rollout values.
    pub clip_vloss: bool,
    /// Entropy bonus coefficient.
    pub ent_coef: f64,
    /// Value loss coefficient.
    pub vf_coef: f64,
    /// Global gradient-norm clip over all parameters.
    pub max_grad_norm: f64,
    /// Stop an iteration's epochs once the last minibatch's approx-KL exceeds this.
    pub target_kl: Option<f64>,
    /// Half-width of RPO's uniform mean perturbation.
    pub rpo_alpha: f64,
    /// Seed of every random stream of the run.
    pub seed: u64,
    /// Observation and reward normalization (absent from a configuration written before it
    /// existed, which means [`Normalize::Script`]). Always written: postcard, the checkpoints'
    /// encoding, is positional.
    #[serde(default)]
    pub normalize: Normalize,
}

impl BaselineConfig {
    /// Table 5, RPO: CleanRL's `rpo_continuous_action.py` defaults on Pendulum-v1
    /// (8 M steps, `rpo_alpha` 0.5).
    pub fn rpo() -> Self {
        BaselineConfig {
            variant: Variant::Rpo,
            env_id: "Pendulum-v1".into(),
            total_timesteps: 8_000_000,
            learning_rate: 3e-4,
            num_envs: 1,
            num_steps: 2048,
            anneal_lr: true,
            gamma: 0.99,
            gae_lambda: 0.95,
            num_minibatches: 32,
            update_epochs: 10,
            norm_adv: true,
            clip_coef: 0.2,
            clip_vloss: true,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            target_kl: None,
            rpo_alpha: 0.5,
            seed: 1,
            normalize: Normalize::Script,
        }
    }

    /// Table 5, PPO: CleanRL's `ppo_continuous_action.py` defaults on Pendulum-v1 (1 M steps,
    /// no noise).
    pub fn ppo() -> Self {
        BaselineConfig {
            variant: Variant::Ppo,
            total_timesteps: 1_000_000,
            rpo_alpha: 0.0,
            ..Self::rpo()
        }
    }

    /// CleanRL's `ppo.py` defaults, the script for `Discrete(n)` action spaces: a categorical
    /// head, 4 environments of 128 steps, 4 minibatches and 4 epochs, learning rate 2.5e-4
    /// (annealed), entropy coefficient 0.01, and no observation or reward normalization. Its
    /// `env_id` default, CartPole-v1, and its 500 000 steps.
    pub fn ppo_discrete() -> Self {
        BaselineConfig {
            variant: Variant::Ppo,
            env_id: "CartPole-v1".into(),
            total_timesteps: 500_000,
            learning_rate: 2.5e-4,
            num_envs: 4,
            num_steps: 128,
            anneal_lr: true,
            gamma: 0.99,
            gae_lambda: 0.95,
            num_minibatches: 4,
            update_epochs: 4,
            norm_adv: true,
            clip_coef: 0.2,
            clip_vloss: true,
            ent_coef: 0.01,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            target_kl: None,
            rpo_alpha: 0.0,
            seed: 1,
            normalize: Normalize::Script,
        }
    }

    /// The defaults of the CleanRL script `variant` runs on `plant` ([`BaselineConfig::rpo`] or
    /// [`BaselineConfig::ppo`] on a box, [`BaselineConfig::ppo_discrete`] on `Discrete(n)`), for that
    /// plant. RPO on a discrete plant is refused: its noise perturbs a Gaussian mean, which a
    /// categorical head does not have.
    ///
    /// A plant with a tuned preset ([`plant_tune`]: the SB3 zoo's PPO on `gym:LunarLander-v3`)
    /// gets it on top of the script's defaults, so `--algo ppo` there and the teacher a
    /// distillation trains first both run it.
    pub fn for_plant(variant: Variant, plant: &dyn Plant) -> Result<Self, Error> {
        Self::for_id(variant, &plant.id(), &plant.action_space())
    }

    /// [`BaselineConfig::for_plant`] from `preset`: [`BaselinePreset::Script`] is
    /// [`BaselineConfig::for_plant`]; [`BaselinePreset::Zoo`] the zoo's PPO for the plant
    /// ([`zoo_tune`]), an error where there is none.
    pub fn for_plant_preset(variant: Variant, plant: &dyn Plant, preset: BaselinePreset) -> Result<Self, Error> {
        Self::for_id_preset(variant, &plant.id(), &plant.action_space(), preset)
    }

    /// [`BaselineConfig::for_plant_preset`] for a plant known by its id and its action space.
    pub fn for_id_preset(
        variant: Variant,
        env_id: &str,
        actions: &ActionSpace<Vec<f32>>,
        preset: BaselinePreset,
    ) -> Result<Self, Error> {
        match preset {
            BaselinePreset::Script => Self::for_id(variant, env_id, actions),
            BaselinePreset::Zoo => {
                let tune = zoo_tune(env_id, variant).ok_or_else(|| {
                    Error::config(
                        "teacher_preset",
                        format!(
                            "zoo: no rl-baselines3-zoo settings for {variant:?} on {env_id} here (there are for PPO on \
                             Acrobot-v1, gym:Acrobot-v1, gym:LunarLander-v3 and gym:LunarLanderContinuous-v3)"
                        ),
                    )
                })?;
                let mut c = Self::for_id(variant, env_id, actions)?;
                tune(&mut c);
                Ok(c)
            }
        }
    }

    /// [`BaselineConfig::for_plant`] for a plant known by its id and its action space.
    pub fn for_id(variant: Variant, env_id: &str, actions: &ActionSpace<Vec<f32>>) -> Result<Self, Error> {
        let base = match (variant, actions) {
            (Variant::Rpo, ActionSpace::Box { .. }) => Self::rpo(),
            (Variant::Ppo, ActionSpace::Box { .. }) => Self::ppo(),
            (Variant::Ppo, ActionSpace::Discrete(_)) => Self::ppo_discrete(),
            (Variant::Rpo, ActionSpace::Discrete(n)) => return Err(Error::Plant(rpo_on_discrete(env_id, *n))),
        };
        let mut c = BaselineConfig {
            env_id: env_id.to_owned(),
            ..base
        };
        if let Some(tune) = plant_tune(env_id, variant) {
            tune(&mut c);
        }
        Ok(c)
    }

    /// `num_envs · num_steps`.
    pub fn batch_size(&self) -> usize {
        self.num_envs * self.num_steps
    }

    /// `batch_size / num_minibatches` (0 when `num_minibatches` is 0; `validate` rejects that).
    pub fn minibatch_size(&self) -> usize {
        self.batch_size().checked_div(self.num_minibatches).unwrap_or(0)
    }

    /// `total_timesteps // batch_size`, as CleanRL computes it (0 for an empty batch).
    pub fn num_iterations(&self) -> usize {
        let batch = self.batch_size() as u64;
        self.total_timesteps.checked_div(batch).unwrap_or(0) as usize
    }

    /// The learning rate of 1-based `iteration`: `(1 − (iteration − 1)/num_iterations)·lr` when
    /// annealing, else `lr`.
    pub fn learning_rate_at(&self, iteration: usize) -> f64 {
        let n = self.num_iterations();
        if !self.anneal_lr || n == 0 {
            return self.learning_rate;
        }
        let frac = 1.0 - (iteration as f64 - 1.0) / n as f64;
        frac * self.learning_rate
    }

    /// RPO's noise half-width, `None` for PPO (no noise is drawn at all).
    pub fn noise_alpha(&self) -> Option<f32> {
        match self.variant {
            Variant::Rpo => Some(self.rpo_alpha as f32),
            Variant::Ppo => None,
        }
    }

    /// Checks the combination is usable, naming the offending field.
    pub fn validate(&self) -> Result<(), Error> {
        let fail = |field, reason: &str| Err(Error::config(field, reason));
        let finite_non_negative = |x: f64| x.is_finite() && x >= 0.0;
        for (field, n) in [
            ("num_envs", self.num_envs),
            ("num_steps", self.num_steps),
            ("num_minibatches", self.num_minibatches),
        ] {
            if n == 0 {
                return fail(field, "must be at least 1");
            }
        }
        // CleanRL would run a short last minibatch; refusing it keeps every minibatch the same
        // size and avoids a one-sample minibatch, whose unbiased std is NaN.
        if !self.batch_size().is_multiple_of(self.num_minibatches) {
            return fail("num_minibatches", "must divide `num_steps` · `num_envs`");
        }
        if self.norm_adv && self.minibatch_size() < 2 {
            return fail(
                "norm_adv",
                "needs minibatches of at least 2 samples (`num_steps` · `num_envs` / `num_minibatches`)",
            );
        }
        if self.num_iterations() == 0 {
            return fail("total_timesteps", "must be at least `num_steps` · `num_envs`");
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return fail("learning_rate", "must be positive");
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return fail("gamma", "must be in [0, 1]");
        }
        if !(0.0..=1.0).contains(&self.gae_lambda) {
            return fail("gae_lambda", "must be in [0, 1]");
        }
        for (field, x) in [
            ("clip_coef", self.clip_coef),
            ("ent_coef", self.ent_coef),
            ("vf_coef", self.vf_coef),
        ] {
            if !finite_non_negative(x) {
                return fail(field, "must be finite and non-negative");
            }
        }
        if !(self.max_grad_norm.is_finite() && self.max_grad_norm > 0.0) {
            return fail("max_grad_norm", "must be positive");
        }
        if let Some(kl) = self.target_kl
            && !(kl.is_finite() && kl > 0.0)
        {
            return fail("target_kl", "must be positive when set");
        }
        if !finite_non_negative(self.rpo_alpha) {
            return fail("rpo_alpha", "must be finite and non-negative");
        }
        if self.variant == Variant::Ppo && self.rpo_alpha != 0.0 {
            return fail("rpo_alpha", "must be 0 for PPO (PPO has no mean noise)");
        }
        Ok(())
    }

    /// [`BaselineConfig::validate`], and that the configuration can run on a plant with `actions`:
    /// RPO needs a box, and a box plant with the script's normalization ([`Normalize::Script`])
    /// runs one environment (CleanRL normalizes observations per environment, and the evaluation
    /// freezes the statistics of the one there is); without normalization, or with the shared
    /// one, any number.
    pub fn validate_for(&self, env_id: &str, actions: &ActionSpace<Vec<f32>>) -> Result<(), Error> {
        self.validate()?;
        match actions {
            ActionSpace::Discrete(n) if self.variant == Variant::Rpo => Err(Error::Plant(rpo_on_discrete(env_id, *n))),
            ActionSpace::Discrete(0) => Err(Error::Plant(format!(
                "{env_id}: a Discrete(0) action space has no action to take"
            ))),
            ActionSpace::Discrete(_) => Ok(()),
            ActionSpace::Box { .. } if self.num_envs != 1 && self.normalize == Normalize::Script => Err(Error::config(
                "num_envs",
                format!(
                    "{}: a box plant ({env_id}) with CleanRL's normalization runs one environment (each has its \
                     own observation statistics, and the evaluation freezes the one there is); --normalize off \
                     or shared runs several",
                    self.num_envs
                ),
            )),
            ActionSpace::Box { low, high } => {
                if low.is_empty() || low.len() != high.len() {
                    return Err(Error::Plant(format!(
                        "{env_id}: an action box needs one low and one high bound per dimension"
                    )));
                }
                // ClipAction clamps to the box; `f32::clamp` needs ordered, non-NaN bounds.
                if low.iter().zip(high).any(|(l, h)| l.is_nan() || h.is_nan() || l > h) {
                    return Err(Error::Plant(format!(
                        "{env_id}: action box {low:?}..{high:?} is not ordered"
                    )));
                }
                Ok(())
            }
        }
    }
}

/// A baseline's (and a distillation teacher's) adjustments to its CleanRL script's defaults
/// for the plant `id` and `variant` ([`BaselineConfig::for_plant`] applies them), or `None`
/// where the script's defaults stand: PPO on the two bridged landers, with the zoo's settings
/// ([`zoo_tune`]): on `gym:LunarLander-v3` `ppo.py`'s defaults hover (−67.2 after 500 k steps,
/// seed 1; docs/results.md, "CleanRL through the bridge"), and on `gym:LunarLanderContinuous-v3`
/// the zoo's PPO teaches better trees than RPO (docs/results.md, "Zoo teachers on the
/// continuous lander").
pub fn plant_tune(id: &str, variant: Variant) -> Option<fn(&mut BaselineConfig)> {
    match (crate::sim::gym::gym_id(id)?, variant) {
        ("LunarLander-v3" | "LunarLanderContinuous-v3", Variant::Ppo) => zoo_tune(id, variant),
        _ => None,
    }
}

/// The SB3 rl-baselines3-zoo's PPO settings (`hyperparams/ppo.yml`) for the plant `id` (native
/// or bridged: `Acrobot-v1` and `gym:Acrobot-v1` alike), on top of the CleanRL script's
/// defaults, or `None` where the zoo has none here (any plant but these, and RPO).
/// [`BaselinePreset::Zoo`] applies them; [`plant_tune`] too on the landers.
pub fn zoo_tune(id: &str, variant: Variant) -> Option<fn(&mut BaselineConfig)> {
    if variant != Variant::Ppo {
        return None;
    }
    match crate::sim::gym::gym_id(id).unwrap_or(id) {
        "LunarLander-v3" => Some(lunar_lander_ppo_tune),
        "LunarLanderContinuous-v3" => Some(lunar_lander_continuous_ppo_tune),
        "Acrobot-v1" => Some(acrobot_ppo_tune),
        _ => None,
    }
}

/// The SB3 zoo's PPO hyperparameters for LunarLander (`hyperparams/ppo.yml`, LunarLander-v2,
/// where the zoo's agent reaches ≈ 242): 16 environments of 1024 steps, minibatches of 64
/// (256 per epoch), 4 epochs, γ 0.999, GAE λ 0.98, entropy coefficient 0.01, 1 M steps; and
/// SB3's defaults where they differ from `ppo.py`'s: learning rate 3e-4, not annealed, no
/// clipped value loss. (SB3 runs 62 iterations of 16 384 steps; `num_iterations` rounds down
/// to 61, 999 424 steps.)
fn lunar_lander_ppo_tune(c: &mut BaselineConfig) {
    c.num_envs = 16;
    c.num_steps = 1024;
    c.num_minibatches = 16 * 1024 / 64;
    c.update_epochs = 4;
    c.gamma = 0.999;
    c.gae_lambda = 0.98;
    c.ent_coef = 0.01;
    c.total_timesteps = 1_000_000;
    c.learning_rate = 3e-4;
    c.anneal_lr = false;
    c.clip_vloss = false;
}

/// SB3's value loss is `vf_coef · mean((R − V)²)`, CleanRL's `vf_coef · ½·mean((R − V)²)`: SB3's
/// default `vf_coef` 0.5 is CleanRL's 1.0. (The discrete lander's preset predates this and keeps
/// CleanRL's 0.5, as measured.)
const SB3_VF_COEF: f64 = 1.0;

/// The zoo's PPO on LunarLanderContinuous (`hyperparams/ppo.yml`, `LunarLanderContinuous-v3`,
/// no `normalize`, where the zoo's agent reaches ≈ 271): the discrete lander's settings (16
/// environments of 1024 steps, minibatches of 64, 4 epochs, γ 0.999, GAE λ 0.98, entropy 0.01,
/// 1 M steps, learning rate 3e-4 unannealed, no value clipping), and SB3's defaults for a box:
/// no observation or reward normalization (ClipAction stays), log-std initialised at 0 and
/// independent of the state (CleanRL's too), SB3's value-loss weight.
fn lunar_lander_continuous_ppo_tune(c: &mut BaselineConfig) {
    lunar_lander_ppo_tune(c);
    c.normalize = Normalize::Off;
    c.vf_coef = SB3_VF_COEF;
}

/// The zoo's PPO on Acrobot (`hyperparams/ppo.yml`, `Acrobot-v1`): `normalize: true`
/// ([`Normalize::Shared`], VecNormalize with γ 0.99), 16 environments of 256 steps,
/// minibatches of 64 (SB3's default), 4 epochs, γ 0.99, GAE λ 0.94, no entropy bonus, 1 M steps;
/// SB3's learning rate 3e-4 unannealed, no value clipping and its value-loss weight.
fn acrobot_ppo_tune(c: &mut BaselineConfig) {
    c.normalize = Normalize::Shared;
    c.num_envs = 16;
    c.num_steps = 256;
    c.num_minibatches = 16 * 256 / 64;
    c.update_epochs = 4;
    c.gamma = 0.99;
    c.gae_lambda = 0.94;
    c.ent_coef = 0.0;
    c.total_timesteps = 1_000_000;
    c.learning_rate = 3e-4;
    c.anneal_lr = false;
    c.clip_vloss = false;
    c.vf_coef = SB3_VF_COEF;
}

/// Why `--algo rpo` cannot run on a discrete plant.
fn rpo_on_discrete(env_id: &str, n: u32) -> String {
    format!(
        "{env_id} has a Discrete({n}) action space: RPO perturbs a Gaussian action mean, so it needs \
         a box; use --algo ppo (CleanRL's ppo.py, a categorical head) for a discrete plant"
    )
}

#[cfg(test)]
mod plant_tune_tests {
    use super::*;

    #[test]
    fn the_discrete_lander_gets_the_zoo_ppo_preset_and_nothing_else_changes() {
        let discrete = ActionSpace::Discrete(4);
        let c = BaselineConfig::for_id(Variant::Ppo, "gym:LunarLander-v3", &discrete).unwrap();
        let zoo = (16, 1024, 64, 4, 0.999, 0.98, 0.01, 1_000_000, 3e-4, false, false);
        assert_eq!(
            (
                c.num_envs,
                c.num_steps,
                c.minibatch_size(),
                c.update_epochs,
                c.gamma,
                c.gae_lambda,
                c.ent_coef,
                c.total_timesteps,
                c.learning_rate,
                c.anneal_lr,
                c.clip_vloss
            ),
            zoo
        );
        assert_eq!(c.env_id, "gym:LunarLander-v3");
        assert_eq!(
            (c.clip_coef, c.vf_coef, c.max_grad_norm, c.norm_adv),
            (0.2, 0.5, 0.5, true)
        );
        c.validate_for(&c.env_id, &discrete).unwrap();
        // Every other plant keeps its script's defaults: native and bridged discrete plants, the
        // lander's gymnasium id without the bridge prefix, and the continuous lander.
        for id in ["CartPole-v1", "gym:CartPole-v1", "gym:Acrobot-v1", "LunarLander-v3"] {
            let c = BaselineConfig::for_id(Variant::Ppo, id, &discrete).unwrap();
            let want = BaselineConfig {
                env_id: id.into(),
                ..BaselineConfig::ppo_discrete()
            };
            assert_eq!(c, want);
        }
        // RPO on the continuous lander keeps its script's defaults (its PPO: the zoo's, below).
        let id = "gym:LunarLanderContinuous-v3";
        let c = BaselineConfig::for_id(Variant::Rpo, id, &lander_box()).unwrap();
        let want = BaselineConfig {
            env_id: id.into(),
            ..BaselineConfig::rpo()
        };
        assert_eq!(c, want);
    }

    fn lander_box() -> ActionSpace<Vec<f32>> {
        ActionSpace::Box {
            low: vec![-1.0; 2],
            high: vec![1.0; 2],
        }
    }

    #[test]
    fn the_continuous_lander_gets_the_zoo_ppo_without_normalization_on_16_environments() {
        let id = "gym:LunarLanderContinuous-v3";
        let c = BaselineConfig::for_id(Variant::Ppo, id, &lander_box()).unwrap();
        let zoo = (16, 1024, 64, 4, 0.999, 0.98, 0.01, 1_000_000, 3e-4, false, false);
        assert_eq!(
            (
                c.num_envs,
                c.num_steps,
                c.minibatch_size(),
                c.update_epochs,
                c.gamma,
                c.gae_lambda,
                c.ent_coef,
                c.total_timesteps,
                c.learning_rate,
                c.anneal_lr,
                c.clip_vloss
            ),
            zoo
        );
        assert_eq!(c.normalize, Normalize::Off);
        // SB3's vf_coef 0.5 on a loss without CleanRL's ½; the rest SB3's defaults.
        assert_eq!(
            (
                c.vf_coef,
                c.clip_coef,
                c.max_grad_norm,
                c.norm_adv,
                c.rpo_alpha,
                c.target_kl
            ),
            (1.0, 0.2, 0.5, true, 0.0, None)
        );
        // Sixteen environments on a box: valid without normalization.
        c.validate_for(id, &lander_box()).unwrap();
        // The zoo preset is the same thing.
        let z = BaselineConfig::for_id_preset(Variant::Ppo, id, &lander_box(), BaselinePreset::Zoo).unwrap();
        assert_eq!(z, c);
    }

    #[test]
    fn the_zoo_preset_of_acrobot_is_vecnormalize_on_16_environments_and_the_script_one_stays_ppo_py() {
        let discrete = ActionSpace::Discrete(3);
        for id in ["Acrobot-v1", "gym:Acrobot-v1"] {
            let c = BaselineConfig::for_id_preset(Variant::Ppo, id, &discrete, BaselinePreset::Zoo).unwrap();
            assert_eq!(c.env_id, id);
            assert_eq!(c.normalize, Normalize::Shared);
            assert_eq!(
                (
                    c.num_envs,
                    c.num_steps,
                    c.minibatch_size(),
                    c.update_epochs,
                    c.total_timesteps
                ),
                (16, 256, 64, 4, 1_000_000)
            );
            assert_eq!(
                (
                    c.gamma,
                    c.gae_lambda,
                    c.ent_coef,
                    c.learning_rate,
                    c.anneal_lr,
                    c.clip_vloss,
                    c.vf_coef
                ),
                (0.99, 0.94, 0.0, 3e-4, false, false, 1.0)
            );
            c.validate_for(id, &discrete).unwrap();
            // The script preset (what --algo ppo and the tables ran) is ppo.py's, untouched.
            let s = BaselineConfig::for_id_preset(Variant::Ppo, id, &discrete, BaselinePreset::Script).unwrap();
            let want = BaselineConfig {
                env_id: id.into(),
                ..BaselineConfig::ppo_discrete()
            };
            assert_eq!(s, want);
        }
        // No zoo entry here: another plant, or RPO; the error names the flag's field.
        let e = BaselineConfig::for_id_preset(
            Variant::Ppo,
            "CartPole-v1",
            &ActionSpace::Discrete(2),
            BaselinePreset::Zoo,
        )
        .unwrap_err();
        assert!(
            matches!(
                e,
                Error::Config {
                    field: "teacher_preset",
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("CartPole-v1"), "{e}");
        let e = BaselineConfig::for_id_preset(
            Variant::Rpo,
            "gym:LunarLanderContinuous-v3",
            &lander_box(),
            BaselinePreset::Zoo,
        )
        .unwrap_err();
        assert!(e.to_string().contains("Rpo"), "{e}");
    }

    #[test]
    fn a_configuration_without_normalize_reads_as_the_script() {
        let c = BaselineConfig::rpo();
        let mut json = serde_json::to_value(&c).unwrap();
        assert_eq!(json["normalize"], "script");
        // A config.json written before the field existed.
        json.as_object_mut().unwrap().remove("normalize");
        let old: BaselineConfig = serde_json::from_value(json).unwrap();
        assert_eq!(old, c);
        let off = BaselineConfig {
            normalize: Normalize::Off,
            ..c
        };
        let json = serde_json::to_value(&off).unwrap();
        assert_eq!(json["normalize"], "off");
        assert_eq!(serde_json::from_value::<BaselineConfig>(json).unwrap(), off);
        assert_eq!("shared".parse::<Normalize>(), Ok(Normalize::Shared));
        assert!("vec".parse::<Normalize>().is_err());
        assert_eq!("zoo".parse::<BaselinePreset>(), Ok(BaselinePreset::Zoo));
        assert_eq!(BaselinePreset::Zoo.name(), "zoo");
    }
}
