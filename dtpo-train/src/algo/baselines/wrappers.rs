//! The gymnasium 0.29.1 wrapper stacks CleanRL puts around each sub-environment, innermost
//! first, inside a `SyncVectorEnv` that resets a finished episode at once and returns the reset
//! observation:
//! - a box plant (`rpo_continuous_action.py`, `ppo_continuous_action.py`): FlattenObservation
//!   (the identity on a box observation) → RecordEpisodeStatistics (raw returns) → ClipAction
//!   (per dimension, to the plant's box) → NormalizeObservation → clip obs to ±10 →
//!   NormalizeReward(γ) → clip reward to ±10;
//! - a discrete plant (`ppo.py`): RecordEpisodeStatistics only (raw observations and rewards).
//!
//! Without the script's normalization (`Normalize::Off` or `Normalize::Shared`), a box plant's
//! stack is RecordEpisodeStatistics → ClipAction only; [`SharedNormalizer`] is SB3's
//! `VecNormalize` over all the environments, applied by the trainer to each step's batch.
//!
//! The order matters: episode statistics see raw rewards, the observation statistics see the
//! last observation of an episode *and* the reset observation after it, and the reward
//! normalizer's return accumulator is cut only by termination (never by the time limit), so on
//! Pendulum it runs across episodes for the whole run.

use crate::error::Error;
use crate::rng::TrainRng;
use crate::sim::plant::{Plant, PlantState};
use dtpo_core::env::ActionSpace;
use serde::{Deserialize, Serialize};

/// `RunningMeanStd`'s initial count (`epsilon` in gymnasium), so the first update does not
/// divide by zero.
pub const RMS_INITIAL_COUNT: f64 = 1e-4;
/// Added to the variance before the square root in both normalizers.
pub const NORM_EPS: f64 = 1e-8;
/// CleanRL's `TransformObservation` clip.
pub const OBS_CLIP: f64 = 10.0;
/// CleanRL's `TransformReward` clip.
pub const REWARD_CLIP: f64 = 10.0;

/// ClipAction: `np.clip(a, low, high)` per dimension into `out` (NaN stays NaN, as in NumPy;
/// the plant clips again anyway, so this only matters for what a caller sees). The bounds are
/// ordered and not NaN (`BaselineConfig::validate_for` checks the plant's box).
pub fn clip_action(action: &[f32], low: &[f32], high: &[f32], out: &mut [f32]) {
    debug_assert!(action.len() == low.len() && low.len() == high.len() && high.len() == out.len());
    for (((o, a), l), h) in out.iter_mut().zip(action).zip(low).zip(high) {
        *o = a.clamp(*l, *h);
    }
}

/// gymnasium's `RunningMeanStd`: per-dimension mean and population variance merged with Chan
/// et al.'s parallel formula, in f64, starting from mean 0, variance 1 and count 1e-4.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunningMeanStd {
    /// Running mean per dimension.
    pub mean: Vec<f64>,
    /// Running population variance per dimension.
    pub var: Vec<f64>,
    /// Samples seen (plus the initial 1e-4).
    pub count: f64,
}

impl RunningMeanStd {
    /// The initial statistics for `dim` dimensions.
    pub fn new(dim: usize) -> Self {
        RunningMeanStd {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: RMS_INITIAL_COUNT,
        }
    }

    /// Dimensions.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// `update(x)`: merge a batch of rows (`n × dim`, row-major) through its mean and
    /// population variance. An empty batch changes nothing.
    pub fn update(&mut self, rows: &[f64]) {
        let dim = self.dim();
        if dim == 0 || rows.is_empty() {
            return;
        }
        let n = rows.len() / dim;
        let mut mean = vec![0.0; dim];
        let mut var = vec![0.0; dim];
        for d in 0..dim {
            mean[d] = rows.iter().skip(d).step_by(dim).sum::<f64>() / n as f64;
            var[d] = rows
                .iter()
                .skip(d)
                .step_by(dim)
                .map(|x| (x - mean[d]) * (x - mean[d]))
                .sum::<f64>()
                / n as f64;
        }
        self.update_from_moments(&mean, &var, n as f64);
    }

    /// Merge one sample: [`RunningMeanStd::update_from_moments`] with mean `x`, variance 0 and
    /// count 1, written out because multiplying by 1 and adding a zero M2 are exact, so the
    /// result is bit-identical without building the moment slices.
    pub fn update_one(&mut self, x: &[f64]) {
        debug_assert_eq!(x.len(), self.dim());
        let tot = self.count + 1.0;
        for ((mean, var), &xd) in self.mean.iter_mut().zip(self.var.iter_mut()).zip(x) {
            let delta = xd - *mean;
            let m2 = *var * self.count + delta * delta * self.count / tot;
            *mean += delta / tot;
            *var = m2 / tot;
        }
        self.count = tot;
    }

    /// [`RunningMeanStd::update_one`] of an `f32` observation (each value widened exactly, so
    /// the result is the same bit for bit, without a widened copy).
    pub fn update_one_f32(&mut self, x: &[f32]) {
        debug_assert_eq!(x.len(), self.dim());
        let tot = self.count + 1.0;
        for ((mean, var), &xd) in self.mean.iter_mut().zip(self.var.iter_mut()).zip(x) {
            let delta = f64::from(xd) - *mean;
            let m2 = *var * self.count + delta * delta * self.count / tot;
            *mean += delta / tot;
            *var = m2 / tot;
        }
        self.count = tot;
    }

    /// `update_mean_var_count_from_moments`, in NumPy's operation order.
    pub fn update_from_moments(&mut self, batch_mean: &[f64], batch_var: &[f64], batch_count: f64) {
        let tot = self.count + batch_count;
        for ((mean, var), (&bm, &bv)) in self
            .mean
            .iter_mut()
            .zip(self.var.iter_mut())
            .zip(batch_mean.iter().zip(batch_var))
        {
            let delta = bm - *mean;
            let new_mean = *mean + delta * batch_count / tot;
            let m_a = *var * self.count;
            let m_b = bv * batch_count;
            let m2 = m_a + m_b + delta * delta * self.count * batch_count / tot;
            *mean = new_mean;
            *var = m2 / tot;
        }
        self.count = tot;
    }
}

/// NormalizeObservation followed by the ±10 clip, with frozen application for evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObsNormalizer {
    /// The running statistics of raw observations.
    pub rms: RunningMeanStd,
}

impl ObsNormalizer {
    /// The initial statistics of a `dim`-wide observation.
    pub fn new(dim: usize) -> Self {
        ObsNormalizer {
            rms: RunningMeanStd::new(dim),
        }
    }

    /// Observation width.
    pub fn dim(&self) -> usize {
        self.rms.dim()
    }

    /// Updates the statistics with `raw`, then normalizes it into `out` (what training sees).
    pub fn observe(&mut self, raw: &[f32], out: &mut [f32]) {
        self.rms.update_one_f32(raw);
        self.apply(raw, out);
    }

    /// `clip((raw − μ)/sqrt(var + 1e-8), ±10)` with the current statistics, rounded to f32
    /// (`torch.Tensor(next_obs)`), into `out`, without updating them.
    pub fn apply(&self, raw: &[f32], out: &mut [f32]) {
        debug_assert!(raw.len() == self.dim() && out.len() == self.dim());
        for (d, o) in out.iter_mut().enumerate() {
            let z = (f64::from(raw[d]) - self.rms.mean[d]) / (self.rms.var[d] + NORM_EPS).sqrt();
            *o = z.clamp(-OBS_CLIP, OBS_CLIP) as f32;
        }
    }
}

/// NormalizeReward(γ) followed by the ±10 clip.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RewardNormalizer {
    /// Statistics of the return accumulator.
    pub rms: RunningMeanStd,
    /// The discounted return accumulator (`self.returns`).
    pub ret: f64,
}

impl Default for RewardNormalizer {
    fn default() -> Self {
        RewardNormalizer {
            rms: RunningMeanStd::new(1),
            ret: 0.0,
        }
    }
}

impl RewardNormalizer {
    /// `ret ← ret·γ·(1 − terminated) + r`, update the statistics with `ret`, return
    /// `clip(r / sqrt(var + 1e-8), ±10)`. No mean is subtracted, and truncation does not reset
    /// the accumulator (gymnasium 0.29.1).
    pub fn normalize(&mut self, reward: f64, terminated: bool, gamma: f64) -> f64 {
        let keep = if terminated { 0.0 } else { 1.0 };
        self.ret = self.ret * gamma * keep + reward;
        self.rms.update_one(&[self.ret]);
        (reward / (self.rms.var[0] + NORM_EPS).sqrt()).clamp(-REWARD_CLIP, REWARD_CLIP)
    }
}

/// A training episode that ended, as RecordEpisodeStatistics reports it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainingEpisode {
    /// CleanRL's `global_step` when it ended (environment steps taken, this one included).
    pub global_step: u64,
    /// Undiscounted raw return (summed in f64; gymnasium sums in f32, a ~1e-5 relative difference).
    pub episodic_return: f64,
    /// Steps in the episode.
    pub length: u32,
}

/// What one step of the wrapped environment returns (the observation to act on next, the reset
/// one after a done, goes into the caller's buffer).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WrappedStep {
    /// The reward training sees: normalized and clipped on a box plant, raw on a discrete one.
    pub reward: f64,
    /// The episode ended in a terminal state.
    pub terminated: bool,
    /// The episode hit the time limit.
    pub truncated: bool,
    /// The raw return and length of the episode that ended with this step.
    pub episode: Option<(f64, u32)>,
}

impl WrappedStep {
    /// Termination or truncation (both cut the GAE bootstrap in CleanRL).
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// The normalizing part of the box plants' stack.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalizers {
    /// NormalizeObservation's statistics.
    pub obs: ObsNormalizer,
    /// NormalizeReward's statistics and accumulator.
    pub reward: RewardNormalizer,
}

/// The wrapped environment's state, as a checkpoint stores it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvSnapshot {
    /// The plant's state and the steps into the current episode.
    pub state: PlantState,
    /// The normalizers (box plants; `None` on a discrete plant, which has none).
    pub normalizers: Option<Normalizers>,
    /// RecordEpisodeStatistics: raw return so far.
    pub episode_return: f64,
    /// RecordEpisodeStatistics: steps so far.
    pub episode_length: u32,
}

/// ClipAction's box.
#[derive(Clone, Debug, PartialEq)]
struct ActionBox {
    low: Vec<f32>,
    high: Vec<f32>,
    /// The clipped action, reused every step.
    clipped: Vec<f32>,
}

/// One sub-environment of CleanRL's vector env: a plant inside the wrapper stack its action
/// space calls for, with autoreset.
#[derive(Clone, Debug)]
pub struct WrappedEnv {
    plant: Box<dyn Plant>,
    gamma: f64,
    /// ClipAction (box plants).
    clip: Option<ActionBox>,
    /// NormalizeObservation and NormalizeReward (box plants).
    normalizers: Option<Normalizers>,
    episode_return: f64,
    episode_length: u32,
    /// The plant's raw observation, reused every step.
    raw: Vec<f32>,
}

impl WrappedEnv {
    /// `plant` (in whatever state it is) inside its CleanRL stack, with fresh statistics; call
    /// [`WrappedEnv::reset`] before stepping.
    pub fn new(plant: Box<dyn Plant>, gamma: f64) -> Self {
        Self::with_normalizers(plant, gamma, true)
    }

    /// [`WrappedEnv::new`], and on a box plant the normalizers only when `normalize` (without
    /// them: ClipAction alone, raw observations and rewards).
    pub fn with_normalizers(plant: Box<dyn Plant>, gamma: f64, normalize: bool) -> Self {
        let (clip, normalizers) = match plant.action_space() {
            ActionSpace::Box { low, high } => (
                Some(ActionBox {
                    clipped: vec![0.0; low.len()],
                    low,
                    high,
                }),
                normalize.then(|| Normalizers {
                    obs: ObsNormalizer::new(plant.obs_dim()),
                    reward: RewardNormalizer::default(),
                }),
            ),
            ActionSpace::Discrete(_) => (None, None),
        };
        WrappedEnv {
            raw: vec![0.0; plant.obs_dim()],
            plant,
            gamma,
            clip,
            normalizers,
            episode_return: 0.0,
            episode_length: 0,
        }
    }

    /// Continues from a snapshot taken on the same kind of plant, in the stack
    /// [`WrappedEnv::with_normalizers`] builds with `normalize`; errors (naming the part) if the
    /// plant state is not one of `plant`'s or the statistics do not fit it.
    pub fn from_snapshot(plant: Box<dyn Plant>, s: EnvSnapshot, gamma: f64, normalize: bool) -> Result<Self, Error> {
        let mut env = Self::with_normalizers(plant, gamma, normalize);
        let obs_dim = env.plant.obs_dim();
        match (&env.normalizers, &s.normalizers) {
            (None, None) => {}
            (Some(_), Some(n)) => {
                let widths_ok = |r: &RunningMeanStd, dim| r.mean.len() == dim && r.var.len() == dim;
                if !widths_ok(&n.obs.rms, obs_dim) {
                    return Err(Error::Checkpoint(format!(
                        "checkpoint observation statistics: {} means and {} variances, {} has {obs_dim} observations",
                        n.obs.rms.mean.len(),
                        n.obs.rms.var.len(),
                        env.plant.id()
                    )));
                }
                if !widths_ok(&n.reward.rms, 1) {
                    return Err(Error::Checkpoint(
                        "checkpoint reward statistics: not one-dimensional".into(),
                    ));
                }
            }
            (Some(_), None) => {
                return Err(Error::Checkpoint(format!(
                    "checkpoint: no normalizer statistics, but {} (a box plant with CleanRL's normalization) has them",
                    env.plant.id()
                )));
            }
            (None, Some(_)) => {
                return Err(Error::Checkpoint(format!(
                    "checkpoint: per-environment normalizer statistics, but {} has none (a discrete plant, or \
                     a configuration without CleanRL's normalization)",
                    env.plant.id()
                )));
            }
        }
        env.plant
            .restore(&s.state)
            .map_err(|e| Error::Checkpoint(format!("checkpoint plant state: {e}")))?;
        env.normalizers = s.normalizers;
        env.episode_return = s.episode_return;
        env.episode_length = s.episode_length;
        Ok(env)
    }

    /// The state to checkpoint.
    pub fn snapshot(&self) -> EnvSnapshot {
        EnvSnapshot {
            state: self.plant.save(),
            normalizers: self.normalizers.clone(),
            episode_return: self.episode_return,
            episode_length: self.episode_length,
        }
    }

    /// The plant inside.
    pub fn plant(&self) -> &dyn Plant {
        self.plant.as_ref()
    }

    /// The observation normalizer (box plants; frozen copies of it drive the evaluation).
    pub fn obs_normalizer(&self) -> Option<&ObsNormalizer> {
        self.normalizers.as_ref().map(|n| &n.obs)
    }

    /// The reward normalizer (box plants).
    pub fn reward_normalizer(&self) -> Option<&RewardNormalizer> {
        self.normalizers.as_ref().map(|n| &n.reward)
    }

    /// What the policy sees of the raw observation in `self.raw`, into `obs`: normalized with
    /// the statistics updated by it on a box plant, as it is on a discrete one.
    fn observe_raw(&mut self, obs: &mut [f32]) {
        match &mut self.normalizers {
            Some(n) => n.obs.observe(&self.raw, obs),
            None => obs.copy_from_slice(&self.raw),
        }
    }

    /// Starts an episode from a random state; writes the observation the policy sees (the
    /// reset observation updates the statistics).
    pub fn reset(&mut self, rng: &mut TrainRng, obs: &mut [f32]) {
        self.plant.reset(rng, &mut self.raw);
        self.episode_return = 0.0;
        self.episode_length = 0;
        self.observe_raw(obs);
    }

    /// One step with the policy's action (unclipped values on a box plant, `[i as f32]` on a
    /// discrete one); a finished episode is reset from `rng`. Writes the next observation.
    pub fn step(&mut self, action: &[f32], rng: &mut TrainRng, obs: &mut [f32]) -> WrappedStep {
        let s = match &mut self.clip {
            Some(b) => {
                clip_action(action, &b.low, &b.high, &mut b.clipped);
                self.plant.step(&b.clipped, &mut self.raw)
            }
            None => self.plant.step(action, &mut self.raw),
        };
        self.episode_return += s.reward;
        self.episode_length += 1;
        self.observe_raw(obs);
        let reward = match &mut self.normalizers {
            Some(n) => n.reward.normalize(s.reward, s.terminated, self.gamma),
            None => s.reward,
        };
        let done = s.done();
        let episode = done.then_some((self.episode_return, self.episode_length));
        if done {
            self.reset(rng, obs);
        }
        WrappedStep {
            reward,
            terminated: s.terminated,
            truncated: s.truncated,
            episode,
        }
    }
}

/// SB3's `VecNormalize` (`norm_obs` and `norm_reward`, `clip_obs` and `clip_reward` 10, ε 1e-8):
/// one observation statistic and one statistic of the discounted returns, shared by all the
/// environments and updated with each step's batch (one row per environment, NumPy's batch
/// moments merged by [`RunningMeanStd::update`]). The observations it sees are those the vector
/// env returns: after a done the reset one, never the terminal one. Frozen (only
/// [`SharedNormalizer::obs`]'s [`ObsNormalizer::apply`]) at evaluation and when teaching.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SharedNormalizer {
    /// The observation statistics (applied as NormalizeObservation's: `(x − μ)/sqrt(var + ε)`,
    /// clipped to ±10).
    pub obs: ObsNormalizer,
    /// The statistics of the discounted returns (`ret_rms`).
    pub ret: RunningMeanStd,
    /// Each environment's discounted return (`returns`), 0 after a done.
    pub returns: Vec<f64>,
}

impl SharedNormalizer {
    /// Fresh statistics for `num_envs` environments of `obs_dim` observations.
    pub fn new(obs_dim: usize, num_envs: usize) -> Self {
        SharedNormalizer {
            obs: ObsNormalizer::new(obs_dim),
            ret: RunningMeanStd::new(1),
            returns: vec![0.0; num_envs],
        }
    }

    /// Checks the widths against a run of `num_envs` environments of `obs_dim` observations.
    pub fn check(&self, obs_dim: usize, num_envs: usize) -> Result<(), String> {
        let rms = &self.obs.rms;
        if rms.mean.len() != obs_dim || rms.var.len() != obs_dim {
            return Err(format!(
                "shared observation statistics: {} means and {} variances for {obs_dim} observations",
                rms.mean.len(),
                rms.var.len()
            ));
        }
        if self.ret.mean.len() != 1 || self.ret.var.len() != 1 {
            return Err("shared return statistics: not one-dimensional".into());
        }
        if self.returns.len() != num_envs {
            return Err(format!(
                "shared normalizer: {} returns for {num_envs} environments",
                self.returns.len()
            ));
        }
        Ok(())
    }

    /// Updates the observation statistics with the batch `obs` (`num_envs × obs_dim` raw
    /// observations), then normalizes it in place: `VecNormalize.reset`'s and `step_wait`'s
    /// `obs_rms.update(obs)`, `normalize_obs(obs)`.
    pub fn observe(&mut self, obs: &mut [f32]) {
        let dim = self.obs.dim();
        if dim == 0 {
            return;
        }
        let rows: Vec<f64> = obs.iter().map(|x| f64::from(*x)).collect();
        self.obs.rms.update(&rows);
        let mut raw = vec![0.0f32; dim];
        for row in obs.chunks_exact_mut(dim) {
            raw.copy_from_slice(row);
            self.obs.apply(&raw, row);
        }
    }

    /// One step's rewards (one per environment, raw in, normalized out) and dones:
    /// `returns ← returns·γ + r`, `ret_rms.update(returns)`, `r ← clip(r / sqrt(var + ε), ±10)`,
    /// then `returns[done] ← 0` (termination and truncation alike).
    pub fn rewards(&mut self, rewards: &mut [f64], dones: &[bool], gamma: f64) {
        debug_assert!(rewards.len() == self.returns.len() && dones.len() == self.returns.len());
        for (ret, r) in self.returns.iter_mut().zip(rewards.iter()) {
            *ret = *ret * gamma + r;
        }
        self.ret.update(&self.returns);
        let scale = (self.ret.var[0] + NORM_EPS).sqrt();
        for r in rewards.iter_mut() {
            *r = (*r / scale).clamp(-REWARD_CLIP, REWARD_CLIP);
        }
        for (ret, done) in self.returns.iter_mut().zip(dones) {
            if *done {
                *ret = 0.0;
            }
        }
    }
}
