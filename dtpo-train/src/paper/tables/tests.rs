//! Each table from a small synthetic sweep directory, written through `RunSummary` as the runs
//! write it, against the expected markdown line by line.

use super::*;
use crate::store::summary::Reach;

/// A finished run's summary.json at `dir/setting/seed<seed>/`.
#[allow(clippy::too_many_arguments)]
fn finished(
    dir: &Path,
    setting: &str,
    seed: u64,
    (env, algo): (&str, &str),
    mean_return: f64,
    unpolished: Option<f64>,
    reach: Option<(u64, f64)>,
    wall_seconds: f64,
    target_return: Option<f64>,
) {
    let run = dir.join(setting).join(format!("seed{seed}"));
    std::fs::create_dir_all(&run).unwrap();
    RunSummary {
        algo: algo.into(),
        seed,
        env: env.into(),
        episodes: 1000,
        mean_return,
        sem_return: 1.0,
        unpolished_mean_return: unpolished,
        returns: vec![mean_return; 3],
        iterations: 10,
        timesteps: 1_000_000,
        wall_seconds,
        target_return,
        first_reach_target: reach.map(|(timesteps, wall_seconds)| Reach {
            timesteps,
            wall_seconds,
            target_return,
        }),
        first_training_ma20_reach: None,
        leaves: Some(32),
        num_discrete_actions: None,
    }
    .write(&run)
    .unwrap();
}

/// A run killed before its summary.json: only its metrics.
fn unfinished(dir: &Path, setting: &str, seed: u64) {
    let run = dir.join(setting).join(format!("seed{seed}"));
    std::fs::create_dir_all(&run).unwrap();
    std::fs::write(run.join("metrics.csv"), "iteration\n1\n").unwrap();
}

#[test]
fn the_ablation_table_has_one_row_per_setting_in_the_studys_order() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let p = ("Pendulum-v1", "dtpo-c");
    finished(d, "eta-1", 1, p, -170.5, None, None, 99.4, Some(-200.0));
    finished(
        d,
        "best",
        1,
        p,
        -150.0,
        Some(-155.0),
        Some((400_000, 12.0)),
        100.0,
        Some(-200.0),
    );
    finished(d, "best", 2, p, -160.0, Some(-165.0), None, 120.0, Some(-200.0));
    unfinished(d, "best", 3);
    finished(d, "not-in-the-study", 1, p, 0.0, None, None, 1.0, None);
    assert_eq!(
        table(Table::Ablation, d).unwrap(),
        "| configuration | final return per seed | mean ± s.e. | before polishing (mean) | first eval ≥ −200 (steps / s) | wall s per run |\n\
         |---|---|---:|---:|---|---:|\n\
         | best: `--preset best` (all on) | -150.0, -160.0 | -155.0 ± 5.0 | -160.0 | 0.40 M / 12.0, never | 110 |\n\
         | eta-1: `--learning-rate 1` | -170.5 | -170.5 ± 0.0 | -170.5 | never | 99 |\n"
    );
}

#[test]
fn the_classic_control_table_has_one_row_per_plant_and_algorithm() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cart = ("CartPole-v1", "dtpo");
    finished(
        d,
        "Pendulum-v1",
        1,
        ("Pendulum-v1", "dtpo-c"),
        -150.3,
        None,
        None,
        10.4,
        Some(-200.0),
    );
    finished(
        d,
        "CartPole-v1",
        1,
        cart,
        500.0,
        None,
        Some((100_000, 10.0)),
        50.0,
        Some(475.0),
    );
    finished(
        d,
        "CartPole-v1",
        2,
        cart,
        480.0,
        None,
        Some((300_000, 30.0)),
        70.0,
        Some(475.0),
    );
    finished(d, "CartPole-v1", 3, cart, 490.0, None, None, 60.0, Some(475.0));
    finished(
        d,
        "CartPole-v1-ppo",
        1,
        ("CartPole-v1", "ppo"),
        400.0,
        None,
        None,
        33.3,
        Some(475.0),
    );
    unfinished(d, "CartPole-v1-ppo", 2);
    assert_eq!(
        table(Table::ClassicControl, d).unwrap(),
        "| plant | algorithm | median return (runs) | per seed | target | first reach, median (steps / s) | s per run, max |\n\
         |---|---|---|---|---|---|---|\n\
         | CartPole-v1 | dtpo | 490.0 (3) | 500.0, 480.0, 490.0 | 475.0 | 0.20 M / 20.0 s (2 of 3) | 70 |\n\
         | CartPole-v1 | ppo | 400.0 (1) | 400.0 | 475.0 | never | 33 |\n\
         | Pendulum-v1 | dtpo-c | -150.3 (1) | -150.3 | -200.0 | never | 10 |\n"
    );
}

#[test]
fn the_bridge_table_has_one_row_per_run_found_at_any_depth() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    finished(
        d,
        "LunarLander-v3/ppo",
        1,
        ("gym:LunarLander-v3", "ppo"),
        120.3,
        None,
        None,
        3600.0,
        Some(200.0),
    );
    finished(
        d,
        "CartPole-v1/bridge",
        2,
        ("gym:CartPole-v1", "dtpo"),
        500.0,
        None,
        None,
        12.34,
        Some(475.0),
    );
    unfinished(d, "CartPole-v1/native", 1);
    assert_eq!(
        table(Table::Bridge, d).unwrap(),
        "| run | plant | algorithm | seed | final return (episodes) | wall s |\n|---|---|---|---:|---:|---:|\n\
         | CartPole-v1/bridge | gym:CartPole-v1 | dtpo | 2 | 500.0 (1000) | 12.3 |\n\
         | LunarLander-v3/ppo | gym:LunarLander-v3 | ppo | 1 | 120.3 (1000) | 3600.0 |\n"
    );
    assert!(table(Table::Bridge, &d.join("missing")).is_err());
}
