//! Pins what the trainer does on Pendulum-v1: the first iterations' metrics.csv rows (wall time
//! zeroed) of the paper and best presets for seeds 1–3, discrete DTPO (Table 3, K = 5) and a
//! fixed-point run, as snapshots recorded before the trainer was made plant-generic. Any change
//! that moves one bit of a surrogate, a loss, a σ or an evaluation fails here.
//!
//! The runs are the real presets stepped a few iterations (the σ schedule and everything else
//! as in a full run, which these rows are a prefix of). Re-record only for a deliberate change of
//! results: `INSTA_UPDATE=always cargo test -p dtpo-train --test pendulum_pin`.

use dtpo_train::algo::dtpo::Trainer;
use dtpo_train::config::{Algo, ObsEncodingConfig, Preset, TrainConfig};
use dtpo_train::store::run::{HEADER, csv_row};

/// Iterations per run: two selection evaluations (every 10) for the presets here.
const ITERATIONS: usize = 21;

fn rows(config: TrainConfig) -> String {
    let mut trainer = Trainer::new(config).unwrap();
    let mut out = format!("{HEADER}\n");
    for _ in 0..ITERATIONS {
        let Some(mut m) = trainer.step() else { break };
        m.wall_seconds = 0.0;
        out.push_str(&csv_row(&m));
        out.push('\n');
    }
    out
}

fn preset(preset: Preset, algo: Algo, seed: u64) -> TrainConfig {
    let mut c = TrainConfig::preset(preset, algo);
    c.seed = seed;
    c
}

#[test]
fn paper_dtpo_c_seeds_1_to_3() {
    for seed in 1..=3 {
        insta::assert_snapshot!(
            format!("paper_dtpo_c_seed{seed}"),
            rows(preset(Preset::Paper, Algo::DtpoC, seed))
        );
    }
}

#[test]
fn best_dtpo_c_seeds_1_to_3() {
    for seed in 1..=3 {
        insta::assert_snapshot!(
            format!("best_dtpo_c_seed{seed}"),
            rows(preset(Preset::Best, Algo::DtpoC, seed))
        );
    }
}

#[test]
fn paper_discrete_k5_seed_1() {
    let mut c = preset(Preset::Paper, Algo::Dtpo, 1);
    c.num_discrete_actions = 5;
    insta::assert_snapshot!("paper_discrete_k5_seed1", rows(c));
}

#[test]
fn best_fixed_point_seed_3() {
    let mut c = preset(Preset::Best, Algo::DtpoC, 3);
    c.obs_encoding = ObsEncodingConfig::Fixed(16);
    insta::assert_snapshot!("best_fixed16_seed3", rows(c));
}
