//! A synthetic sweep in a temporary directory exercises the whole report.

use super::data::{Kind, Metrics};
use super::stats::{BoxStats, mean_curve, quantile, sem};
use super::*;
use serde_json::json;

/// `run.rs`'s metrics.csv header (private there, so repeated; a test below checks that a real
/// run writes exactly this).
const TREE_HEADER: &str = "iteration,timesteps,wall_seconds,surrogate,surrogate_before,accepted,sigma,eval_return,eval_discounted,best_score,value_loss,explained_variance,train_return,grad_norm,leaves";
const RPO_HEADER: &str = "iteration,timesteps,wall_seconds,learning_rate,v_loss,eval_return,train_return";

/// A small deterministic generator (splitmix64).
struct Noise(u64);

impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform().max(1e-12), self.uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// A Pendulum-like learning curve: from about −1250 up to `end` around `mid` (0..1 of the run).
fn curve(progress: f64, end: f64, mid: f64) -> f64 {
    let s = 1.0 / (1.0 + (-(progress - mid) * 12.0).exp());
    -1250.0 + (end + 1250.0) * s
}

/// 1000 per-episode returns with exactly the given mean.
fn returns(mean: f64, spread: f64, noise: &mut Noise) -> Vec<f64> {
    let mut r: Vec<f64> = (0..1000).map(|_| mean + spread * noise.normal()).collect();
    let shift = mean - r.iter().sum::<f64>() / r.len() as f64;
    for x in &mut r {
        *x = (*x + shift).min(-0.01);
    }
    r
}

fn write_json(path: &Path, v: &serde_json::Value) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, serde_json::to_string_pretty(v).unwrap()).unwrap();
}

/// A balanced continuous tree of `depth` (2^depth leaves) in preorder, as tree.json nodes.
fn balanced_nodes(depth: u32) -> Vec<serde_json::Value> {
    fn walk(depth: u32, level: u32, samples: u64, out: &mut Vec<serde_json::Value>, leaf_no: &mut u32) {
        if level == depth {
            let mean = -2.0 + 4.0 * (*leaf_no as f64 + 0.5) / f64::from(1u32 << depth);
            *leaf_no += 1;
            out.push(json!({"mean": [mean as f32], "std": [0.1], "samples": samples}));
            return;
        }
        let me = out.len();
        out.push(json!(null));
        walk(depth, level + 1, samples / 2, out, leaf_no);
        let right = out.len();
        walk(depth, level + 1, samples - samples / 2, out, leaf_no);
        let threshold = [-0.052_662_406f32, 0.844_13, 3.487_797][level as usize % 3];
        out[me] =
            json!({"feature": level % 3, "threshold": threshold, "left": me + 1, "right": right, "samples": samples});
    }
    let mut out = Vec::new();
    walk(depth, 0, 10_000, &mut out, &mut 0);
    out
}

fn tree_json(nodes: Vec<serde_json::Value>, _discrete: Option<usize>) -> serde_json::Value {
    let action = json!({"kind": "continuous", "low": [-2.0], "high": [2.0]});
    json!({
        "format": "dtpo-tree", "version": 1, "env": "Pendulum-v1",
        "features": ["cos_theta", "sin_theta", "theta_dot"],
        "action": action, "obs_encoding": {"kind": "f32"}, "nodes": nodes,
        "training": {"algorithm": "dtpo-c"}
    })
}

struct TreeRun<'a> {
    algo: &'a str,
    k: Option<(usize, bool)>,
    seed: u64,
    iterations: usize,
    final_mean: f64,
    reach: Option<(u64, f64)>,
    finished: bool,
}

/// A tree run shaped like a real one: metrics.csv with run.rs's header, an evaluation every 10
/// iterations (and at the last), about 0.24 s per iteration.
fn tree_run(dir: &Path, setting: &str, r: &TreeRun<'_>) {
    let run = dir.join(setting).join(format!("seed{}", r.seed));
    let mut noise = Noise(r.seed * 7919 + setting.len() as u64);
    let batch = 10_000u64;
    let (k, zero) = r.k.unwrap_or((2, false));
    write_json(
        &run.join("config.json"),
        &json!({"env_id": "Pendulum-v1", "algo": r.algo, "num_discrete_actions": k, "add_zero_action": zero,
                "max_leaf_nodes": if r.algo == "dtpo" { 16 } else { 32 }, "simulation_steps": batch,
                "max_iterations": r.iterations, "eval_interval": 10, "eval_episodes": 50,
                "evaluation_rollouts": 1000, "seed": r.seed}),
    );
    let mut csv = format!("{TREE_HEADER}\n");
    let mut wall = 0.0;
    let rows = if r.finished { r.iterations } else { r.iterations / 3 };
    for it in 0..rows {
        wall += 0.24 * (1.0 + 0.2 * noise.uniform()) * if r.seed == 2 { 1.3 } else { 1.0 };
        let p = it as f64 / r.iterations as f64;
        let level = curve(p, r.final_mean.max(-1100.0) + 50.0, 0.55);
        let eval = (it % 10 == 0 || it + 1 == r.iterations).then(|| level + 60.0 * noise.normal());
        let train = level - 40.0 + 30.0 * noise.normal();
        let e = eval.map_or(String::new(), |v| v.to_string());
        let disc = eval.map_or(String::new(), |v| (v * 0.43).to_string());
        csv.push_str(&format!(
            "{it},{},{wall:.3},0.5,-0.0000001,1,1,{e},{disc},-500,50.5,0.9,{train},150.0,32\n",
            (it as u64 + 1) * batch
        ));
    }
    std::fs::write(run.join("metrics.csv"), csv).unwrap();
    let leaves = if r.algo == "dtpo" { 16 } else { 32 };
    let mut values: Vec<f64> = (0..k).map(|i| -2.0 + 4.0 * i as f64 / (k - 1) as f64).collect();
    if zero && k % 2 == 0 {
        values.push(0.0);
    }
    let n = values.len();
    let tree = if r.algo == "dtpo" {
        let probs = |a: usize| {
            (0..n)
                .map(|i| if i == a { 0.6 } else { 0.4 / (n - 1) as f64 })
                .collect::<Vec<_>>()
        };
        let nodes = vec![
            json!({"feature": 2, "threshold": 0.25, "left": 1, "right": 2, "samples": 100}),
            json!({"action": 0, "probs": probs(0), "samples": 40}),
            json!({"action": n - 1, "probs": probs(n - 1), "samples": 60}),
        ];
        let mut t = tree_json(nodes, None);
        t["action"] = json!({"kind": "discrete", "values": values.iter().map(|v| vec![*v]).collect::<Vec<_>>()});
        t
    } else {
        tree_json(balanced_nodes(5), None)
    };
    write_json(&run.join("tree.json"), &tree);
    if r.finished {
        let rets = returns(r.final_mean, 150.0, &mut noise);
        write_json(
            &run.join("summary.json"),
            &json!({"algo": r.algo, "seed": r.seed, "env": "Pendulum-v1", "episodes": 1000, "mean_return": r.final_mean,
                    "sem_return": 4.8, "returns": rets, "iterations": r.iterations,
                    "timesteps": r.iterations as u64 * batch, "wall_seconds": wall,
                    "first_reach_minus_200": r.reach.map(|(t, s)| json!({"timesteps": t, "wall_seconds": s})),
                    "leaves": leaves, "num_discrete_actions": (r.algo == "dtpo").then_some(n)}),
        );
    }
}

/// An RPO/PPO run: an evaluation every iteration of 2048 steps, training-episode returns mostly.
fn rpo_run(dir: &Path, setting: &str, seed: u64, final_mean: f64, reach: Option<(u64, f64)>) {
    let run = dir.join(setting).join(format!("seed{seed}"));
    let mut noise = Noise(seed * 31 + 5);
    let iterations = 488;
    write_json(
        &run.join("config.json"),
        &json!({"variant": setting, "env_id": "Pendulum-v1", "total_timesteps": 1_000_000, "num_steps": 2048, "seed": seed}),
    );
    let mut csv = format!("{RPO_HEADER}\n");
    let mut wall = 0.0;
    for it in 1..=iterations {
        wall += 0.037 * (1.0 + 0.1 * noise.uniform()) * (1.0 + 0.1 * seed as f64);
        let level = curve(it as f64 / iterations as f64, final_mean, 0.35);
        let eval = level + 40.0 * noise.normal();
        let train = if it % 7 == 3 {
            String::new()
        } else {
            (level - 80.0 + 40.0 * noise.normal()).to_string()
        };
        csv.push_str(&format!("{it},{},{wall:.3},0.0003,0.01,{eval},{train}\n", it * 2048));
    }
    std::fs::write(run.join("metrics.csv"), csv).unwrap();
    let rets = returns(final_mean, 90.0, &mut noise);
    write_json(
        &run.join("summary.json"),
        &json!({"algo": setting, "seed": seed, "env": "Pendulum-v1", "episodes": 1000, "mean_return": final_mean, "sem_return": 3.2,
                "returns": rets, "iterations": iterations, "timesteps": iterations * 2048, "wall_seconds": wall,
                "first_reach_minus_200": reach.map(|(t, s)| json!({"timesteps": t, "wall_seconds": s})),
                "first_training_ma20_reach_minus_200": reach.map(|(t, _)| t + 20_000),
                "leaves": null, "num_discrete_actions": null}),
    );
}

fn discrete(dir: &Path, k: usize, zero: bool, means: &[f64]) {
    let setting = if zero {
        format!("dtpo-k{k}-zero")
    } else {
        format!("dtpo-k{k}")
    };
    for (i, m) in means.iter().enumerate() {
        tree_run(
            dir,
            &setting,
            &TreeRun {
                algo: "dtpo",
                k: Some((k, zero)),
                seed: i as u64 + 1,
                iterations: 150,
                final_mean: *m,
                reach: None,
                finished: true,
            },
        );
    }
}

/// The whole synthetic sweep.
fn sweep(dir: &Path) {
    discrete(dir, 2, false, &[-684.0]);
    discrete(dir, 3, false, &[-100.0, -200.0, -300.0]);
    discrete(dir, 5, false, &[-700.0, -800.0, -760.0, -900.0]);
    discrete(dir, 4, true, &[-900.0, -1000.0]);
    discrete(dir, 12, true, &[-1000.0, -1010.0]);
    let c = [
        (1, -232.6, Some((12_400_000, 250.0))),
        (2, -240.0, Some((13_000_000, 270.0))),
        (3, -300.0, None),
    ];
    for (seed, m, reach) in c {
        tree_run(
            dir,
            "dtpo-c",
            &TreeRun {
                algo: "dtpo-c",
                k: None,
                seed,
                iterations: 2000,
                final_mean: m,
                reach,
                finished: true,
            },
        );
    }
    // killed part-way: no summary.json
    tree_run(
        dir,
        "dtpo-c",
        &TreeRun {
            algo: "dtpo-c",
            k: None,
            seed: 4,
            iterations: 2000,
            final_mean: -250.0,
            reach: None,
            finished: false,
        },
    );
    rpo_run(dir, "rpo", 1, -161.0, Some((290_000, 18.2)));
    rpo_run(dir, "rpo", 2, -170.0, Some((310_000, 20.0)));
    rpo_run(dir, "ppo", 1, -1000.0, None);
    // a corrupt summary
    std::fs::create_dir_all(dir.join("ppo/seed2")).unwrap();
    std::fs::write(dir.join("ppo/seed2/summary.json"), "{").unwrap();
}

fn assert_png(path: &Path) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(bytes.len() > 1000, "{}: {} bytes", path.display(), bytes.len());
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
}

fn assert_svg(path: &Path) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(text.contains("<svg") && text.contains("</svg>"), "{}", path.display());
    assert!(text.len() > 1000, "{}", path.display());
}

#[test]
fn a_synthetic_sweep_gives_every_table_and_figure() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    sweep(dir);
    let path = write_report(dir).unwrap();
    assert_eq!(path, dir.join("report.md"));
    let md = std::fs::read_to_string(&path).unwrap();
    if std::env::var_os("DTPO_REPORT_KEEP").is_some() {
        let keep = std::env::temp_dir().join("dtpo-report-test");
        let _ = std::fs::remove_dir_all(&keep);
        std::fs::rename(dir, &keep).unwrap_or_else(|_| eprintln!("could not keep {}", keep.display()));
        eprintln!("kept in {}", keep.display());
        return;
    }

    // Table 1: mean ± s.e. over seeds, by hand: (-100, -200, -300) → -200 ± 100/√3.
    assert!(md.contains("## Table 1: discretization"), "{md}");
    assert!(md.contains("| 3 | -200.00 ± 57.74 | 3 | -500.10 ± 95.11 |"), "{md}");
    assert!(md.contains("| 2 | -684.00 (1 seed) | 1 | -684.43 ± 39.08 |"), "{md}");
    // (-700, -800, -760, -900): mean -790, s.d. 84.46, s.e. 42.03
    assert!(md.contains("| 5 | -790.00 ± 42.03 | 4 | -779.59 ± 129.49 |"), "{md}");
    assert!(!md.contains("| 64 |"), "only rows with data");
    // Table 2: (-900, -1000) → -950 ± 50; K = 12 is not in the paper.
    assert!(md.contains("## Table 2: even K plus the zero action"));
    assert!(md.contains("| 4 | -950.00 ± 50.00 | 2 | -885.72 ± 134.51 |"), "{md}");
    assert!(md.contains("| 12 | -1005.00 ± 5.00 | 2 | — |"), "{md}");
    // Comparison: DTPO-c reached −200 in 2 of 3 seeds, at (12.4 M + 13.0 M)/2 steps and 260 s.
    let dtpo_c = md.lines().find(|l| l.starts_with("| DTPO-c |")).unwrap();
    assert!(
        dtpo_c.contains("| 3 | -257.53 ± 21.34 | 12.70 M | 260 | 2 of 3 | 20.00 M |"),
        "{dtpo_c}"
    );
    let rpo = md.lines().find(|l| l.starts_with("| RPO |")).unwrap();
    assert!(
        rpo.contains("| 2 | -165.50 ± 4.50 | 300.0 k | 19.1 | 2 of 2 | 999.4 k |"),
        "{rpo}"
    );
    let ppo = md.lines().find(|l| l.starts_with("| PPO |")).unwrap();
    assert!(ppo.contains("| 1 | -1000.00 (1 seed) | — | — | 0 of 1 |"), "{ppo}");
    assert!(
        md.contains(
            "criterion behind the paper's Figure 4): RPO at 320.0 k steps (mean over the 2 of 2 seeds that reached it)."
        ),
        "{md}"
    );
    // Incomplete and broken runs are listed, not fatal.
    assert!(md.contains("## Incomplete runs"));
    assert!(
        md.contains(
            "| `dtpo-c` | 4 | incomplete: no summary.json (not finished) | 666 iterations logged, 6.66 M steps |"
        ),
        "{md}"
    );
    assert!(md.contains("| `ppo` | 2 | incomplete: summary.json unreadable"), "{md}");
    // The sweep table states seeds and budgets.
    assert!(
        md.contains("| `dtpo-c` | dtpo-c | 1–4 (3 / 4) | 2000 it. × 10000 steps = 20.00 M | 32 | 32 | 1000 episodes |"),
        "{md}"
    );
    assert!(
        md.contains("| `rpo` | rpo | 1–2 (2 / 2) | 1.00 M steps (batches of 2048) |"),
        "{md}"
    );
    // Every figure, embedded with a relative link, as PNG and SVG.
    for stem in [
        "fig3-discretization",
        "fig4-rpo-timesteps",
        "fig5-dtpo-c-timesteps",
        "fig6-wall-clock",
        "fig7-tree",
    ] {
        assert!(md.contains(&format!("](plots/{stem}.png)")), "{stem} not embedded");
        assert_png(&dir.join("plots").join(format!("{stem}.png")));
        assert_svg(&dir.join("plots").join(format!("{stem}.svg")));
    }
    // Figure 7 is the best DTPO-c run (seed 1), with its DOT and its rules.
    let dot = std::fs::read_to_string(dir.join("plots/fig7-tree.dot")).unwrap();
    assert!(dot.starts_with("digraph tree {") && dot.matches("fillcolor").count() == 32);
    assert!(
        md.contains("DTPO-c seed 1: final return -232.60 ± 4.80 over 1000 episodes, 32 leaves, depth 5"),
        "{md}"
    );
    assert!(md.contains("if cos_theta <= -0.052662406:"), "{md}");
    // The protocol notes are on the plots.
    let fig3 = std::fs::read_to_string(dir.join("plots/fig3-discretization.svg")).unwrap();
    assert!(fig3.contains("deterministic policy, same start states for every method, 1000 episodes"));
    let fig4 = std::fs::read_to_string(dir.join("plots/fig4-rpo-timesteps.svg")).unwrap();
    assert!(
        fig4.contains("RPO every iteration") && fig4.contains("training-episode return"),
        "Figure 4 notes"
    );
    let fig5 = std::fs::read_to_string(dir.join("plots/fig5-dtpo-c-timesteps.svg")).unwrap();
    assert!(
        fig5.contains("DTPO-c every 10 iterations, 50 episodes"),
        "Figure 5 notes"
    );
    // Writing again replaces the report.
    assert_eq!(write_report(dir).unwrap(), path);
}

#[test]
fn only_sections_with_data_are_written() {
    let tmp = tempfile::tempdir().unwrap();
    rpo_run(tmp.path(), "rpo", 1, -160.0, None);
    let md = std::fs::read_to_string(write_report(tmp.path()).unwrap()).unwrap();
    for absent in ["Table 1", "Table 2", "Figure 3", "Figure 5", "Figure 7", "Incomplete"] {
        assert!(!md.contains(absent), "{absent} written without data");
    }
    assert!(md.contains("## Figure 4") && md.contains("## Figure 6") && md.contains("## Comparison"));
    assert!(tmp.path().join("plots/fig4-rpo-timesteps.png").exists());
    assert!(!tmp.path().join("plots/fig3-discretization.png").exists());
}

#[test]
fn without_dtpo_c_the_best_discrete_tree_is_drawn() {
    let tmp = tempfile::tempdir().unwrap();
    discrete(tmp.path(), 3, false, &[-500.0, -400.0]);
    discrete(tmp.path(), 4, true, &[-300.0]);
    let md = std::fs::read_to_string(write_report(tmp.path()).unwrap()).unwrap();
    assert!(
        md.contains("among the tree runs: DTPO K = 4 + 0 seed 1: final return -300.00"),
        "{md}"
    );
    assert!(md.contains("action = 0.000  (action 4, p = 0.60"), "{md}");
    assert!(md.contains("| `dtpo-k4-zero` | dtpo (5 actions) |"), "{md}");
    assert_png(&tmp.path().join("plots/fig7-tree.png"));
    assert_png(&tmp.path().join("plots/fig3-discretization.png"));
    assert!(!md.contains("## Comparison"));
}

#[test]
fn a_sweep_with_only_unfinished_runs_lists_them() {
    let tmp = tempfile::tempdir().unwrap();
    let r = TreeRun {
        algo: "dtpo-c",
        k: None,
        seed: 1,
        iterations: 30,
        final_mean: -900.0,
        reach: None,
        finished: false,
    };
    tree_run(tmp.path(), "dtpo-c", &r);
    let md = std::fs::read_to_string(write_report(tmp.path()).unwrap()).unwrap();
    assert!(md.contains("| `dtpo-c` | 1 | incomplete: no summary.json"), "{md}");
    assert!(md.contains("| `dtpo-c` | 1 | incomplete | | | | | |"), "{md}");
    assert!(!md.contains("## Figure"), "{md}");
}

#[test]
fn an_empty_directory_is_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let err = format!("{:#}", write_report(tmp.path()).unwrap_err());
    assert!(
        err.contains("no runs found") && err.contains("<setting>/seed<N>"),
        "{err}"
    );
    // Settings without seed directories are not runs either.
    std::fs::create_dir_all(tmp.path().join("dtpo-c/notes")).unwrap();
    assert!(format!("{:#}", write_report(tmp.path()).unwrap_err()).contains("no runs found"));
    let missing = tmp.path().join("nope");
    assert!(format!("{:#}", write_report(&missing).unwrap_err()).contains("not a directory"));
    // A run directory instead of a sweep.
    std::fs::write(tmp.path().join("dtpo-c/notes/summary.json"), "{}").unwrap();
    let err = format!("{:#}", write_report(&tmp.path().join("dtpo-c/notes")).unwrap_err());
    assert!(err.contains("single run directory"), "{err}");
    assert!(!tmp.path().join("report.md").exists());
}

#[test]
fn standard_error_and_quartiles_by_hand() {
    assert_eq!(mean(&[]), None);
    assert_eq!(sem(&[5.0]), None);
    let s = sem(&[-100.0, -200.0, -300.0]).unwrap();
    assert!((s - 100.0 / 3f64.sqrt()).abs() < 1e-12);
    let v = [1.0, 2.0, 3.0, 4.0];
    assert_eq!(quantile(&v, 0.25), 1.75);
    assert_eq!(quantile(&v, 0.5), 2.5);
    let b = BoxStats::of(&[1.0, 2.0, 3.0, 4.0, 5.0, 100.0]).unwrap();
    assert_eq!((b.q1, b.median, b.q3), (2.25, 3.5, 4.75));
    assert_eq!((b.whisker_lo, b.whisker_hi), (1.0, 5.0), "100 is an outlier");
    assert_eq!(pm(&[-900.0, -1000.0]), "-950.00 ± 50.00");
}

#[test]
fn curves_on_different_grids_are_interpolated_before_averaging() {
    // Same x values: averaged point by point, no interpolation.
    let a = vec![(0.0, 0.0), (10.0, 10.0), (20.0, 20.0)];
    let b = vec![(0.0, 2.0), (10.0, 12.0), (20.0, 22.0)];
    let c = mean_curve(&[a.clone(), b], 5).unwrap();
    assert!(!c.interpolated);
    assert_eq!(c.x, vec![0.0, 10.0, 20.0]);
    assert_eq!(c.mean, vec![1.0, 11.0, 21.0]);
    assert_eq!(c.sem[0], Some(1.0));
    // Different x values and lengths: the common range is [5, 20], grid of 4 points.
    let d = vec![(5.0, 0.0), (15.0, 20.0), (25.0, 40.0)];
    let c = mean_curve(&[a, d], 4).unwrap();
    assert!(c.interpolated);
    assert_eq!(c.x, vec![5.0, 10.0, 15.0, 20.0]);
    // a(x) = x, d(x) = 2(x − 5)
    for (x, m) in c.x.iter().zip(&c.mean) {
        assert!((m - (x + 2.0 * (x - 5.0)) / 2.0).abs() < 1e-12, "{x}: {m}");
    }
    // Unsorted input, duplicates and NaN are cleaned; one seed has no s.e.
    let e = vec![(2.0, 1.0), (1.0, f64::NAN), (0.0, 0.0), (2.0, 3.0)];
    let c = mean_curve(&[e], 10).unwrap();
    assert_eq!((c.x, c.mean, c.sem), (vec![0.0, 2.0], vec![0.0, 3.0], vec![None, None]));
    // No overlap: nothing to average.
    assert!(mean_curve(&[vec![(0.0, 1.0), (1.0, 1.0)], vec![(2.0, 1.0), (3.0, 1.0)]], 10).is_none());
    assert!(mean_curve(&[], 10).is_none());
}

#[test]
fn setting_names_and_metrics_rows() {
    assert_eq!(Kind::from_name("dtpo-k16"), Some(Kind::Discrete { zero: false, k: 16 }));
    assert_eq!(
        Kind::from_name("dtpo-k4-zero"),
        Some(Kind::Discrete { zero: true, k: 4 })
    );
    assert_eq!(Kind::from_name("dtpo-c"), Some(Kind::DtpoC));
    assert_eq!(Kind::from_name("RPO"), Some(Kind::Rpo));
    assert_eq!(Kind::from_name("ppo"), Some(Kind::Ppo));
    assert_eq!(Kind::from_name("dtpo-kx"), None);
    assert_eq!(Kind::from_name("baseline"), None);
    let text = format!(
        "{TREE_HEADER}\n0,10000,0.039,1,0,1,1,-1211.5,-523.2,-523.2,5180.7,-0.01,-1242.5,146.0,32\n\
         1,20000,0.071,1,0,1,1,,,-523.2,4982.7,-0.01,-1207.6,146.6,32\ngarbage\n\
         10,110000,0.416,1,0,1,1,-1111.6,-493.4,-493.4,4244.7,0.05,,145.4,32\n"
    );
    let m = Metrics::parse(&text).unwrap();
    assert_eq!((m.rows, m.skipped, m.last_iteration), (3, 1, Some(10)));
    assert_eq!(
        m.eval.iter().map(|p| p.value).collect::<Vec<_>>(),
        vec![-1211.5, -1111.6]
    );
    assert_eq!(m.train.len(), 2);
    assert_eq!(m.eval_every(), Some(10));
    assert!(Metrics::parse("a,b\n1,2\n").is_err());
}

/// The header the tests use is the one a real run writes.
#[test]
fn the_fixture_header_is_run_rs_header() {
    let mut c = crate::config::TrainConfig::preset(crate::config::Preset::Default, crate::config::Algo::DtpoC);
    c.simulation_steps = 200;
    c.max_iterations = 1;
    c.max_leaf_nodes = 4;
    c.eval_episodes = 1;
    let tmp = tempfile::tempdir().unwrap();
    crate::store::run::start(c, tmp.path()).unwrap();
    let text = std::fs::read_to_string(tmp.path().join(crate::store::run::METRICS)).unwrap();
    assert_eq!(text.lines().next(), Some(TREE_HEADER));
}

/// `DTPO_REPORT_DIR=runs/sweep cargo test -p dtpo-train report::tests::report_on_a_sweep -- --ignored`
#[test]
#[ignore = "needs a sweep directory in DTPO_REPORT_DIR"]
fn report_on_a_sweep() {
    let dir = std::env::var_os("DTPO_REPORT_DIR").expect("DTPO_REPORT_DIR");
    let path = write_report(Path::new(&dir)).unwrap();
    println!("{}", path.display());
}
