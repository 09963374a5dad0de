//! Unit tests of the RPO/PPO baselines (the long acceptance runs are in `experiment`).

use dtpo_core::env::{Env, Pendulum};
use rand_core::SeedableRng;

use super::agent::{Agent, Head};
use super::loss::{
    LossCoefs, LossScratch, Minibatch, draw_noise, log_density, log_density_grad, log_prob, loss_and_grad,
};
use super::wrappers::{RMS_INITIAL_COUNT, RewardNormalizer, RunningMeanStd, WrappedEnv, clip_action};
use super::*;
use crate::learn::mlp::init::uniform_f64;
use crate::rng::TrainRng;
use crate::sim::plant::{EnvPlant, Plant};
use dtpo_core::env::ActionSpace;

/// Pendulum's observation width.
const OBS_DIM: usize = 3;
/// Pendulum's action width.
const ACT_DIM: usize = 1;

fn rng(seed: u64) -> TrainRng {
    TrainRng::seed_from_u64(seed)
}

fn uniform(r: &mut TrainRng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * uniform_f64(r)
}

/// A few-second configuration: 256-step batches, 4 minibatches, 2 epochs, 4 iterations.
fn small(variant: Variant) -> BaselineConfig {
    let base = match variant {
        Variant::Rpo => BaselineConfig::rpo(),
        Variant::Ppo => BaselineConfig::ppo(),
    };
    BaselineConfig {
        total_timesteps: 4 * 256,
        num_steps: 256,
        num_minibatches: 4,
        update_epochs: 2,
        seed: 7,
        ..base
    }
}

/// The checkpoint as bytes, with the wall time (the one field allowed to differ) zeroed.
fn state_bytes(t: &BaselineTrainer) -> Vec<u8> {
    let mut cp = t.checkpoint();
    cp.wall_seconds = 0.0;
    postcard::to_stdvec(&cp).unwrap()
}

fn without_wall(mut m: BaselineIterationMetrics) -> BaselineIterationMetrics {
    m.wall_seconds = 0.0;
    m
}

// ------------------------------------------------------------------ configuration

#[test]
fn table_5_defaults() {
    let rpo = BaselineConfig::rpo();
    rpo.validate().unwrap();
    assert_eq!(
        (rpo.batch_size(), rpo.minibatch_size(), rpo.num_iterations()),
        (2048, 64, 3906)
    );
    assert_eq!((rpo.rpo_alpha, rpo.noise_alpha()), (0.5, Some(0.5)));
    assert_eq!(
        (rpo.learning_rate, rpo.clip_coef, rpo.vf_coef, rpo.max_grad_norm),
        (3e-4, 0.2, 0.5, 0.5)
    );
    let ppo = BaselineConfig::ppo();
    ppo.validate().unwrap();
    assert_eq!(
        (ppo.total_timesteps, ppo.num_iterations(), ppo.noise_alpha()),
        (1_000_000, 488, None)
    );
    let json = serde_json::to_string(&rpo).unwrap();
    assert_eq!(serde_json::from_str::<BaselineConfig>(&json).unwrap(), rpo);
}

#[test]
fn bad_configurations_are_errors() {
    let bad = [
        BaselineConfig {
            num_minibatches: 0,
            ..BaselineConfig::rpo()
        },
        BaselineConfig {
            num_minibatches: 3,
            ..BaselineConfig::rpo()
        },
        BaselineConfig {
            num_minibatches: 2048,
            ..BaselineConfig::rpo()
        },
        BaselineConfig {
            total_timesteps: 100,
            ..BaselineConfig::rpo()
        },
        BaselineConfig {
            num_envs: 2,
            ..BaselineConfig::rpo()
        },
        BaselineConfig {
            env_id: "HalfCheetah-v4".into(),
            ..BaselineConfig::rpo()
        },
        BaselineConfig {
            num_envs: 0,
            ..BaselineConfig::rpo()
        },
        BaselineConfig {
            learning_rate: f64::NAN,
            ..BaselineConfig::rpo()
        },
        BaselineConfig {
            max_grad_norm: 0.0,
            ..BaselineConfig::rpo()
        },
        BaselineConfig {
            target_kl: Some(-1.0),
            ..BaselineConfig::rpo()
        },
        BaselineConfig {
            rpo_alpha: 0.5,
            ..BaselineConfig::ppo()
        },
        BaselineConfig {
            gamma: 1.5,
            ..BaselineConfig::rpo()
        },
    ];
    for c in bad {
        assert!(BaselineTrainer::new(c.clone()).is_err(), "{c:?}");
    }
}

#[test]
fn learning_rate_is_annealed_from_the_first_iteration() {
    let c = BaselineConfig {
        total_timesteps: 4 * 2048,
        ..BaselineConfig::rpo()
    };
    let lrs: Vec<f64> = (1..=4).map(|k| c.learning_rate_at(k)).collect();
    assert_eq!(lrs, [3e-4, 0.75 * 3e-4, 0.5 * 3e-4, 0.25 * 3e-4]);
    let flat = BaselineConfig { anneal_lr: false, ..c };
    assert!((1..=4).all(|k| flat.learning_rate_at(k) == 3e-4));

    let mut t = BaselineTrainer::new(small(Variant::Rpo)).unwrap();
    let used: Vec<f64> = std::iter::from_fn(|| t.step()).map(|m| m.learning_rate).collect();
    let lr0 = t.config().learning_rate;
    assert_eq!(used, [lr0, 0.75 * lr0, 0.5 * lr0, 0.25 * lr0]);
    assert!(t.finished() && t.step().is_none());
}

// ------------------------------------------------------------------ wrappers

#[test]
fn running_mean_std_matches_a_two_pass_computation() {
    let mut r = rng(1);
    let n = 500;
    let xs: Vec<[f64; OBS_DIM]> = (0..n)
        .map(|_| {
            [
                uniform(&mut r, -1.0, 1.0),
                uniform(&mut r, 0.0, 3.0),
                uniform(&mut r, -8.0, 8.0),
            ]
        })
        .collect();
    let mut rms = RunningMeanStd::new(OBS_DIM);
    for x in &xs {
        rms.update_one(x);
    }
    // The prior (mean 0, variance 1, count ε) pooled with the data's two-pass moments.
    let eps = RMS_INITIAL_COUNT;
    let nf = n as f64;
    for d in 0..OBS_DIM {
        let mean = xs.iter().map(|x| x[d]).sum::<f64>() / nf;
        let var = xs.iter().map(|x| (x[d] - mean).powi(2)).sum::<f64>() / nf;
        let tot = nf + eps;
        let pooled_mean = nf * mean / tot;
        let pooled_var = (eps + nf * var + mean * mean * eps * nf / tot) / tot;
        assert!((rms.mean[d] - pooled_mean).abs() < 1e-12, "mean {d}");
        assert!((rms.var[d] - pooled_var).abs() < 1e-10 * pooled_var, "var {d}");
    }
    assert!((rms.count - (nf + eps)).abs() < 1e-9);

    // One batch update gives the same statistics (Chan's formula is exact up to rounding).
    let mut batch = RunningMeanStd::new(OBS_DIM);
    batch.update(&xs.iter().flatten().copied().collect::<Vec<_>>());
    for d in 0..OBS_DIM {
        assert!((batch.mean[d] - rms.mean[d]).abs() < 1e-12);
        assert!((batch.var[d] - rms.var[d]).abs() < 1e-10 * rms.var[d]);
    }

    // update_one is update_from_moments with a one-sample batch, bit for bit.
    let mut a = RunningMeanStd::new(OBS_DIM);
    let mut b = RunningMeanStd::new(OBS_DIM);
    for x in &xs[..50] {
        a.update_one(x);
        b.update_from_moments(x, &[0.0; OBS_DIM], 1.0);
    }
    assert_eq!(a, b);
}

#[test]
fn clip_action_is_pendulums_action_box() {
    let ActionSpace::Box { low, high } = EnvPlant::new(Pendulum::default()).action_space() else {
        panic!("Pendulum has a box")
    };
    assert_eq!((low.as_slice(), high.as_slice()), (&[-2.0f32][..], &[2.0f32][..]));
    let clipped = [-7.0, -1.5, 0.25, 3.0].map(|a| {
        let mut out = [0.0f32];
        clip_action(&[a], &low, &high, &mut out);
        out[0]
    });
    assert_eq!(clipped, [-2.0, -1.5, 0.25, 2.0]);
    let mut out = [0.0f32];
    clip_action(&[f32::NAN], &low, &high, &mut out);
    assert!(out[0].is_nan());
}

#[test]
fn reward_normalizer_accumulates_discounted_returns_cut_only_by_termination() {
    let gamma = 0.9;
    let steps = [(-1.0, false), (-2.0, false), (-0.5, true), (-3.0, false), (-1.5, false)];
    let mut norm = RewardNormalizer::default();
    let mut ret = 0.0;
    let mut rets = Vec::new();
    for (r, terminated) in steps {
        let out = norm.normalize(r, terminated, gamma);
        ret = ret * gamma * if terminated { 0.0 } else { 1.0 } + r;
        rets.push(ret);
        assert_eq!(norm.ret, ret);
        // No mean subtraction: the reward is only scaled (and clipped: the first rewards, seen
        // with a near-zero variance, hit the clip).
        let scale = (norm.rms.var[0] + 1e-8).sqrt();
        assert_eq!(out, (r / scale).clamp(-10.0, 10.0));
    }
    // The statistics are those of the accumulator's values.
    let mut rms = RunningMeanStd::new(1);
    for r in &rets {
        rms.update_one(&[*r]);
    }
    assert_eq!(norm.rms, rms);
    // Large rewards are clipped to ±10 after scaling.
    let mut fresh = RewardNormalizer::default();
    assert_eq!(fresh.normalize(-1e6, false, gamma), -10.0);
}

#[test]
fn wrapped_pendulum_normalizes_autoresets_and_never_resets_the_return_accumulator() {
    let gamma = 0.99;
    let mut wrapped = WrappedEnv::new(EnvPlant::boxed(Pendulum::default()), gamma);
    let mut raw = Pendulum::default();
    let (mut r1, mut r2) = (rng(3), rng(3));
    let mut obs = [0.0f32; OBS_DIM];
    wrapped.reset(&mut r1, &mut obs);
    let mut raw_obs = raw.reset(&mut r2);
    let mut obs_rms = RunningMeanStd::new(OBS_DIM);
    obs_rms.update_one(&raw_obs.map(f64::from));
    let (mut ret, mut episode_return, mut ended) = (0.0, 0.0, Vec::new());
    for i in 0..450 {
        // A torque outside the bounds exercises ClipAction.
        let action = if i % 3 == 0 { 5.0 } else { -0.7 };
        let s = wrapped.step(&[action], &mut r1, &mut obs);
        let raw_step = raw.step(&[action.clamp(-2.0, 2.0)]);
        episode_return += raw_step.reward;
        ret = ret * gamma + raw_step.reward; // Pendulum never terminates
        obs_rms.update_one(&raw_step.obs.map(f64::from));
        raw_obs = raw_step.obs;
        assert_eq!(s.done(), raw_step.done());
        if raw_step.done() {
            ended.push(episode_return);
            assert_eq!(s.episode, Some((episode_return, 200)));
            episode_return = 0.0;
            raw_obs = raw.reset(&mut r2);
            obs_rms.update_one(&raw_obs.map(f64::from));
        } else {
            assert_eq!(s.episode, None);
        }
        assert_eq!(wrapped.reward_normalizer().unwrap().ret, ret, "step {i}");
        let norm = wrapped.obs_normalizer().unwrap();
        assert_eq!(norm.rms, obs_rms, "step {i}");
        // The returned observation is the current raw one (the reset one after a done),
        // normalized with the statistics that include it.
        let mut expected = [0.0f32; OBS_DIM];
        norm.apply(&raw_obs, &mut expected);
        assert_eq!(obs, expected);
        assert!(obs.iter().all(|x| x.abs() <= 10.0) && s.reward.abs() <= 10.0);
    }
    assert_eq!(ended.len(), 2);
    // 450 step observations and 3 reset observations.
    let count = wrapped.obs_normalizer().unwrap().rms.count;
    assert!((count - (453.0 + RMS_INITIAL_COUNT)).abs() < 1e-9);
}

// ------------------------------------------------------------------ Gaussian and loss

#[test]
fn gaussian_log_prob_gradient_matches_finite_differences() {
    let h = 1e-6;
    for &(a, m, s) in &[(0.3, -0.2, 0.0), (1.7, 0.4, -0.9), (-2.5, 1.0, 0.6), (0.0, 0.0, -3.0)] {
        let (dm, ds) = log_density_grad(a, m, s);
        let fd_m = (log_density(a, m + h, s) - log_density(a, m - h, s)) / (2.0 * h);
        let fd_s = (log_density(a, m, s + h) - log_density(a, m, s - h)) / (2.0 * h);
        assert!(
            (dm - fd_m).abs() < 1e-6 * (1.0 + dm.abs()),
            "dμ at {a} {m} {s}: {dm} vs {fd_m}"
        );
        assert!(
            (ds - fd_s).abs() < 1e-6 * (1.0 + ds.abs()),
            "dlogσ at {a} {m} {s}: {ds} vs {fd_s}"
        );
    }
    // And the density itself is torch's Normal.log_prob.
    let lp = log_density(0.5, 0.0, 0.0);
    assert!((lp - (-0.125 - 0.5 * (2.0 * core::f64::consts::PI).ln())).abs() < 1e-15);
}

/// A random minibatch for `agent` whose ratios and value deltas stay away from the clip kinks.
fn kink_free_minibatch(agent: &Agent, b: usize, seed: u64) -> Minibatch {
    let mut r = rng(seed);
    let mut mb = Minibatch::default();
    for _ in 0..b * OBS_DIM {
        mb.obs.push(uniform(&mut r, -2.0, 2.0) as f32);
    }
    let mut mean = vec![0.0f32; b * ACT_DIM];
    let mut value = vec![0.0f32; b];
    agent.actor().predict(&mb.obs, &mut mean);
    agent.critic().predict(&mb.obs, &mut value);
    mb.noise.resize(b * ACT_DIM, 0.0);
    draw_noise(Some(0.5), &mut r, &mut mb.noise);
    let away = |r: &mut TrainRng, lo: f64, hi: f64, kinks: &[f64]| loop {
        let x = uniform(r, lo, hi);
        if kinks.iter().all(|k| (x - k).abs() > 0.03) {
            return x;
        }
    };
    let (up, down) = (1.2f64.ln(), 0.8f64.ln());
    for i in 0..b {
        let a = [uniform(&mut r, -2.5, 2.5) as f32];
        let perturbed = [mean[i] + mb.noise[i]];
        let logp = log_prob(&a, &perturbed, agent.logstd());
        mb.actions.push(a[0]);
        // logratio = −offset: some samples clipped on either side, none near the kink.
        mb.old_logp.push(logp + away(&mut r, -0.4, 0.4, &[up, down]));
        mb.advantages.push(uniform(&mut r, -2.0, 2.0) as f32);
        mb.values.push(value[i] + away(&mut r, -0.4, 0.4, &[-0.2, 0.2]) as f32);
        mb.returns.push(value[i] + uniform(&mut r, -1.0, 1.0) as f32);
    }
    mb
}

#[test]
fn minibatch_loss_gradient_matches_finite_differences() {
    let mut agent = Agent::new(OBS_DIM, Head::Gaussian { dim: ACT_DIM }, &mut rng(11));
    agent.logstd_mut()[0] = -0.3;
    let coefs = LossCoefs {
        clip_coef: 0.2,
        clip_vloss: true,
        ent_coef: 0.01,
        vf_coef: 0.5,
        norm_adv: true,
    };
    let mb = kink_free_minibatch(&agent, 64, 5);
    let mut s = LossScratch::default();
    let base = loss_and_grad(&mut agent, &mb, &coefs, &mut s);
    assert!(base.clipfrac > 0.0 && base.clipfrac < 1.0, "{base:?}");
    let analytic_logstd = f64::from(agent.logstd_grad()[0]);
    let (critic_grads, actor_grads) = (agent.critic().grads().to_vec(), agent.actor().grads().to_vec());

    let mut loss_at = |edit: &dyn Fn(&mut Agent, f32)| {
        let mut plus = agent.clone();
        edit(&mut plus, 1e-3);
        let mut minus = agent.clone();
        edit(&mut minus, -1e-3);
        let lp = loss_and_grad(&mut plus, &mb, &coefs, &mut s).loss;
        let lm = loss_and_grad(&mut minus, &mb, &coefs, &mut s).loss;
        (lp - lm) / 2e-3
    };
    let close = |fd: f64, an: f64, what: &str| {
        assert!(
            (fd - an).abs() <= 2e-5 + 1e-3 * an.abs(),
            "{what}: finite difference {fd} vs analytic {an}"
        );
    };
    close(loss_at(&|a, h| a.logstd_mut()[0] += h), analytic_logstd, "logstd");
    let n_actor = actor_grads.len();
    // The actor's output bias (∂loss/∂μ summed) and a first-layer weight.
    for idx in [n_actor - 1, 5] {
        let fd = loss_at(&|a, h| a.params_mut().1.params_mut()[idx] += h);
        close(fd, f64::from(actor_grads[idx]), &format!("actor[{idx}]"));
    }
    let n_critic = critic_grads.len();
    for idx in [n_critic - 1, 7] {
        let fd = loss_at(&|a, h| a.params_mut().0.params_mut()[idx] += h);
        close(fd, f64::from(critic_grads[idx]), &format!("critic[{idx}]"));
    }
}

#[test]
fn rpo_noise_is_absent_in_ppo() {
    // PPO draws nothing and perturbs nothing.
    let mut r = rng(2);
    let mut z = vec![1.0f32; 8];
    draw_noise(BaselineConfig::ppo().noise_alpha(), &mut r, &mut z);
    assert!(z.iter().all(|&x| x == 0.0));
    let mut untouched = rng(2);
    assert_eq!(
        rand_core::Rng::next_u64(&mut r),
        rand_core::Rng::next_u64(&mut untouched)
    );
    // RPO draws U(−α, α).
    let mut z = vec![0.0f32; 1000];
    draw_noise(BaselineConfig::rpo().noise_alpha(), &mut r, &mut z);
    assert!(z.iter().all(|x| x.abs() <= 0.5) && z.iter().any(|x| x.abs() > 0.4));

    // One epoch of one full-batch minibatch: its statistics are computed before any step, so
    // PPO's ratio is 1 up to rounding and RPO's perturbed mean moves it.
    let first_kl = |variant| {
        let c = BaselineConfig {
            num_minibatches: 1,
            update_epochs: 1,
            total_timesteps: 256,
            ..small(variant)
        };
        BaselineTrainer::new(c).unwrap().step().unwrap().approx_kl
    };
    let (ppo, rpo) = (first_kl(Variant::Ppo), first_kl(Variant::Rpo));
    assert!(ppo.abs() < 1e-9, "PPO approx_kl {ppo}");
    assert!(rpo > 1e-3, "RPO approx_kl {rpo}");
}

// ------------------------------------------------------------------ trainer

#[test]
fn same_seed_gives_identical_parameters() {
    let run = || {
        let mut t = BaselineTrainer::new(small(Variant::Rpo)).unwrap();
        let metrics: Vec<_> = (0..2).map(|_| without_wall(t.step().unwrap())).collect();
        (state_bytes(&t), metrics, t.agent().actor().params().to_vec())
    };
    let (a, ma, actor) = run();
    let (b, mb, _) = run();
    assert_eq!(a, b);
    assert_eq!(ma, mb);
    let initial = BaselineTrainer::new(small(Variant::Rpo)).unwrap();
    assert_ne!(initial.agent().actor().params(), &actor[..], "training changed nothing");
    // Another seed trains differently.
    let mut other = BaselineTrainer::new(BaselineConfig {
        seed: 8,
        ..small(Variant::Rpo)
    })
    .unwrap();
    other.step();
    other.step();
    assert_ne!(state_bytes(&other), a);
}

#[test]
fn resumed_run_equals_uninterrupted_run() {
    let mut whole = BaselineTrainer::new(small(Variant::Rpo)).unwrap();
    let expected: Vec<_> = (0..3).map(|_| without_wall(whole.step().unwrap())).collect();

    let mut first = BaselineTrainer::new(small(Variant::Rpo)).unwrap();
    let m1 = without_wall(first.step().unwrap());
    let bytes = postcard::to_stdvec(&first.checkpoint()).unwrap();
    drop(first);
    let cp: BaselineCheckpoint = postcard::from_bytes(&bytes).unwrap();
    let mut resumed = BaselineTrainer::from_checkpoint(cp).unwrap();
    assert_eq!(resumed.iteration(), 1);
    let rest: Vec<_> = (0..2).map(|_| without_wall(resumed.step().unwrap())).collect();

    assert_eq!([vec![m1], rest].concat(), expected);
    assert_eq!(state_bytes(&resumed), state_bytes(&whole));
}

#[test]
fn corrupt_checkpoints_are_errors() {
    let t = BaselineTrainer::new(small(Variant::Rpo)).unwrap();
    let mut cp = t.checkpoint();
    cp.actor.pop();
    assert!(BaselineTrainer::from_checkpoint(cp).is_err());
    let mut cp = t.checkpoint();
    cp.envs[0].normalizers.as_mut().unwrap().obs.rms.mean.pop();
    assert!(BaselineTrainer::from_checkpoint(cp).is_err());
    let mut cp = t.checkpoint();
    cp.timesteps = 5;
    assert!(BaselineTrainer::from_checkpoint(cp).is_err());
}

#[test]
fn iteration_metrics_report_training_episodes() {
    let mut t = BaselineTrainer::new(small(Variant::Ppo)).unwrap();
    let all: Vec<TrainingEpisode> = std::iter::from_fn(|| t.step()).flat_map(|m| m.episodes).collect();
    // 1024 steps of 200-step episodes.
    assert_eq!(
        all.iter().map(|e| e.global_step).collect::<Vec<_>>(),
        [200, 400, 600, 800, 1000]
    );
    assert!(
        all.iter()
            .all(|e| e.length == 200 && e.episodic_return < 0.0 && e.episodic_return > -3300.0)
    );
}

#[test]
fn evaluation_is_deterministic_and_leaves_the_statistics_alone() {
    let mut t = BaselineTrainer::new(small(Variant::Rpo)).unwrap();
    t.step();
    let before = t.obs_normalizer().unwrap().clone();
    let starts = crate::sim::rollout::final_start_states(t.plant(), 1, 5);
    let a = t.evaluate(&starts, 0.99);
    let b = t.evaluate(&starts, 0.99);
    assert_eq!(a, b);
    assert_eq!(t.obs_normalizer(), Some(&before));
    assert_eq!(a.returns.len(), 5);
    assert!(a.returns.iter().zip(&a.discounted).all(|(r, d)| *r <= 0.0 && *r <= *d));
    // The same episode run by hand.
    let mut env = Pendulum::default();
    let mut obs = env.reset_to(starts[2].decode().unwrap());
    let mut scratch = PolicyScratch::default();
    let mut ret = 0.0;
    for _ in 0..200 {
        let mut torque = [0.0f32];
        t.deterministic_action(&obs, &mut torque, &mut scratch);
        let s = env.step(&torque);
        ret += s.reward;
        obs = s.obs;
    }
    assert_eq!(ret, a.returns[2]);
}

#[test]
fn moving_average_threshold() {
    let eps: Vec<TrainingEpisode> = [-300.0, -250.0, -150.0, -100.0, -120.0]
        .iter()
        .enumerate()
        .map(|(i, r)| TrainingEpisode {
            global_step: 200 * (i as u64 + 1),
            episodic_return: *r,
            length: 200,
        })
        .collect();
    assert_eq!(first_moving_average_at_least(&eps, 2, -200.0), Some(600));
    assert_eq!(first_moving_average_at_least(&eps, 3, -200.0), Some(800));
    assert_eq!(first_moving_average_at_least(&eps, 6, -200.0), None);
    assert_eq!(first_moving_average_at_least(&eps, 1, -10.0), None);
}
