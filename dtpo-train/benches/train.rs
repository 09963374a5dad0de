//! Time per training iteration, split into rollout, value fit, tree fit and evaluation.
//!
//! `cargo bench -p dtpo-train` runs `DTPO_BENCH_ITERS` iterations (default 200) of the paper's
//! DTPO-c configuration (Table 4) and of discretization runs (Table 3, K = 5 and, a quarter as
//! many, K = 64), single-threaded, and extrapolates to the full runs (2000 and 1500 iterations);
//! then RPO's environment steps per second (Table 5, a quarter as many iterations). The σ schedule is the full run's,
//! so the iterations measured are the ones at the start of a full run.
//!
//! For the build the README's faster figures come from (same results, this CPU only):
//! `RUSTFLAGS="-C target-cpu=native" cargo bench -p dtpo-train --target-dir target/native`.

use dtpo_train::algo::dtpo::Trainer;
use dtpo_train::config::{Algo, Preset, TrainConfig};
use std::time::Instant;

fn measure(name: &str, config: TrainConfig, full: usize, iters: usize) {
    let mut trainer = Trainer::new(config).expect("valid config");
    let clock = Instant::now();
    for _ in 0..iters {
        if trainer.step().is_none() {
            break;
        }
    }
    let total = clock.elapsed().as_secs_f64();
    let n = trainer.iteration().max(1) as f64;
    let t = trainer.times;
    let ms = |s: f64| s / n * 1e3;
    println!(
        "{name}: {:.1} ms/iteration (rollout {:.1}, value fit {:.1}, tree fit {:.1}, evaluation {:.1}); \
         full run of {full} iterations ≈ {:.0} s",
        ms(total),
        ms(t.rollout),
        ms(t.value),
        ms(t.tree),
        ms(t.eval),
        total / n * full as f64
    );
}

/// RPO (Table 5) environment steps per second, including its updates.
fn measure_rpo(iters: usize) {
    let mut cfg = dtpo_train::algo::baselines::BaselineConfig::rpo();
    cfg.total_timesteps = 1_000_000;
    let mut trainer = dtpo_train::algo::baselines::BaselineTrainer::new(cfg).expect("valid config");
    let clock = Instant::now();
    for _ in 0..iters {
        if trainer.step().is_none() {
            break;
        }
    }
    let secs = clock.elapsed().as_secs_f64();
    println!(
        "rpo (Table 5, 2048 steps/iteration, 10 epochs × 32 minibatches): {:.0} environment steps/s, {:.1} ms/iteration",
        trainer.timesteps() as f64 / secs,
        secs / trainer.iteration().max(1) as f64 * 1e3
    );
}

fn main() {
    let iters = std::env::var("DTPO_BENCH_ITERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200);
    measure(
        "dtpo-c paper (32 leaves, 10 000 steps)",
        TrainConfig::preset(Preset::Paper, Algo::DtpoC),
        2000,
        iters,
    );
    let mut disc = TrainConfig::preset(Preset::Paper, Algo::Dtpo);
    disc.num_discrete_actions = 5;
    measure("dtpo K=5 paper (16 leaves, 10 000 steps)", disc, 1500, iters);
    let mut k64 = TrainConfig::preset(Preset::Paper, Algo::Dtpo);
    k64.num_discrete_actions = 64;
    measure("dtpo K=64 paper (16 leaves, 10 000 steps)", k64, 1500, iters / 4);
    measure_rpo(iters / 4);
}
