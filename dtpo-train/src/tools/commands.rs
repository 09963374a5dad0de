//! The subcommands other than `train`, `sweep` and `report`: `envs`, `eval`, `show`, `check`,
//! `polish`, `fly` and `bench-bridge`; and the training progress bar.

use crate::algo::dtpo::{IterationMetrics, Trainer};
use crate::sim::plant::{Plant, PlantState};
use crate::sim::policy::{Policy, tree_input};
use crate::sim::rollout::final_start_states;
use crate::sim::rollout::{self, Evaluation};
use crate::store::artifacts::{LoadedTree, read_policy};
use crate::store::run::Progress;
use anyhow::{Context, Result, bail};
use dtpo_core::fixed::FixedPoint;
use dtpo_core::format::TreeDocument;
use dtpo_core::tree::{Leaf, Node};
use serde_json::json;
use std::fmt::Write as _;
use std::path::Path;

/// Reads a JSON list of start states of `plant`, each as its state type reads from JSON (for
/// Pendulum-v1 `[θ, θ̇]` pairs).
pub fn read_initial_states(path: &Path, plant: &dyn Plant) -> Result<Vec<PlantState>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    parse_initial_states(&text, path, plant)
}

/// [`read_initial_states`] on the file's text (`path` only names it in the errors). What the
/// fuzz harness (`dtpo-fuzz`) drives.
#[doc(hidden)]
pub fn parse_initial_states(text: &str, path: &Path, plant: &dyn Plant) -> Result<Vec<PlantState>> {
    let p = path.display();
    let list: Vec<serde_json::Value> =
        serde_json::from_str(text).with_context(|| format!("{p}: expected a JSON list of start states"))?;
    let mut scratch = plant.clone_box();
    let mut obs = vec![0.0f32; plant.obs_dim()];
    list.iter()
        .enumerate()
        .map(|(i, v)| {
            let state = plant
                .state_from_json(v)
                .map_err(|e| anyhow::anyhow!("{p}: state {i}: not a {} state ({e})", plant.id()))?;
            scratch
                .restore(&state)
                .map_err(|e| anyhow::anyhow!("{p}: state {i}: {e}"))?;
            scratch.observation(&mut obs);
            if obs.iter().any(|x| !x.is_finite()) {
                bail!("{p}: state {i} is not finite");
            }
            Ok(state)
        })
        .collect()
}

/// `dtpo-train envs`: every registered plant with its spaces, episode length, gymnasium's solve
/// threshold and the return the first-reach figures measure.
pub fn envs(as_json: bool) -> String {
    let mut rows = Vec::new();
    let mut table = String::from("env | observation | actions | algo | steps | solved at | summary\n");
    for r in crate::sim::registry::registered() {
        let plant = (r.make)();
        let (lo, hi) = plant.observation_bounds();
        let actions = plant.action_space();
        let algo = json!(crate::sim::registry::tree_algo_for(&actions));
        let algo_name = algo.as_str().unwrap_or("?");
        let threshold = plant
            .reward_threshold()
            .map_or_else(|| format!("none (target {})", r.target_return), |t| t.to_string());
        let _ = writeln!(
            table,
            "{} | {} × f32 ({}) | {} | {algo_name} | {} | {threshold} | {}",
            r.id,
            plant.obs_dim(),
            plant.features().join(", "),
            actions,
            plant.max_episode_steps(),
            r.summary
        );
        rows.push(json!({
            "id": r.id,
            "features": plant.features(),
            "observation_low": lo,
            "observation_high": hi,
            "actions": actions.to_string(),
            "algo": algo,
            "max_episode_steps": plant.max_episode_steps(),
            "reward_threshold": plant.reward_threshold(),
            "target_return": r.target_return,
            "summary": r.summary,
        }));
    }
    if as_json {
        format!("{}\n", serde_json::Value::Array(rows))
    } else {
        table
    }
}

/// The JSON object `dtpo-train eval` prints.
pub fn eval_json(eval: &Evaluation, per_episode: bool) -> serde_json::Value {
    let min = eval.returns.iter().copied().fold(f64::INFINITY, f64::min);
    let max = eval.returns.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut v = json!({
        "episodes": eval.returns.len(),
        "mean_return": eval.mean_return(),
        "sem_return": eval.sem_return(),
        "min_return": min,
        "max_return": max,
    });
    if per_episode {
        v["returns"] = json!(eval.returns);
    }
    v
}

/// `dtpo-train eval`.
pub fn eval(tree: &Path, episodes: usize, seed: u64, initial: Option<&Path>, per_episode: bool) -> Result<()> {
    let LoadedTree {
        policy,
        encoding,
        plant,
        ..
    } = read_policy(tree)?;
    let starts = match initial {
        Some(file) => read_initial_states(file, plant.as_ref())?,
        None => final_start_states(plant.as_ref(), seed, episodes),
    };
    if starts.is_empty() {
        bail!("no episodes to run");
    }
    let result = rollout::evaluate(plant.as_ref(), &policy, encoding, &starts, 0.99);
    println!("{}", eval_json(&result, per_episode));
    Ok(())
}

fn feature(doc: &TreeDocument, f: u32) -> &str {
    doc.features.get(f as usize).map_or("?", String::as_str)
}

fn share(doc: &TreeDocument, node: usize) -> String {
    match &doc.samples {
        Some(s) if s.first().copied().unwrap_or(0) > 0 => {
            format!(", {:.1}% of samples", 100.0 * s[node] as f64 / s[0] as f64)
        }
        _ => String::new(),
    }
}

/// `v` with three decimals, or `[a, b, …]` for several.
fn values_text(v: &[f32]) -> String {
    match v {
        [x] => format!("{x:.3}"),
        _ => {
            let items: Vec<String> = v.iter().map(|x| format!("{x:.3}")).collect();
            format!("[{}]", items.join(", "))
        }
    }
}

fn leaf_text(doc: &TreeDocument, policy: &Policy, node: usize, leaf: u32) -> String {
    match (doc.tree.leaf_by_id(leaf as usize), policy) {
        (Some(Leaf::Continuous { mean, std }), _) => {
            format!(
                "action = {}  (σ {}{})",
                values_text(mean),
                values_text(std),
                share(doc, node)
            )
        }
        (Some(Leaf::Discrete { action, probs }), Policy::Discrete { commands, .. }) => format!(
            "action = {}  (action {action}, p = {:.2}{})",
            commands.get(action).map_or_else(|| "?".to_owned(), |c| values_text(c)),
            probs.get(action).copied().unwrap_or(0.0),
            share(doc, node)
        ),
        _ => "?".into(),
    }
}

/// The tree as indented if/else rules.
pub fn rules(doc: &TreeDocument, policy: &Policy) -> String {
    let mut out = String::new();
    fn walk(doc: &TreeDocument, policy: &Policy, i: usize, depth: usize, out: &mut String) {
        let pad = "    ".repeat(depth);
        match doc.tree.nodes()[i] {
            Node::Split {
                feature: f,
                threshold,
                left,
                right,
            } => {
                let _ = writeln!(out, "{pad}if {} <= {threshold:?}:", feature(doc, f));
                walk(doc, policy, left as usize, depth + 1, out);
                let _ = writeln!(out, "{pad}else:  # {} > {threshold:?} or NaN", feature(doc, f));
                walk(doc, policy, right as usize, depth + 1, out);
            }
            Node::Leaf { leaf } => {
                let _ = writeln!(out, "{pad}{}", leaf_text(doc, policy, i, leaf));
            }
        }
    }
    walk(doc, policy, 0, 0, &mut out);
    out
}

/// The tree as Graphviz DOT.
pub fn dot(doc: &TreeDocument, policy: &Policy) -> String {
    let mut out = String::from("digraph tree {\n  node [shape=box, fontname=\"Helvetica\"];\n");
    for (i, node) in doc.tree.nodes().iter().enumerate() {
        match *node {
            Node::Split {
                feature: f,
                threshold,
                left,
                right,
            } => {
                let _ = writeln!(out, "  n{i} [label=\"{} <= {threshold:?}\"];", feature(doc, f));
                let _ = writeln!(
                    out,
                    "  n{i} -> n{left} [label=\"yes\"];\n  n{i} -> n{right} [label=\"no\"];"
                );
            }
            Node::Leaf { leaf } => {
                let label = leaf_text(doc, policy, i, leaf).replace('"', "'");
                let _ = writeln!(
                    out,
                    "  n{i} [label=\"{label}\", style=filled, fillcolor=\"#0173b2\", fontcolor=white];"
                );
            }
        }
    }
    out.push_str("}\n");
    out
}

/// `dtpo-train show`.
pub fn show(tree: &Path, as_dot: bool) -> Result<()> {
    let LoadedTree { policy, doc, .. } = read_policy(tree)?;
    print!(
        "{}",
        if as_dot {
            dot(&doc, &policy)
        } else {
            rules(&doc, &policy)
        }
    );
    Ok(())
}

/// `dtpo-train check`: would this tree decide the same with fixed-point observations?
pub fn check(tree: &Path, frac_bits: u8, episodes: usize, seed: u64) -> Result<()> {
    let LoadedTree {
        policy,
        encoding,
        plant,
        doc,
    } = read_policy(tree)?;
    let fp = FixedPoint::new(frac_bits).with_context(|| format!("--frac-bits {frac_bits}: must be 0..=31"))?;
    let starts = final_start_states(plant.as_ref(), seed, episodes);
    // States the f32 closed loop visits.
    let (mut visited, mut changed) = (0u64, 0u64);
    let mut margin = f64::INFINITY;
    let (mut x, mut q) = (vec![0.0f32; plant.obs_dim()], vec![0.0f32; plant.obs_dim()]);
    let mut action = vec![0.0f32; policy.action_dim()];
    rollout::evaluate_with(plant.as_ref(), &starts, 0.99, |obs, act| {
        x.copy_from_slice(obs);
        tree_input(&mut x, encoding);
        q.copy_from_slice(&x);
        tree_input(&mut q, Some(fp));
        visited += 1;
        if doc.tree.leaf_id(&x).ok() != doc.tree.leaf_id(&q).ok() {
            changed += 1;
        }
        margin = margin.min(path_margin(&doc, &x));
        policy.deterministic_action(&x, &mut action);
        act.copy_from_slice(&action);
    });
    let float = rollout::evaluate(plant.as_ref(), &policy, encoding, &starts, 0.99);
    let fixed = rollout::evaluate(plant.as_ref(), &policy, Some(fp), &starts, 0.99);
    println!(
        "{}",
        json!({
            "frac_bits": frac_bits,
            "visited_states": visited,
            "decision_changes": changed,
            "decision_change_share": changed as f64 / visited.max(1) as f64,
            "smallest_threshold_margin": margin,
            "quantization_step": 1.0 / f64::from(1u32 << frac_bits.min(31)),
            "f32_mean_return": float.mean_return(),
            "fixed_mean_return": fixed.mean_return(),
            "episodes": episodes,
            "features": plant.features(),
        })
    );
    Ok(())
}

/// Smallest |x[f] − t| over the splits on `x`'s decision path.
fn path_margin(doc: &TreeDocument, x: &[f32]) -> f64 {
    let mut i = 0;
    let mut m = f64::INFINITY;
    while let Some(Node::Split {
        feature,
        threshold,
        left,
        right,
    }) = doc.tree.nodes().get(i)
    {
        let v = x[*feature as usize];
        m = m.min((f64::from(v) - f64::from(*threshold)).abs());
        i = if v <= *threshold { *left } else { *right } as usize;
    }
    m
}

/// A tree a tuning command (`polish`, `polish --thresholds`, a route's refinement stage) read,
/// with the lock of the directory it writes into: the output's directory is locked while it is
/// a run directory, so that no other process writes it meanwhile.
pub(crate) struct TuneInput {
    /// The tree read.
    pub(crate) loaded: LoadedTree,
    /// The output directory's lock (`None`: not a run directory).
    pub(crate) lock: Option<crate::store::lock::DirLock>,
}

/// The preamble of every tuning command: locks `out`'s directory if it is a run directory, then
/// reads `tree`.
pub(crate) fn tune_input(tree: &Path, out: &Path) -> Result<TuneInput> {
    // Into a run directory only while no other process writes it.
    let out_dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let lock = crate::store::lock::lock_if_run_dir(out_dir)?;
    Ok(TuneInput {
        loaded: read_policy(tree)?,
        lock,
    })
}

/// The held-out evaluation of a tuned tree: `episodes` final start states of `seed`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct FinalEvaluation {
    /// Episodes.
    pub episodes: usize,
    /// Seed of their start states.
    pub seed: u64,
    /// Mean return.
    pub mean_return: f64,
    /// Its standard error.
    pub sem_return: f64,
}

/// The postamble of every tuning command: `tuned` written to `out` as a tree.json with the
/// source's training metadata, the tuning's `note` under `key`, and the held-out evaluation
/// as its `final_evaluation`.
pub(crate) fn write_tuned(
    out: &Path,
    source: &LoadedTree,
    tuned: &Policy,
    samples: &[u64],
    (key, note): (&str, serde_json::Value),
    eval: FinalEvaluation,
) -> Result<()> {
    let FinalEvaluation {
        episodes,
        seed,
        mean_return,
        sem_return,
    } = eval;
    let mut training = source.doc.training.clone();
    training.insert(key.into(), note);
    training.insert(
        "final_evaluation".into(),
        json!({"episodes": episodes, "mean_return": mean_return, "sem_return": sem_return, "seed": seed,
               "initial_states": format!("dtpo-train eval --seed {seed} --episodes {episodes}")}),
    );
    let doc = crate::store::artifacts::document(source.plant.as_ref(), tuned, source.encoding, samples, training);
    crate::store::artifacts::write_atomic(out, doc.to_json().as_bytes()).with_context(|| format!("{}", out.display()))
}

/// The line a tuning command prints: where the tree went, the returns before and after on the
/// held-out and the search start states, and the command's own counts (`extra`, an object).
pub(crate) fn tuned_line(
    out: &Path,
    (final_before, final_after, final_sem_after): (f64, f64, f64),
    (search_before, search_after): (f64, f64),
    extra: serde_json::Value,
) -> serde_json::Value {
    let mut line = json!({"out": out.display().to_string(), "final_return_before": final_before,
                          "final_return_after": final_after, "final_sem_after": final_sem_after,
                          "search_return_before": search_before, "search_return_after": search_after});
    if let (Some(line), serde_json::Value::Object(extra)) = (line.as_object_mut(), extra) {
        line.extend(extra);
    }
    line
}

/// `dtpo-train polish`: coordinate search on the leaf means; writes the tree with the final
/// evaluation on held-out start states recorded beside the search's figures.
pub fn polish(tree: &Path, out: &Path, episodes: usize, seed: u64, rounds: usize) -> Result<()> {
    let TuneInput { loaded, lock: _lock } = tune_input(tree, out)?;
    let (polished, report) = crate::algo::polish::polish(
        loaded.plant.as_ref(),
        &loaded.policy,
        loaded.encoding,
        seed,
        episodes,
        rounds,
        1000,
    )
    .map_err(|e| anyhow::anyhow!("{}: {e}", tree.display()))?;
    let note = json!({
        "source": tree.display().to_string(),
        "search_episodes": episodes, "search_seed": seed, "rounds": rounds,
        "search_return_before": report.search_before, "search_return_after": report.search_after,
        "moves": report.moves, "evaluations": report.evaluations,
    });
    let samples = loaded.doc.samples.clone().unwrap_or_default();
    let eval = FinalEvaluation {
        episodes: 1000,
        seed,
        mean_return: report.final_after,
        sem_return: report.final_sem_after,
    };
    write_tuned(out, &loaded, &polished, &samples, ("polish", note), eval)?;
    println!(
        "{}",
        tuned_line(
            out,
            (report.final_before, report.final_after, report.final_sem_after),
            (report.search_before, report.search_after),
            json!({"moves": report.moves}),
        )
    );
    Ok(())
}

/// What `dtpo-train fly` was asked.
#[derive(Debug)]
pub struct FlyRequest<'a> {
    /// Firmware binary (an ELF for QEMU with `qemu`).
    pub firmware: &'a Path,
    /// The QEMU machine to fly the firmware in, over its UART; `None`: a host program.
    pub qemu: Option<&'a str>,
    /// Tree to compare with.
    pub tree: Option<&'a Path>,
    /// The registered plant to fly without a tree (a tree names its own).
    pub env: Option<&'a str>,
    /// Episodes.
    pub episodes: usize,
    /// Start-state seed.
    pub seed: u64,
    /// Explicit start states.
    pub initial_states: Option<&'a Path>,
    /// Corruption rate.
    pub noise: Option<f64>,
    /// Corruption seed.
    pub noise_seed: u64,
    /// Print every return.
    pub per_episode: bool,
    /// Where to save the bytes sent.
    pub record: Option<&'a Path>,
}

/// `dtpo-train fly`: the firmware in the loop; with a tree, the returns must equal `eval`'s bit for bit.
pub fn fly(req: &FlyRequest<'_>) -> Result<()> {
    // The plant is the tree's (its `env`), else --env's, else Pendulum-v1; the rig's frames
    // carry its measurements and commands, whatever their number.
    let loaded = req.tree.map(read_policy).transpose()?;
    let plant = match (&loaded, req.env) {
        (Some(l), Some(env)) if l.plant.id() != env => bail!(
            "{}: a tree for {}, not for --env {env}",
            req.tree.map_or_else(String::new, |t| t.display().to_string()),
            l.plant.id()
        ),
        (Some(l), _) => l.plant.clone(),
        (None, env) => crate::sim::registry::make(env.unwrap_or("Pendulum-v1"))?,
    };
    let starts = match req.initial_states {
        Some(file) => read_initial_states(file, plant.as_ref())?,
        None => final_start_states(plant.as_ref(), req.seed, req.episodes),
    };
    let noise = req.noise.map(|rate| crate::sim::hil::Noise {
        rate,
        seed: req.noise_seed,
    });
    let transport = req.qemu.map_or(crate::sim::hil::Transport::Process, |machine| {
        crate::sim::hil::Transport::Qemu {
            machine: machine.to_owned(),
        }
    });
    let report = crate::sim::hil::fly_over(&transport, req.firmware, plant.as_ref(), &starts, noise)?;
    if let Some(path) = req.record {
        crate::store::artifacts::write_atomic(path, &report.sent).with_context(|| format!("{}", path.display()))?;
    }
    let flight = Evaluation {
        returns: report.returns.clone(),
        discounted: Vec::new(),
    };
    let mut out = eval_json(&flight, req.per_episode);
    out["steps"] = json!(report.steps);
    out["steps_per_second"] = json!(report.steps as f64 / report.seconds.max(1e-9));
    out["corrupted_frames"] = json!(report.corrupted);
    out["safe_answers"] = json!(report.safe_answers);
    out["firmware_errors"] = json!(report.firmware_errors);
    out["missed_good_frames"] = json!(report.missed_good_frames);
    if let Some(LoadedTree {
        policy,
        encoding,
        plant,
        ..
    }) = loaded
    {
        let eval = rollout::evaluate(plant.as_ref(), &policy, encoding, &starts, 0.99);
        let same = eval
            .returns
            .iter()
            .zip(&report.returns)
            .all(|(a, b)| a.to_bits() == b.to_bits());
        out["eval_mean_return"] = json!(eval.mean_return());
        out["matches_eval_bit_for_bit"] = json!(same && eval.returns.len() == report.returns.len());
        println!("{out}");
        if req.noise.is_none() && !same {
            bail!("the firmware's returns differ from dtpo-train eval's");
        }
        return Ok(());
    }
    println!("{out}");
    Ok(())
}

/// The training progress bar (hidden when stderr is not a terminal, or with --quiet).
#[derive(Debug)]
pub struct ProgressBar {
    bar: indicatif::ProgressBar,
}

impl ProgressBar {
    /// A bar for the iterations still to run.
    pub fn new(trainer: &Trainer, quiet: bool) -> Self {
        let total = trainer.config().max_iterations as u64;
        let bar = if quiet {
            indicatif::ProgressBar::hidden()
        } else {
            indicatif::ProgressBar::new(total)
        };
        bar.set_style(
            indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} it  {msg}  [{elapsed} elapsed, ETA {eta}]")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar.set_position(trainer.iteration() as u64);
        ProgressBar { bar }
    }

    /// Clears the bar.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl Progress for ProgressBar {
    fn iteration(&mut self, trainer: &Trainer, m: &IterationMetrics) {
        self.bar.set_position(trainer.iteration() as u64);
        if let Some(b) = trainer.best() {
            self.bar
                .set_message(format!("best return {:.1} (it {})", b.eval_return, b.iteration));
        }
        let _ = m;
    }
}

/// gymnasium's own vector env, timed in Python (`bridge/vector_bench.py`).
const VECTOR_BENCH: &str = include_str!("../../bridge/vector_bench.py");

/// Environment steps per second of `plant` stepped `n` environments per call through
/// [`Plant::lockstep`] (the bridge: one message per call), or one after the other for a native
/// plant, with uniformly random actions drawn before the clock starts, finished episodes reset.
fn lockstep_rate(plant: &dyn Plant, n: usize, steps: usize) -> (usize, f64) {
    use rand_core::Rng as _;
    let mut rng = crate::rng::stream(0, crate::rng::Stream::Rollout, 0);
    let starts: Vec<PlantState> = (0..n)
        .map(|_| rollout::draw_start_state(plant.clone_box().as_mut(), &mut rng))
        .collect();
    let dim = plant.action_space().dim();
    let rounds = (steps / n).max(1);
    let table: Vec<f32> = (0..rounds.min(1000) * n * dim)
        .map(|k| {
            let u = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
            match plant.action_space() {
                dtpo_core::env::ActionSpace::Discrete(m) => (u * f64::from(m)).floor() as f32,
                dtpo_core::env::ActionSpace::Box { low, high } => {
                    let (l, h) = (f64::from(low[k % dim]), f64::from(high[k % dim]));
                    (l + u * (h - l)) as f32
                }
            }
        })
        .collect();
    let obs_dim = plant.obs_dim();
    let (mut obs, mut reset_obs) = (vec![0.0f32; n * obs_dim], vec![0.0f32; n * obs_dim]);
    let blank = crate::sim::plant::Transition {
        reward: 0.0,
        terminated: false,
        truncated: false,
    };
    let mut out = vec![blank; n];
    let which: Vec<usize> = (0..n).collect();
    let clock = std::time::Instant::now();
    match plant.lockstep(&starts) {
        Some(mut envs) => {
            for r in 0..rounds {
                let a = &table[(r % 1000) * n * dim..((r % 1000) + 1) * n * dim];
                envs.step(&which, a, &mut obs, &mut out);
                let done: Vec<usize> = (0..n).filter(|&i| out[i].done()).collect();
                if !done.is_empty() {
                    envs.reset(&done, &mut rng, &mut reset_obs);
                }
            }
        }
        None => {
            let mut envs: Vec<Box<dyn Plant>> = starts
                .iter()
                .map(|s| {
                    let mut p = plant.clone_box();
                    p.restore(s).expect("its own state");
                    p
                })
                .collect();
            for r in 0..rounds {
                for (i, env) in envs.iter_mut().enumerate() {
                    let k = ((r % 1000) * n + i) * dim;
                    if env.step(&table[k..k + dim], &mut obs[..obs_dim]).done() {
                        env.reset(&mut rng, &mut obs[..obs_dim]);
                    }
                }
            }
        }
    }
    (rounds * n, clock.elapsed().as_secs_f64())
}

/// `dtpo-train bench-bridge`: steps per second through the bridge with each number of worker
/// processes in `workers` (environments split over them), in gymnasium's own `SyncVectorEnv` in
/// Python with as many environments, and natively when the plant has a native port; prints one
/// JSON line. The bridges and the vector env are timed in turns, `repeat` times each, and the
/// best of each is reported: on a shared machine the best of several is the figure least
/// disturbed by other work.
pub fn bench_bridge(env: &str, n: usize, steps: usize, repeat: usize, workers: &[usize]) -> Result<()> {
    let Some(gym_id) = crate::sim::gym::gym_id(env) else {
        bail!("--env {env}: not a bridged id (gym:ID)");
    };
    if n == 0 || repeat == 0 {
        bail!("--envs and --repeat must be at least 1");
    }
    if workers.is_empty() || workers.contains(&0) {
        bail!("--workers: give one or more numbers of worker processes, each at least 1");
    }
    let mut plants = Vec::with_capacity(workers.len());
    for &w in workers {
        let options = crate::sim::gym::GymOptions {
            workers: w,
            ..Default::default()
        };
        let plant =
            crate::sim::gym::GymPlant::spawn_with(env, None, &options).map_err(|e| anyhow::anyhow!("{env}: {e}"))?;
        // One untimed round: the workers beyond the first start when a group first needs them.
        lockstep_rate(&plant, n, n);
        plants.push(plant);
    }
    let versions = plants[0].versions().to_owned();
    let python = crate::sim::gym::python();
    let (mut bridged_rate, mut direct_rate, mut bridged_steps) = (vec![0.0f64; workers.len()], 0.0f64, 0);
    for _ in 0..repeat {
        for (plant, rate) in plants.iter().zip(&mut bridged_rate) {
            let (s, secs) = lockstep_rate(plant, n, steps);
            bridged_steps = s;
            *rate = rate.max(s as f64 / secs);
        }
        let direct = std::process::Command::new(&python)
            .arg("-c")
            .arg(VECTOR_BENCH)
            .args([gym_id, &n.to_string(), &steps.to_string()])
            .output()
            .with_context(|| format!("cannot run {python}"))?;
        if !direct.status.success() {
            let err = String::from_utf8_lossy(&direct.stderr);
            bail!(
                "gymnasium's vector env on {gym_id}: {}",
                err.lines().last().unwrap_or("failed")
            );
        }
        let direct: serde_json::Value =
            serde_json::from_slice(&direct.stdout).context("the vector-env bench's output")?;
        direct_rate = direct_rate.max(direct["steps_per_second"].as_f64().unwrap_or(f64::NAN));
    }
    drop(plants);
    let by_workers: serde_json::Map<String, serde_json::Value> = workers
        .iter()
        .zip(&bridged_rate)
        .map(|(w, r)| (w.to_string(), json!(r.round())))
        .collect();
    let bridged_rate = bridged_rate[0];
    let mut out = json!({
        "env": env,
        "envs_per_message": n,
        "bridge_workers": workers[0],
        "bridge_steps_per_second": bridged_rate.round(),
        "bridge_steps_per_second_by_workers": by_workers,
        "gymnasium_vector_steps_per_second": direct_rate.round(),
        "bridge_time_over_vector_env": ((direct_rate / bridged_rate - 1.0) * 1000.0).round() / 1000.0,
        "steps": bridged_steps,
        "best_of": repeat,
        "versions": versions,
    });
    if let Some(native) = crate::sim::registry::native_of(env) {
        let (s, secs) = lockstep_rate((native.make)().as_ref(), n, steps);
        out["native_steps_per_second"] = json!((s as f64 / secs).round());
    }
    println!("{out}");
    Ok(())
}
