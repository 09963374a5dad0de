//! Pins what the neural baselines do on Pendulum-v1, recorded before they were made
//! plant-generic: the first iterations' `metrics.csv` rows (wall time zeroed) of CleanRL's RPO and
//! PPO (Table 5 settings, seed 1), and the files of a short run written through `baseline_run`
//! (metrics, training episodes and the final evaluation). Any change that moves one bit of a
//! network, a normalizer, a loss or an evaluation fails here.
//!
//! Re-record only for a deliberate change of results:
//! `INSTA_UPDATE=always cargo test -p dtpo-train --test pendulum_pin_rpo`.

use dtpo_train::algo::baselines::{BaselineConfig, BaselineTrainer};
use dtpo_train::rng::Stream;
use dtpo_train::sim::rollout::start_states;
use dtpo_train::store::baseline_run;

/// Iterations of each Table 5 run: enough for the learning rate, the Adam moments, the
/// normalizers and the reward accumulator to have moved away from their initial values.
const ITERATIONS: usize = 3;

/// The `metrics.csv` header and rows `baseline_run` writes, for the first [`ITERATIONS`] of `config`,
/// each with the in-training evaluation on the run's 50 selection start states.
fn rows(config: BaselineConfig) -> String {
    let mut trainer = BaselineTrainer::new(config).unwrap();
    let seed = trainer.config().seed;
    let gamma = trainer.config().gamma;
    let starts = start_states(trainer.plant(), seed, Stream::Selection, baseline_run::EVAL_EPISODES);
    let mut out = format!("{}\n", baseline_run::HEADER);
    for _ in 0..ITERATIONS {
        let mut m = trainer.step().unwrap();
        m.wall_seconds = 0.0;
        let eval = trainer.evaluate(&starts, gamma);
        out.push_str(&baseline_run::csv_row(&m, &eval));
        out.push('\n');
    }
    out
}

#[test]
fn table_5_rpo_seed_1() {
    insta::assert_snapshot!("rpo_seed1", rows(BaselineConfig::rpo()));
}

#[test]
fn table_5_ppo_seed_1() {
    insta::assert_snapshot!("ppo_seed1", rows(BaselineConfig::ppo()));
}

/// `metrics.csv` with the wall-time column zeroed.
fn without_wall_time(csv: &str) -> String {
    csv.lines()
        .enumerate()
        .map(|(i, l)| {
            let mut v: Vec<&str> = l.split(',').collect();
            if i > 0 && v.len() > 2 {
                v[2] = "0.000";
            }
            v.join(",") + "\n"
        })
        .collect()
}

/// A whole (short) run through `baseline_run`, as `dtpo-train train --algo rpo` does it: the files it
/// writes are what sweeps and reports read.
#[test]
fn short_rpo_run_files() {
    let dir = tempfile::tempdir().unwrap();
    let config = BaselineConfig {
        total_timesteps: 2 * 2048,
        ..BaselineConfig::rpo()
    };
    let trainer = baseline_run::start(config, dir.path()).unwrap();
    let summary = baseline_run::run_to_end(trainer, dir.path(), 20, &mut |_, _| {}).unwrap();
    let metrics = std::fs::read_to_string(dir.path().join("metrics.csv")).unwrap();
    let episodes = std::fs::read_to_string(dir.path().join("episodes.csv")).unwrap();
    // Printed as serde_json prints them in summary.json.
    let json = |x: f64| serde_json::Value::from(x).to_string();
    let returns: Vec<String> = summary.returns.iter().map(|&r| json(r)).collect();
    insta::assert_snapshot!(
        "rpo_short_run",
        format!(
            "{}--- episodes.csv\n{episodes}--- final evaluation\nmean {} sem {}\n{}\n",
            without_wall_time(&metrics),
            json(summary.mean_return),
            json(summary.sem_return),
            returns.join("\n")
        )
    );
}
