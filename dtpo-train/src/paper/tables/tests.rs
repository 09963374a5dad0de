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

/// A size-study run's summary.json at `dir/plant/leaves<budget>/seed<seed>/`, its tree having
/// `leaves` leaves.
fn sized(dir: &Path, plant: &str, budget: usize, seed: u64, mean_return: f64, wall_seconds: f64, leaves: usize) {
    let run = dir
        .join(plant)
        .join(format!("leaves{budget}"))
        .join(format!("seed{seed}"));
    std::fs::create_dir_all(&run).unwrap();
    RunSummary {
        algo: "dtpo".into(),
        seed,
        env: plant.into(),
        episodes: 1000,
        mean_return,
        sem_return: 1.0,
        unpolished_mean_return: None,
        returns: vec![mean_return; 3],
        iterations: 10,
        timesteps: 100_000,
        wall_seconds,
        target_return: None,
        first_reach_target: None,
        first_training_ma20_reach: None,
        leaves: Some(leaves),
        num_discrete_actions: Some(2),
    }
    .write(&run)
    .unwrap();
}

/// Two plants, three seeds, budgets 2, 4 and 8 (Acrobot-v1's leaves8/seed2 killed before its
/// summary, leaves4/seed3's summary unreadable), and a figures folder as the script writes it.
fn size_study(d: &Path) {
    let cart = [
        (2, [(1, 420.0, 10.0, 2), (2, 380.5, 14.0, 2), (3, 401.0, 12.0, 2)]),
        (4, [(1, 500.0, 20.0, 4), (2, 499.0, 22.0, 3), (3, 500.0, 30.0, 4)]),
        (8, [(1, 500.0, 31.0, 7), (2, 500.0, 35.0, 8), (3, 480.0, 33.0, 8)]),
    ];
    for (budget, runs) in cart {
        for (seed, ret, secs, leaves) in runs {
            sized(d, "CartPole-v1", budget, seed, ret, secs, leaves);
        }
    }
    let acro = [
        (2, [(1, -120.0, 5.0), (2, -100.0, 7.0), (3, -300.0, 6.0)]),
        (4, [(1, -90.0, 8.0), (2, -85.0, 9.0), (3, -1.0, 1.0)]),
        (8, [(1, -80.0, 11.0), (2, 0.0, 1.0), (3, -78.0, 13.0)]),
    ];
    for (budget, runs) in acro {
        for (seed, ret, secs) in runs {
            sized(d, "Acrobot-v1", budget, seed, ret, secs, budget);
        }
    }
    std::fs::remove_file(d.join("Acrobot-v1/leaves8/seed2/summary.json")).unwrap();
    unfinished(d, "Acrobot-v1/leaves8", 2);
    std::fs::write(d.join("Acrobot-v1/leaves4/seed3/summary.json"), "{").unwrap();
    std::fs::create_dir_all(d.join("figures")).unwrap();
    std::fs::write(d.join("figures/sizes-Acrobot-v1.png"), "old").unwrap();
}

#[test]
fn the_sizes_table_has_one_table_per_plant_and_one_row_per_budget() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    size_study(d);
    assert_eq!(
        table(Table::Sizes, d).unwrap(),
        "### Acrobot-v1\n\n\
         | leaves | median return (seeds) | per seed | worst seed | median s per run | measured leaves |\n\
         |---:|---:|---|---:|---:|---|\n\
         | 2 | -120.0 (3) | 1: -120.0, 2: -100.0, 3: -300.0 | -300.0 (seed 3) | 6.0 | 2 |\n\
         | 4 | -87.5 (2) | 1: -90.0, 2: -85.0 | -90.0 (seed 1) | 8.5 | 4 |\n\
         | 8 | -79.0 (2) | 1: -80.0, 3: -78.0 | -80.0 (seed 1) | 12.0 | 8 |\n\
         \n\
         2 run(s) without a readable summary.json left out: leaves4/seed3, leaves8/seed2.\n\
         \n\
         ### CartPole-v1\n\n\
         | leaves | median return (seeds) | per seed | worst seed | median s per run | measured leaves |\n\
         |---:|---:|---|---:|---:|---|\n\
         | 2 | 401.0 (3) | 1: 420.0, 2: 380.5, 3: 401.0 | 380.5 (seed 2) | 12.0 | 2 |\n\
         | 4 | 500.0 (3) | 1: 500.0, 2: 499.0, 3: 500.0 | 499.0 (seed 2) | 22.0 | 3 / 4 |\n\
         | 8 | 500.0 (3) | 1: 500.0, 2: 500.0, 3: 480.0 | 480.0 (seed 3) | 33.0 | 7 / 8 |\n"
    );
    assert!(table(Table::Sizes, &d.join("figures")).is_err());
    assert!(table(Table::Sizes, &d.join("missing")).is_err());
}

#[test]
fn the_size_figures_are_one_png_and_svg_per_plant() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    size_study(d);
    let out = d.join("figures");
    let pngs = figures(Table::Sizes, d, &out).unwrap();
    assert_eq!(
        pngs,
        vec![out.join("sizes-Acrobot-v1.png"), out.join("sizes-CartPole-v1.png")]
    );
    for png in &pngs {
        let bytes = std::fs::read(png).unwrap();
        assert!(bytes.len() > 1000, "{}: {} bytes", png.display(), bytes.len());
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", png.display());
        let svg = std::fs::read_to_string(png.with_extension("svg")).unwrap();
        assert!(svg.contains("<svg") && svg.contains("</svg>"), "{}", png.display());
    }
    // CartPole-v1 has a target in issue 19's table, drawn and named in the legend.
    let svg = std::fs::read_to_string(out.join("sizes-CartPole-v1.svg")).unwrap();
    assert!(svg.contains("target (issue 19): 499.5"), "{svg}");
    let svg = std::fs::read_to_string(out.join("sizes-Acrobot-v1.svg")).unwrap();
    assert!(svg.contains("target (issue 19): -76"), "{svg}");
    assert!(figures(Table::Bridge, d, &out).is_err());
}
