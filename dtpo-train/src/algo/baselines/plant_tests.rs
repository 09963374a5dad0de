//! The baselines on plants other than Pendulum: two small synthetic ones defined here, a box of
//! two dimensions with different bounds (RPO, the Gaussian head) and a `Discrete(2)` walk (PPO,
//! the categorical head). Each plant panics on an action outside its space, so every run here
//! also proves that the clips and the sampled indices are right.

use dtpo_core::env::{ActionSpace, Env, Step};
use rand_core::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use super::agent::{Agent, AgentOptimizer, Head};
use super::categorical;
use super::loss::{LossCoefs, LossScratch, Minibatch, loss_and_grad};
use super::wrappers::{
    NORM_EPS, Normalizers, ObsNormalizer, RMS_INITIAL_COUNT, RewardNormalizer, RunningMeanStd, SharedNormalizer,
    WrappedEnv,
};
use super::*;
use crate::learn::mlp::init::uniform_f64;
use crate::rng::TrainRng;
use crate::sim::plant::{EnvPlant, Plant, PlantState};

// ------------------------------------------------------------------ the plants

/// Drift2's state.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
struct Drift2State {
    x: f64,
    y: f64,
}

/// A point pushed by two actions with different boxes, `a₀ ∈ [−1, 1]` and `a₁ ∈ [0, 0.5]`;
/// reward `−(x² + y²)`; terminated near the origin, truncated after 40 steps. No solve
/// threshold, so nothing is "reached".
#[derive(Clone, Debug)]
struct Drift2 {
    state: Drift2State,
    elapsed: u32,
}

const DRIFT2_LOW: [f32; 2] = [-1.0, 0.0];
const DRIFT2_HIGH: [f32; 2] = [1.0, 0.5];

impl Drift2 {
    fn new() -> Self {
        Drift2 {
            state: Drift2State { x: 0.5, y: 0.5 },
            elapsed: 0,
        }
    }

    fn boxed() -> Box<dyn Plant> {
        EnvPlant::boxed(Self::new())
    }
}

impl Env<3, 2> for Drift2 {
    type State = Drift2State;
    const FEATURES: [&'static str; 3] = ["x", "y", "xy"];
    const ID: &'static str = "Drift2-test";
    const REWARD_THRESHOLD: Option<f64> = None;

    fn observation_bounds(&self) -> ([f32; 3], [f32; 3]) {
        ([f32::NEG_INFINITY; 3], [f32::INFINITY; 3])
    }

    fn action_space(&self) -> ActionSpace<[f32; 2]> {
        ActionSpace::Box {
            low: DRIFT2_LOW,
            high: DRIFT2_HIGH,
        }
    }

    fn max_episode_steps(&self) -> u32 {
        40
    }

    fn reset<R: Rng + ?Sized>(&mut self, rng: &mut R) -> [f32; 3] {
        let x = -1.0 + 2.0 * uniform_f64(rng);
        let y = -1.0 + 2.0 * uniform_f64(rng);
        self.reset_to(Drift2State { x, y })
    }

    fn state(&self) -> Drift2State {
        self.state
    }

    fn elapsed_steps(&self) -> u32 {
        self.elapsed
    }

    fn restore(&mut self, state: Drift2State, elapsed_steps: u32) {
        self.state = state;
        self.elapsed = elapsed_steps;
    }

    fn observation(&self) -> [f32; 3] {
        let Drift2State { x, y } = self.state;
        [x as f32, y as f32, (x * y) as f32]
    }

    fn step(&mut self, action: &[f32; 2]) -> Step<3> {
        assert!(
            self.action_space().contains(action),
            "ClipAction let {action:?} through"
        );
        let Drift2State { x, y } = self.state;
        let (x, y) = (x + 0.2 * f64::from(action[0]), y + 0.4 * (f64::from(action[1]) - 0.25));
        self.state = Drift2State { x, y };
        self.elapsed += 1;
        Step {
            obs: self.observation(),
            reward: -(x * x + y * y),
            terminated: x * x + y * y < 0.01,
            truncated: self.elapsed >= self.max_episode_steps(),
        }
    }
}

/// Walk's state: the position on `0..=WALK_GOAL`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct WalkState {
    pos: i32,
}

const WALK_GOAL: i32 = 6;
pub(crate) const WALK_THRESHOLD: f64 = 0.9;

/// A walk on `0..=6` from a random inner position: action 1 steps right, 0 left (0 is a wall);
/// +1 and termination at 6, −0.01 per step otherwise; truncated after 30 steps.
#[derive(Clone, Debug)]
pub(crate) struct Walk {
    state: WalkState,
    elapsed: u32,
}

impl Walk {
    fn new() -> Self {
        Walk {
            state: WalkState { pos: 3 },
            elapsed: 0,
        }
    }

    pub(crate) fn boxed() -> Box<dyn Plant> {
        EnvPlant::boxed(Self::new())
    }
}

impl Env<2, 1> for Walk {
    type State = WalkState;
    const FEATURES: [&'static str; 2] = ["position", "distance"];
    const ID: &'static str = "Walk-test";
    const REWARD_THRESHOLD: Option<f64> = Some(WALK_THRESHOLD);

    fn observation_bounds(&self) -> ([f32; 2], [f32; 2]) {
        ([0.0, 0.0], [1.0, 1.0])
    }

    fn action_space(&self) -> ActionSpace<[f32; 1]> {
        ActionSpace::Discrete(2)
    }

    fn max_episode_steps(&self) -> u32 {
        30
    }

    fn reset<R: Rng + ?Sized>(&mut self, rng: &mut R) -> [f32; 2] {
        let pos = 1 + (uniform_f64(rng) * f64::from(WALK_GOAL - 1)) as i32;
        self.reset_to(WalkState { pos })
    }

    fn state(&self) -> WalkState {
        self.state
    }

    fn elapsed_steps(&self) -> u32 {
        self.elapsed
    }

    fn restore(&mut self, state: WalkState, elapsed_steps: u32) {
        self.state = state;
        self.elapsed = elapsed_steps;
    }

    fn observation(&self) -> [f32; 2] {
        let p = self.state.pos as f32 / WALK_GOAL as f32;
        [p, 1.0 - p]
    }

    fn step(&mut self, action: &[f32; 1]) -> Step<2> {
        let i = self
            .action_space()
            .index(action)
            .unwrap_or_else(|| panic!("{action:?} is not an action of Discrete(2)"));
        let pos = if i == 1 {
            self.state.pos + 1
        } else {
            (self.state.pos - 1).max(0)
        };
        self.state = WalkState { pos };
        self.elapsed += 1;
        let terminated = pos >= WALK_GOAL;
        Step {
            obs: self.observation(),
            reward: if terminated { 1.0 } else { -0.01 },
            terminated,
            truncated: self.elapsed >= self.max_episode_steps(),
        }
    }
}

// ------------------------------------------------------------------ helpers

fn rng(seed: u64) -> TrainRng {
    TrainRng::seed_from_u64(seed)
}

fn uniform(r: &mut TrainRng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * uniform_f64(r)
}

/// ppo.py on the walk, shrunk to seconds: 4 environments of 32 steps, 4 minibatches of 32,
/// 4 epochs, 4 iterations.
pub(crate) fn walk_config() -> BaselineConfig {
    BaselineConfig {
        env_id: Walk::ID.into(),
        total_timesteps: 4 * 4 * 32,
        num_steps: 32,
        seed: 3,
        ..BaselineConfig::ppo_discrete()
    }
}

/// RPO on the two-dimensional box: one environment of 128 steps, 4 minibatches, 2 epochs,
/// 3 iterations.
fn drift2_config() -> BaselineConfig {
    BaselineConfig {
        env_id: Drift2::ID.into(),
        total_timesteps: 3 * 128,
        num_steps: 128,
        num_minibatches: 4,
        update_epochs: 2,
        seed: 5,
        ..BaselineConfig::rpo()
    }
}

/// The checkpoint as bytes, with the wall time (the one field allowed to differ) zeroed.
pub(crate) fn state_bytes(t: &BaselineTrainer) -> Vec<u8> {
    let mut cp = t.checkpoint();
    cp.wall_seconds = 0.0;
    postcard::to_stdvec(&cp).unwrap()
}

pub(crate) fn without_wall(mut m: BaselineIterationMetrics) -> BaselineIterationMetrics {
    m.wall_seconds = 0.0;
    m
}

// ------------------------------------------------------------------ configurations

#[test]
fn ppo_py_defaults_and_the_script_each_plant_gets() {
    let c = BaselineConfig::ppo_discrete();
    c.validate().unwrap();
    assert_eq!(
        (
            c.variant,
            c.env_id.as_str(),
            c.total_timesteps,
            c.learning_rate,
            c.anneal_lr
        ),
        (Variant::Ppo, "CartPole-v1", 500_000, 2.5e-4, true)
    );
    assert_eq!(
        (c.num_envs, c.num_steps, c.num_minibatches, c.update_epochs),
        (4, 128, 4, 4)
    );
    assert_eq!(
        (c.batch_size(), c.minibatch_size(), c.num_iterations()),
        (512, 128, 976)
    );
    assert_eq!(
        (c.gamma, c.gae_lambda, c.clip_coef, c.ent_coef, c.vf_coef),
        (0.99, 0.95, 0.2, 0.01, 0.5)
    );
    assert_eq!((c.max_grad_norm, c.target_kl, c.rpo_alpha), (0.5, None, 0.0));
    assert!(c.norm_adv && c.clip_vloss);

    let walk = Walk::boxed();
    let ppo = BaselineConfig::for_plant(Variant::Ppo, walk.as_ref()).unwrap();
    assert_eq!(
        ppo,
        BaselineConfig {
            env_id: "Walk-test".into(),
            ..BaselineConfig::ppo_discrete()
        }
    );
    let pendulum = crate::sim::registry::make("Pendulum-v1").unwrap();
    assert_eq!(
        BaselineConfig::for_plant(Variant::Rpo, pendulum.as_ref()).unwrap(),
        BaselineConfig::rpo()
    );
    assert_eq!(
        BaselineConfig::for_plant(Variant::Ppo, pendulum.as_ref()).unwrap(),
        BaselineConfig::ppo()
    );
    let drift = BaselineConfig::for_plant(Variant::Rpo, Drift2::boxed().as_ref()).unwrap();
    assert_eq!((drift.env_id.as_str(), drift.num_steps), ("Drift2-test", 2048));
}

#[test]
fn rpo_on_a_discrete_plant_is_refused_with_the_way_out() {
    let e = BaselineConfig::for_plant(Variant::Rpo, Walk::boxed().as_ref())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("Walk-test has a Discrete(2) action space") && e.contains("--algo ppo"),
        "{e}"
    );
    let rpo = BaselineConfig {
        variant: Variant::Rpo,
        rpo_alpha: 0.5,
        ..walk_config()
    };
    let e = BaselineTrainer::with_plant(rpo, Walk::boxed()).unwrap_err().to_string();
    assert!(e.contains("Discrete(2)") && e.contains("--algo ppo"), "{e}");
}

#[test]
fn a_box_plant_runs_one_environment_and_the_config_names_its_plant() {
    let two = BaselineConfig {
        num_envs: 2,
        ..drift2_config()
    };
    let e = BaselineTrainer::with_plant(two, Drift2::boxed())
        .unwrap_err()
        .to_string();
    assert!(e.contains("num_envs 2") && e.contains("Drift2-test"), "{e}");
    let e = BaselineTrainer::with_plant(drift2_config(), Walk::boxed())
        .unwrap_err()
        .to_string();
    assert!(e.contains("\"Drift2-test\"") && e.contains("\"Walk-test\""), "{e}");
    // Not registered: only with_plant can run it.
    let e = BaselineTrainer::new(drift2_config()).unwrap_err().to_string();
    assert!(e.contains("unknown environment \"Drift2-test\""), "{e}");
}

#[test]
fn the_target_return_is_the_registrys_or_the_plants_threshold() {
    let walk = BaselineTrainer::with_plant(walk_config(), Walk::boxed()).unwrap();
    assert_eq!(walk.target_return(), Some(WALK_THRESHOLD));
    let drift = BaselineTrainer::with_plant(drift2_config(), Drift2::boxed()).unwrap();
    assert_eq!(drift.target_return(), None);
    let pendulum = BaselineTrainer::new(BaselineConfig::ppo()).unwrap();
    assert_eq!(pendulum.target_return(), Some(-200.0));
}

// ------------------------------------------------------------------ a box of two dimensions

#[test]
fn wrapped_two_dimensional_box_clips_each_dimension_and_normalizes_every_observation() {
    let mut env = WrappedEnv::new(Drift2::boxed(), 0.99);
    let mut r = rng(8);
    let mut obs = [0.0f32; 3];
    env.reset(&mut r, &mut obs);
    for t in 0..100 {
        // Far outside both bounds, on either side: the plant panics unless each dimension is
        // clipped to its own box.
        let a = if t % 2 == 0 { [5.0, -3.0] } else { [-4.0, 0.9] };
        let s = env.step(&a, &mut r, &mut obs);
        assert!(obs.iter().all(|x| x.abs() <= 10.0) && s.reward.abs() <= 10.0);
    }
    let norm = env.obs_normalizer().unwrap();
    assert_eq!(norm.dim(), 3);
    // 100 step observations, the first reset and one reset per ended episode.
    assert!(norm.rms.count > 101.0 + RMS_INITIAL_COUNT - 1e-9);
    assert_eq!(env.reward_normalizer().unwrap().rms.dim(), 1);
}

#[test]
fn rpo_on_a_two_dimensional_box_has_two_means_two_log_stds_and_stays_in_the_box() {
    let mut t = BaselineTrainer::with_plant(drift2_config(), Drift2::boxed()).unwrap();
    assert_eq!(t.agent().head(), Head::Gaussian { dim: 2 });
    assert_eq!(t.agent().actor().sizes(), &[3, 64, 64, 2]);
    assert_eq!(t.agent().critic().sizes(), &[3, 64, 64, 1]);
    assert_eq!(t.agent().logstd(), &[0.0, 0.0]);
    let metrics: Vec<_> = std::iter::from_fn(|| t.step()).collect();
    assert_eq!(metrics.len(), 3);
    for m in &metrics {
        assert!(m.pg_loss.is_finite() && m.v_loss.is_finite() && m.approx_kl.is_finite());
        // The entropy of a diagonal Gaussian sums its dimensions.
        let logstd = t.agent().logstd();
        assert!(m.entropy > 2.0 * 1.0 && m.entropy < 2.0 * 1.6, "{}", m.entropy);
        assert!(logstd.iter().all(|s| s.abs() < 0.1));
    }
    // The log-std moved per dimension, and action_std reports their mean σ.
    let logstd = t.agent().logstd().to_vec();
    assert_ne!(logstd[0], logstd[1]);
    let mean_std = (f64::from(logstd[0]).exp() + f64::from(logstd[1]).exp()) / 2.0;
    assert_eq!(metrics[2].action_std, Some(mean_std));

    // The deterministic action is clipped per dimension, even for observations far outside
    // anything seen.
    let mut scratch = PolicyScratch::default();
    let mut r = rng(1);
    for _ in 0..200 {
        let raw = [
            uniform(&mut r, -50.0, 50.0) as f32,
            uniform(&mut r, -50.0, 50.0) as f32,
            0.0,
        ];
        let mut a = [0.0f32; 2];
        t.deterministic_action(&raw, &mut a, &mut scratch);
        assert!((-1.0..=1.0).contains(&a[0]) && (0.0..=0.5).contains(&a[1]), "{a:?}");
    }
    // And the evaluation runs it (the plant would panic on an action outside its box).
    let starts = crate::sim::rollout::final_start_states(t.plant(), 1, 4);
    let eval = t.evaluate(&starts, 0.99);
    assert_eq!(eval.returns.len(), 4);
    assert!(eval.returns.iter().all(|r| *r < 0.0 && r.is_finite()));

    // The checkpoint holds the plant's sizes.
    let cp = t.checkpoint();
    assert_eq!((cp.logstd.len(), cp.envs.len(), cp.next_obs.len()), (2, 1, 3));
    assert_eq!(cp.envs[0].normalizers.as_ref().unwrap().obs.dim(), 3);
}

#[test]
fn rpo_on_a_two_dimensional_box_resumes_bit_identically() {
    let mut whole = BaselineTrainer::with_plant(drift2_config(), Drift2::boxed()).unwrap();
    let expected: Vec<_> = std::iter::from_fn(|| whole.step()).map(without_wall).collect();
    let mut first = BaselineTrainer::with_plant(drift2_config(), Drift2::boxed()).unwrap();
    let m1 = without_wall(first.step().unwrap());
    let cp: BaselineCheckpoint = postcard::from_bytes(&postcard::to_stdvec(&first.checkpoint()).unwrap()).unwrap();
    let mut resumed = BaselineTrainer::from_checkpoint_with_plant(cp, Drift2::boxed()).unwrap();
    let rest: Vec<_> = std::iter::from_fn(|| resumed.step()).map(without_wall).collect();
    assert_eq!([vec![m1], rest].concat(), expected);
    assert_eq!(state_bytes(&resumed), state_bytes(&whole));
}

// ------------------------------------------------------------------ the categorical head

/// A random minibatch for a categorical `agent` whose ratios and value deltas stay away from
/// the clip kinks (so that the loss is differentiable where it is probed).
fn kink_free_categorical_minibatch(agent: &Agent, n: usize, b: usize, seed: u64) -> Minibatch {
    let mut r = rng(seed);
    let obs_dim = agent.obs_dim();
    let mut mb = Minibatch::default();
    for _ in 0..b * obs_dim {
        mb.obs.push(uniform(&mut r, -2.0, 2.0) as f32);
    }
    let mut logits = vec![0.0f32; b * n];
    let mut value = vec![0.0f32; b];
    agent.actor().predict(&mb.obs, &mut logits);
    agent.critic().predict(&mb.obs, &mut value);
    let away = |r: &mut TrainRng, lo: f64, hi: f64, kinks: &[f64]| loop {
        let x = uniform(r, lo, hi);
        if kinks.iter().all(|k| (x - k).abs() > 0.03) {
            return x;
        }
    };
    let (up, down) = (1.2f64.ln(), 0.8f64.ln());
    let mut logp = vec![0.0f64; n];
    for i in 0..b {
        let action = (uniform_f64(&mut r) * n as f64) as usize;
        categorical::log_softmax(&logits[i * n..(i + 1) * n], &mut logp);
        mb.actions.push(action as f32);
        // logratio = −offset: some samples clipped on either side, none near the kink.
        mb.old_logp.push(logp[action] + away(&mut r, -0.4, 0.4, &[up, down]));
        mb.advantages.push(uniform(&mut r, -2.0, 2.0) as f32);
        mb.values.push(value[i] + away(&mut r, -0.4, 0.4, &[-0.2, 0.2]) as f32);
        mb.returns.push(value[i] + uniform(&mut r, -1.0, 1.0) as f32);
    }
    mb
}

#[test]
fn categorical_loss_gradient_matches_finite_differences() {
    let n = 3;
    let mut agent = Agent::new(2, Head::Categorical { n }, &mut rng(21));
    // Sharper logits than the 0.01-gain init, so that the probabilities differ and the entropy
    // gradient is far from zero.
    for w in agent.params_mut().1.kernel_mut(2) {
        *w *= 150.0;
    }
    assert!(agent.logstd().is_empty());
    let coefs = LossCoefs {
        clip_coef: 0.2,
        clip_vloss: true,
        // Large, so that a wrong entropy gradient shows.
        ent_coef: 0.5,
        vf_coef: 0.5,
        norm_adv: true,
    };
    let mb = kink_free_categorical_minibatch(&agent, n, 64, 6);
    let mut s = LossScratch::default();
    let base = loss_and_grad(&mut agent, &mb, &coefs, &mut s);
    assert!(base.clipfrac > 0.0 && base.clipfrac < 1.0, "{base:?}");
    assert!(base.entropy > 0.0 && base.entropy < (n as f64).ln());
    assert!(agent.logstd_grad().is_empty());
    let (critic_grads, actor_grads) = (agent.critic().grads().to_vec(), agent.actor().grads().to_vec());

    let loss_at = |edit: &dyn Fn(&mut Agent, f32), s: &mut LossScratch| {
        let h = 1e-3;
        let mut plus = agent.clone();
        edit(&mut plus, h);
        let mut minus = agent.clone();
        edit(&mut minus, -h);
        let lp = loss_and_grad(&mut plus, &mb, &coefs, s).loss;
        let lm = loss_and_grad(&mut minus, &mb, &coefs, s).loss;
        (lp - lm) / (2.0 * f64::from(h))
    };
    let close = |fd: f64, an: f64, what: &str| {
        assert!(
            (fd - an).abs() <= 2e-5 + 1e-3 * an.abs(),
            "{what}: finite difference {fd} vs analytic {an}"
        );
    };
    let n_actor = actor_grads.len();
    // Every logit's output bias (∂loss/∂lⱼ summed over the minibatch), an output-layer weight
    // and a first-layer weight.
    for idx in [n_actor - 3, n_actor - 2, n_actor - 1, n_actor - 10, 1] {
        let fd = loss_at(&|a, h| a.params_mut().1.params_mut()[idx] += h, &mut s);
        close(fd, f64::from(actor_grads[idx]), &format!("actor[{idx}]"));
    }
    let n_critic = critic_grads.len();
    for idx in [n_critic - 1, 7] {
        let fd = loss_at(&|a, h| a.params_mut().0.params_mut()[idx] += h, &mut s);
        close(fd, f64::from(critic_grads[idx]), &format!("critic[{idx}]"));
    }
    // The entropy term alone: with no advantage and no value loss, the gradient is the
    // entropy bonus's, checked the same way.
    let bonus_only = LossCoefs {
        vf_coef: 0.0,
        norm_adv: false,
        ..coefs
    };
    let mut zero_adv = mb.clone();
    zero_adv.advantages.fill(0.0);
    let mut a = agent.clone();
    loss_and_grad(&mut a, &zero_adv, &bonus_only, &mut s);
    let bias_grad = f64::from(a.actor().grads()[n_actor - 1]);
    let fd = {
        let at = |h: f32| {
            let mut x = agent.clone();
            x.params_mut().1.params_mut()[n_actor - 1] += h;
            loss_and_grad(&mut x, &zero_adv, &bonus_only, &mut LossScratch::default()).loss
        };
        (at(1e-3) - at(-1e-3)) / 2e-3
    };
    assert!(bias_grad.abs() > 1e-4, "the entropy bonus has a gradient: {bias_grad}");
    close(fd, bias_grad, "entropy bonus");
}

#[test]
fn categorical_rollout_stores_valid_indices_and_their_log_probabilities() {
    let mut t = BaselineTrainer::with_plant(walk_config(), Walk::boxed()).unwrap();
    assert_eq!(t.agent().head(), Head::Categorical { n: 2 });
    assert_eq!(t.agent().actor().sizes(), &[2, 64, 64, 2]);
    assert!(t.obs_normalizer().is_none(), "ppo.py does not normalize observations");
    let m = t.step().unwrap();
    assert_eq!(m.action_std, None);
    // The initial policy is close to uniform: its entropy is close to ln 2.
    assert!((m.entropy - 2f64.ln()).abs() < 0.05, "{}", m.entropy);
    // Four environments: every episode is logged at a multiple of 4 steps (CleanRL's
    // global_step counts all environments), and there are 128 steps in all.
    assert_eq!(m.timesteps, 128);
    assert!(!m.episodes.is_empty());
    assert!(
        m.episodes
            .iter()
            .all(|e| e.global_step % 4 == 0 && e.global_step <= 128)
    );
    assert!(m.episodes.iter().all(|e| e.length <= 30));
    // Episodes that reach the goal end with +1; the others are truncated at −0.3.
    for e in &m.episodes {
        let expected = if e.length == 30 && e.episodic_return < 0.0 {
            -0.01 * 30.0
        } else {
            1.0 - 0.01 * f64::from(e.length - 1)
        };
        assert!((e.episodic_return - expected).abs() < 1e-9, "{e:?}");
    }
    // The deterministic policy is the argmax, as an index the plant accepts.
    let mut scratch = PolicyScratch::default();
    let mut a = [0.5f32];
    t.deterministic_action(&[0.5, 0.5], &mut a, &mut scratch);
    assert!(a[0] == 0.0 || a[0] == 1.0);
}

#[test]
fn discrete_ppo_learns_to_walk_right() {
    // 20 iterations of 128 steps: the greedy policy reaches the goal from every start.
    let config = BaselineConfig {
        total_timesteps: 20 * 4 * 32,
        ..walk_config()
    };
    let mut t = BaselineTrainer::with_plant(config, Walk::boxed()).unwrap();
    let starts = crate::sim::rollout::final_start_states(t.plant(), 1, 10);
    let before = t.evaluate(&starts, 0.99).mean_return();
    while t.step().is_some() {}
    let after = t.evaluate(&starts, 0.99);
    assert!(
        after.returns.iter().all(|r| *r > 0.9),
        "before {before}, after {:?}",
        after.returns
    );
}

// ------------------------------------------------------------------ checkpoints that do not fit

#[test]
fn checkpoints_that_do_not_fit_the_plant_are_refused_naming_the_part() {
    let walk = BaselineTrainer::with_plant(walk_config(), Walk::boxed()).unwrap();
    let refused = |edit: &dyn Fn(&mut BaselineCheckpoint), needle: &str| {
        let mut cp = walk.checkpoint();
        edit(&mut cp);
        let e = BaselineTrainer::from_checkpoint_with_plant(cp, Walk::boxed())
            .unwrap_err()
            .to_string();
        assert!(e.contains(needle), "expected {needle:?} in: {e}");
    };
    refused(&|cp| cp.logstd.push(0.0), "checkpoint log-std: 1 parameters");
    refused(
        &|cp| {
            cp.actor.pop();
        },
        "checkpoint actor",
    );
    refused(&|cp| cp.critic.push(0.0), "checkpoint critic");
    refused(
        &|cp| {
            cp.next_obs.pop();
        },
        "checkpoint next observations",
    );
    refused(
        &|cp| {
            cp.envs.pop();
        },
        "checkpoint: 3 environments, the config runs 4",
    );
    refused(
        &|cp| {
            cp.envs[1].normalizers = Some(Normalizers {
                obs: ObsNormalizer::new(2),
                reward: RewardNormalizer::default(),
            })
        },
        "environment 1: checkpoint: per-environment normalizer statistics, but Walk-test has none",
    );
    refused(
        &|cp| {
            cp.envs[2].state = PlantState {
                state: vec![],
                elapsed: 0,
            }
        },
        "environment 2: checkpoint plant state",
    );
    refused(&|cp| cp.envs[0].state.elapsed = 31, "at most 30");
    refused(
        &|cp| cp.config.env_id = "Pendulum-v1".into(),
        "the config is for \"Pendulum-v1\"",
    );

    // A box plant's checkpoint needs its statistics, of the plant's width.
    let drift = BaselineTrainer::with_plant(drift2_config(), Drift2::boxed()).unwrap();
    let mut cp = drift.checkpoint();
    cp.envs[0].normalizers.as_mut().unwrap().obs.rms.var.pop();
    let e = BaselineTrainer::from_checkpoint_with_plant(cp, Drift2::boxed())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("checkpoint observation statistics: 3 means and 2 variances"),
        "{e}"
    );
    let mut cp = drift.checkpoint();
    cp.envs[0].normalizers = None;
    let e = BaselineTrainer::from_checkpoint_with_plant(cp, Drift2::boxed())
        .unwrap_err()
        .to_string();
    assert!(e.contains("no normalizer statistics"), "{e}");
    let mut cp = drift.checkpoint();
    cp.optimizer = AgentOptimizer::new(walk.agent(), 1e-3);
    let e = BaselineTrainer::from_checkpoint_with_plant(cp, Drift2::boxed())
        .unwrap_err()
        .to_string();
    assert!(e.contains("optimizer"), "{e}");
}

// ------------------------------------------------------------------ without CleanRL's normalization

/// [`drift2_config`] as PPO with no normalization and two environments (the zoo's lander
/// settings' shape).
fn drift2_off_config() -> BaselineConfig {
    BaselineConfig {
        variant: Variant::Ppo,
        rpo_alpha: 0.0,
        normalize: Normalize::Off,
        num_envs: 2,
        num_steps: 64,
        ..drift2_config()
    }
}

#[test]
fn a_box_plant_runs_several_environments_only_without_cleanrls_normalization() {
    let bx = Drift2::boxed().action_space();
    let c = drift2_off_config();
    c.validate_for(&c.env_id, &bx).unwrap();
    let shared = BaselineConfig {
        normalize: Normalize::Shared,
        ..drift2_off_config()
    };
    shared.validate_for(&shared.env_id, &bx).unwrap();
    let script = BaselineConfig {
        normalize: Normalize::Script,
        ..drift2_off_config()
    };
    let e = script.validate_for(&script.env_id, &bx).unwrap_err().to_string();
    assert!(e.contains("num_envs") && e.contains("2: a box plant"), "{e}");
    assert!(BaselineTrainer::with_plant(script, Drift2::boxed()).is_err());
}

#[test]
fn without_normalization_a_box_plant_sees_raw_observations_and_rewards_and_still_clips() {
    let mut env = WrappedEnv::with_normalizers(Drift2::boxed(), 0.99, false);
    assert!(env.obs_normalizer().is_none() && env.reward_normalizer().is_none());
    let mut reference = Drift2::boxed();
    let mut r = rng(8);
    let mut r2 = rng(8);
    let (mut obs, mut raw) = ([0.0f32; 3], [0.0f32; 3]);
    env.reset(&mut r, &mut obs);
    reference.reset(&mut r2, &mut raw);
    assert_eq!(obs, raw);
    for t in 0..30 {
        // Outside both bounds: the plant panics unless ClipAction is still there.
        let a = if t % 2 == 0 { [5.0, -3.0] } else { [-4.0, 0.9] };
        let clipped = if t % 2 == 0 { [1.0, 0.0] } else { [-1.0, 0.5] };
        let s = env.step(&a, &mut r, &mut obs);
        let want = reference.step(&clipped, &mut raw);
        assert_eq!(s.reward, want.reward, "step {t}: the raw reward");
        if s.done() {
            break;
        }
        assert_eq!(obs, raw, "step {t}: the raw observation");
    }
    assert!(env.snapshot().normalizers.is_none());
}

#[test]
fn ppo_without_normalization_acts_on_raw_observations_and_resumes_bit_identically() {
    let mut t = BaselineTrainer::with_plant(drift2_off_config(), Drift2::boxed()).unwrap();
    assert!(t.obs_normalizer().is_none());
    let m = t.step().unwrap();
    assert_eq!(m.timesteps, 2 * 64);
    // The deterministic action is the actor mean on the raw observation, clipped to the box.
    let mut scratch = PolicyScratch::default();
    let mut r = rng(4);
    for _ in 0..50 {
        let raw = [
            uniform(&mut r, -3.0, 3.0) as f32,
            uniform(&mut r, -3.0, 3.0) as f32,
            uniform(&mut r, -3.0, 3.0) as f32,
        ];
        let mut a = [0.0f32; 2];
        t.deterministic_action(&raw, &mut a, &mut scratch);
        let mut mean = [0.0f32; 2];
        t.agent()
            .actor_outputs(&raw, &mut mean, &mut crate::learn::mlp::MlpScratch::new());
        assert_eq!(a, [mean[0].clamp(-1.0, 1.0), mean[1].clamp(0.0, 0.5)]);
    }
    let cp = t.checkpoint();
    assert!(cp.shared.is_none() && cp.envs.iter().all(|e| e.normalizers.is_none()));
    assert_eq!(cp.envs.len(), 2);

    let mut whole = BaselineTrainer::with_plant(drift2_off_config(), Drift2::boxed()).unwrap();
    let expected: Vec<_> = std::iter::from_fn(|| whole.step()).map(without_wall).collect();
    assert_eq!(expected.len(), 3);
    let cp: BaselineCheckpoint = postcard::from_bytes(&postcard::to_stdvec(&t.checkpoint()).unwrap()).unwrap();
    let mut resumed = BaselineTrainer::from_checkpoint_with_plant(cp, Drift2::boxed()).unwrap();
    let rest: Vec<_> = std::iter::from_fn(|| resumed.step()).map(without_wall).collect();
    assert_eq!([vec![without_wall(m)], rest].concat(), expected);
    assert_eq!(state_bytes(&resumed), state_bytes(&whole));

    // A checkpoint with per-environment statistics does not fit a configuration without them.
    let mut cp = whole.checkpoint();
    cp.envs[0].normalizers = Some(Normalizers {
        obs: ObsNormalizer::new(3),
        reward: RewardNormalizer::default(),
    });
    let e = BaselineTrainer::from_checkpoint_with_plant(cp, Drift2::boxed())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("environment 0: checkpoint: per-environment normalizer statistics"),
        "{e}"
    );
}

// ------------------------------------------------------------------ SB3's shared VecNormalize

#[test]
fn the_shared_normalizer_is_vecnormalize_on_each_steps_batch() {
    let mut n = SharedNormalizer::new(2, 3);
    // Three environments' observations: one batch, NumPy's batch mean and variance.
    let mut obs = [1.0f32, 10.0, 2.0, 20.0, 3.0, 60.0];
    n.observe(&mut obs);
    let mut want = RunningMeanStd::new(2);
    want.update_from_moments(&[2.0, 30.0], &[2.0 / 3.0, 1400.0 / 3.0], 3.0);
    assert_eq!(n.obs.rms, want);
    for (i, raw) in [1.0f64, 10.0, 2.0, 20.0, 3.0, 60.0].iter().enumerate() {
        let d = i % 2;
        let z = ((raw - want.mean[d]) / (want.var[d] + NORM_EPS).sqrt()).clamp(-10.0, 10.0) as f32;
        assert_eq!(obs[i], z, "{i}");
    }
    // Rewards: the returns accumulate with γ, their batch updates ret_rms, each reward is divided
    // by its std (no mean subtracted), and a done restarts that environment's return.
    let gamma = 0.5;
    let mut r = [1.0, -2.0, 4.0];
    n.rewards(&mut r, &[false, true, false], gamma);
    let mut ret = RunningMeanStd::new(1);
    ret.update(&[1.0, -2.0, 4.0]);
    assert_eq!(n.ret, ret);
    let s = (ret.var[0] + NORM_EPS).sqrt();
    assert_eq!(r, [1.0 / s, -2.0 / s, 4.0 / s]);
    assert_eq!(n.returns, vec![1.0, 0.0, 4.0]);
    let mut r = [2.0, 2.0, 2.0];
    n.rewards(&mut r, &[false; 3], gamma);
    assert_eq!(n.returns, vec![2.5, 2.0, 4.0]);
    ret.update(&[2.5, 2.0, 4.0]);
    assert_eq!(n.ret, ret);
    // A reward far beyond the returns' scale is clipped to ±10 (the statistics of a long run:
    // one batch hardly moves them).
    n.ret = RunningMeanStd {
        mean: vec![0.0],
        var: vec![1.0],
        count: 1e12,
    };
    let mut r = [1e3, -1e3, 0.0];
    n.rewards(&mut r, &[true; 3], gamma);
    assert_eq!(r, [10.0, -10.0, 0.0]);
    assert_eq!(n.returns, vec![0.0; 3]);
    assert!(n.check(2, 3).is_ok());
    assert!(n.check(3, 3).unwrap_err().contains("for 3 observations"));
    assert!(n.check(2, 4).unwrap_err().contains("3 returns for 4 environments"));
}

/// [`walk_config`] with SB3's shared normalizer.
fn walk_shared_config() -> BaselineConfig {
    BaselineConfig {
        normalize: Normalize::Shared,
        ..walk_config()
    }
}

#[test]
fn discrete_ppo_with_the_shared_normalizer_acts_on_frozen_statistics_and_resumes_bit_identically() {
    let mut t = BaselineTrainer::with_plant(walk_shared_config(), Walk::boxed()).unwrap();
    // The first batch is the four reset observations.
    let first = t.obs_normalizer().unwrap().clone();
    assert_eq!(first.rms.count, RMS_INITIAL_COUNT + 4.0);
    let m = t.step().unwrap();
    // One batch of four per step, so 32 more.
    let norm = t.obs_normalizer().unwrap().clone();
    assert_eq!(norm.rms.count, RMS_INITIAL_COUNT + 4.0 * 33.0);
    // The policy acts on the observation normalized with the statistics, which the
    // evaluation leaves as they are.
    let mut scratch = PolicyScratch::default();
    let mut mlp = crate::learn::mlp::MlpScratch::new();
    for x in [-1.0f32, -0.3, 0.0, 0.4, 1.0] {
        let raw = [x, 0.5 * x];
        let mut a = [0.0f32];
        t.deterministic_action(&raw, &mut a, &mut scratch);
        let mut seen = [0.0f32; 2];
        norm.apply(&raw, &mut seen);
        let mut logits = [0.0f32; 2];
        t.agent().actor_outputs(&seen, &mut logits, &mut mlp);
        assert_eq!(a[0], categorical::argmax(&logits) as f32);
    }
    let starts = crate::sim::rollout::final_start_states(t.plant(), 1, 4);
    t.evaluate(&starts, 0.99);
    assert_eq!(t.obs_normalizer(), Some(&norm));
    // The rewards trained on are the normalized ones: the walk's raw rewards are 0 or 1.
    let cp = t.checkpoint();
    let shared = cp.shared.as_ref().unwrap();
    assert!(shared.ret.count > 4.0 * 32.0);
    assert!(cp.envs.iter().all(|e| e.normalizers.is_none()));

    let mut whole = BaselineTrainer::with_plant(walk_shared_config(), Walk::boxed()).unwrap();
    let expected: Vec<_> = std::iter::from_fn(|| whole.step()).map(without_wall).collect();
    let cp: BaselineCheckpoint = postcard::from_bytes(&postcard::to_stdvec(&t.checkpoint()).unwrap()).unwrap();
    let mut resumed = BaselineTrainer::from_checkpoint_with_plant(cp, Walk::boxed()).unwrap();
    let rest: Vec<_> = std::iter::from_fn(|| resumed.step()).map(without_wall).collect();
    assert_eq!([vec![without_wall(m)], rest].concat(), expected);
    assert_eq!(state_bytes(&resumed), state_bytes(&whole));
    // The normalized run learns something else than the raw one from the same seed.
    let mut raw = BaselineTrainer::with_plant(walk_config(), Walk::boxed()).unwrap();
    while raw.step().is_some() {}
    assert_ne!(raw.agent().actor().params(), whole.agent().actor().params());

    // Shared statistics missing, not of the config's, or of the wrong width are refused.
    let refused = |edit: &dyn Fn(&mut BaselineCheckpoint), needle: &str| {
        let mut cp = whole.checkpoint();
        edit(&mut cp);
        let e = BaselineTrainer::from_checkpoint_with_plant(cp, Walk::boxed())
            .unwrap_err()
            .to_string();
        assert!(e.contains(needle), "expected {needle:?} in: {e}");
    };
    refused(&|cp| cp.shared = None, "the checkpoint has none");
    refused(
        &|cp| cp.config.normalize = Normalize::Script,
        "the config does not normalize with them",
    );
    refused(
        &|cp| {
            cp.shared.as_mut().unwrap().returns.pop();
        },
        "3 returns for 4 environments",
    );
}
