//! The gymnasium 0.29.1 wrapper stack CleanRL puts around Pendulum-v1, innermost first:
//! RecordEpisodeStatistics (raw returns) → ClipAction → NormalizeObservation → clip obs to
//! ±10 → NormalizeReward(γ) → clip reward to ±10, inside a one-env `SyncVectorEnv` that
//! resets a finished episode at once and returns the reset observation.
//!
//! The order matters: episode statistics see raw rewards, the observation statistics see the
//! last observation of an episode *and* the reset observation after it, and the reward
//! normalizer's return accumulator is cut only by termination (never by the time limit), so on
//! Pendulum it runs across episodes for the whole run.

use dtpo_core::env::{Env, Pendulum, PendulumState};
use rand_core::Rng;
use serde::{Deserialize, Serialize};

/// Observation width of Pendulum.
pub const OBS_DIM: usize = 3;
/// `RunningMeanStd`'s initial count (`epsilon` in gymnasium), so the first update does not
/// divide by zero.
pub const RMS_INITIAL_COUNT: f64 = 1e-4;
/// Added to the variance before the square root in both normalizers.
pub const NORM_EPS: f64 = 1e-8;
/// CleanRL's `TransformObservation` clip.
pub const OBS_CLIP: f64 = 10.0;
/// CleanRL's `TransformReward` clip.
pub const REWARD_CLIP: f64 = 10.0;
/// Pendulum-v1's action box is `[−MAX_TORQUE, MAX_TORQUE]`.
pub const MAX_TORQUE: f32 = 2.0;

/// ClipAction: `np.clip(a, −2, 2)` (NaN stays NaN, as in NumPy; the simulator clips again
/// anyway, so this only matters for what a caller sees).
pub fn clip_action(action: f32) -> f32 {
    action.clamp(-MAX_TORQUE, MAX_TORQUE)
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

impl Default for ObsNormalizer {
    fn default() -> Self {
        ObsNormalizer {
            rms: RunningMeanStd::new(OBS_DIM),
        }
    }
}

impl ObsNormalizer {
    /// Updates the statistics with `raw`, then normalizes it (what training sees).
    pub fn observe(&mut self, raw: [f32; OBS_DIM]) -> [f32; OBS_DIM] {
        self.rms.update_one(&raw.map(f64::from));
        self.apply(raw)
    }

    /// `clip((raw − μ)/sqrt(var + 1e-8), ±10)` with the current statistics, rounded to f32
    /// (`torch.Tensor(next_obs)`), without updating them.
    pub fn apply(&self, raw: [f32; OBS_DIM]) -> [f32; OBS_DIM] {
        let mut out = [0.0f32; OBS_DIM];
        for (d, o) in out.iter_mut().enumerate() {
            let z = (f64::from(raw[d]) - self.rms.mean[d]) / (self.rms.var[d] + NORM_EPS).sqrt();
            *o = z.clamp(-OBS_CLIP, OBS_CLIP) as f32;
        }
        out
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

/// What one step of the wrapped environment returns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WrappedStep {
    /// The normalized observation to act on next (the reset observation after a done).
    pub obs: [f32; OBS_DIM],
    /// The normalized, clipped reward.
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

/// The wrapped environment's state, as a checkpoint stores it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvSnapshot {
    /// Simulator state.
    pub state: PendulumState,
    /// Steps into the current episode.
    pub elapsed: u32,
    /// NormalizeObservation's statistics.
    pub obs: ObsNormalizer,
    /// NormalizeReward's statistics and accumulator.
    pub reward: RewardNormalizer,
    /// RecordEpisodeStatistics: raw return so far.
    pub episode_return: f64,
    /// RecordEpisodeStatistics: steps so far.
    pub episode_length: u32,
}

/// Pendulum-v1 inside CleanRL's wrapper stack, with autoreset.
#[derive(Clone, Debug)]
pub struct NormalizedPendulum {
    env: Pendulum,
    gamma: f64,
    obs: ObsNormalizer,
    reward: RewardNormalizer,
    episode_return: f64,
    episode_length: u32,
}

impl NormalizedPendulum {
    /// Fresh statistics; call [`NormalizedPendulum::reset`] before stepping.
    pub fn new(gamma: f64) -> Self {
        NormalizedPendulum {
            env: Pendulum::default(),
            gamma,
            obs: ObsNormalizer::default(),
            reward: RewardNormalizer::default(),
            episode_return: 0.0,
            episode_length: 0,
        }
    }

    /// Continues from a snapshot; errors if the statistics have the wrong widths.
    pub fn from_snapshot(s: EnvSnapshot, gamma: f64) -> Result<Self, String> {
        let widths_ok = |r: &RunningMeanStd, dim| r.mean.len() == dim && r.var.len() == dim;
        if !widths_ok(&s.obs.rms, OBS_DIM) || !widths_ok(&s.reward.rms, 1) {
            return Err("checkpoint: normalizer statistics have the wrong width".into());
        }
        let mut env = Pendulum::default();
        env.restore(s.state, s.elapsed);
        Ok(NormalizedPendulum {
            env,
            gamma,
            obs: s.obs,
            reward: s.reward,
            episode_return: s.episode_return,
            episode_length: s.episode_length,
        })
    }

    /// The state to checkpoint.
    pub fn snapshot(&self) -> EnvSnapshot {
        EnvSnapshot {
            state: self.env.state(),
            elapsed: self.env.elapsed_steps(),
            obs: self.obs.clone(),
            reward: self.reward.clone(),
            episode_return: self.episode_return,
            episode_length: self.episode_length,
        }
    }

    /// The observation normalizer (frozen copies of it drive the evaluation).
    pub fn obs_normalizer(&self) -> &ObsNormalizer {
        &self.obs
    }

    /// The reward normalizer.
    pub fn reward_normalizer(&self) -> &RewardNormalizer {
        &self.reward
    }

    /// Starts an episode from a random state; the reset observation updates the statistics.
    pub fn reset<R: Rng + ?Sized>(&mut self, rng: &mut R) -> [f32; OBS_DIM] {
        let raw = self.env.reset(rng);
        self.episode_return = 0.0;
        self.episode_length = 0;
        self.obs.observe(raw)
    }

    /// One step with the raw (unclipped) policy action; a finished episode is reset from `rng`.
    pub fn step<R: Rng + ?Sized>(&mut self, action: f32, rng: &mut R) -> WrappedStep {
        let s = self.env.step(&[clip_action(action)]);
        self.episode_return += s.reward;
        self.episode_length += 1;
        let obs = self.obs.observe(s.obs);
        let reward = self.reward.normalize(s.reward, s.terminated, self.gamma);
        let done = s.done();
        let episode = done.then_some((self.episode_return, self.episode_length));
        let obs = if done { self.reset(rng) } else { obs };
        WrappedStep {
            obs,
            reward,
            terminated: s.terminated,
            truncated: s.truncated,
            episode,
        }
    }
}
