//! The commands of the newer training routes: `polish --thresholds` (reward-driven refinement
//! of a tree's thresholds and leaves, [`crate::algo::refine`]), `train --algo viper`
//! (distillation of a neural teacher, [`crate::store::distill_run`]), and a route's refinement
//! stage ([`refine_stage`]), which `train` runs after the training stage of a route that refines
//! ([`crate::tools::route`]).
//!
//! A refining route lives in one run directory: the training stage writes it as a run of its
//! kind does; then the trained tree is kept as [`TRAINED_TREE`] (its summary as
//! [`TRAINED_SUMMARY`]), and the refinement writes the final `tree.json` and `summary.json`.
//! config.json records the route ([`RouteRecord`]), so that `train --resume` knows it: a run
//! stopped in training resumes there, one stopped later refines the kept trained tree again
//! (a pure function of the tree and the seed, so the same final tree).
//!
//! A route with a rollout stage ([`rollout_stage`], `dtpo+refine+rollout`) goes on: the refined
//! tree is kept as [`REFINED_TREE`] (and [`REFINED_SUMMARY`]), a distillation in
//! `DIR/`[`ROLLOUT_DIR`] imitates that tree's rollout policy
//! ([`crate::algo::distill::rollout`]) at the training stage's leaf budget and refines its
//! student, and its tree and held-out return become the final `tree.json` and `summary.json`.
//! A run stopped there resumes the distillation from its own checkpoint.

use crate::algo::distill::DistillConfig;
use crate::algo::refine::{RefineOptions, RefineReport, SearchEnd, SearchHooks, SearchState, refine, refine_from};
use crate::rng::Stream;
use crate::sim::policy::Policy;
use crate::sim::rollout::{evaluate, final_start_states, start_states};
use crate::store::artifacts::{LoadedTree, copy_atomic, write_atomic};
use crate::store::distill_run;
use crate::store::run::{CONFIG, TREE};
use crate::store::stop::StopFlag;
use crate::store::summary::{RunSummary, SUMMARY};
use crate::tools::commands::{FinalEvaluation, TuneInput, tune_input, tuned_line, write_tuned};
use crate::tools::route::Route;
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::path::{Path, PathBuf};

mod checkpoint;

pub use checkpoint::REFINE_CHECKPOINT;
use checkpoint::RefineCheckpoint;

/// `dtpo-train polish --thresholds`: coordinate search over the thresholds and the leaves on
/// the selection start states of `seed`, at most `budget` trees evaluated; writes the tree with
/// the held-out evaluation (1000 final start states of `seed`) beside the search's figures.
pub fn refine_tree(
    tree: &Path,
    out: &Path,
    episodes: usize,
    seed: u64,
    rounds: usize,
    budget: usize,
    screen: Option<usize>,
) -> Result<()> {
    if let Some(k) = screen.filter(|&k| !crate::algo::refine::screen_fits(k, episodes)) {
        anyhow::bail!("--screen {k} must be at least 1 and below the search's {episodes} episodes (--episodes)");
    }
    let search = Search {
        episodes,
        seed,
        rounds,
        budget,
    };
    let r = refine_file(tree, &tree.display().to_string(), out, &search, 1000, screen)?;
    println!(
        "{}",
        tuned_line(
            out,
            (r.final_before, r.final_after, r.final_sem_after),
            (r.search_before, r.search_after),
            json!({"threshold_moves": r.threshold_moves, "leaf_moves": r.leaf_moves, "evaluations": r.evaluations}),
        )
    );
    Ok(())
}

/// What a refinement searches: `episodes` selection start states of `seed`, at most `rounds`
/// rounds and `budget` trees.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub(crate) struct Search {
    /// Selection episodes.
    pub episodes: usize,
    /// Seed of their start states (and of the held-out ones).
    pub seed: u64,
    /// Rounds over every coordinate.
    pub rounds: usize,
    /// At most this many trees evaluated.
    pub budget: usize,
}

/// Refines the tree in `tree` (recorded as `source`) and writes it to `out` with the held-out
/// evaluation on `final_episodes` final start states; returns the report.
pub(crate) fn refine_file(
    tree: &Path,
    source: &str,
    out: &Path,
    search: &Search,
    final_episodes: usize,
    screen: Option<usize>,
) -> Result<RefineReport> {
    let TuneInput { loaded, lock: _lock } = tune_input(tree, out)?;
    let options = RefineOptions {
        episodes: search.episodes,
        budget: search.budget,
        rounds: search.rounds,
        leaves: true,
        final_episodes,
        screen,
    };
    let (refined, r) = refine(
        loaded.plant.as_ref(),
        &loaded.policy,
        loaded.encoding,
        search.seed,
        &options,
    )
    .map_err(|e| anyhow::anyhow!("{}: {e}", tree.display()))?;
    write_refined(out, &loaded, &refined, source, search, &r, final_episodes, None)?;
    Ok(r)
}

/// Writes the refined tree `refined` of `source` to `out` as a tree.json: the search's figures
/// under `"refine"` (with `rounds_run` where the caller counts them), the held-out return of
/// `report` on `final_episodes` final start states as its `final_evaluation`.
#[allow(clippy::too_many_arguments)]
fn write_refined(
    out: &Path,
    source_tree: &LoadedTree,
    refined: &Policy,
    source: &str,
    search: &Search,
    report: &RefineReport,
    final_episodes: usize,
    rounds_run: Option<usize>,
) -> Result<()> {
    let mut note = json!({
        "source": source,
        "search_episodes": search.episodes, "search_seed": search.seed, "rounds": search.rounds, "budget": search.budget,
        "search_return_before": report.search_before, "search_return_after": report.search_after,
        "threshold_moves": report.threshold_moves, "leaf_moves": report.leaf_moves, "evaluations": report.evaluations,
    });
    if let Some(rounds) = rounds_run {
        note["rounds_run"] = json!(rounds);
    }
    if let Some(k) = report.screen {
        note["screen_episodes"] = json!(k);
    }
    let eval = FinalEvaluation {
        episodes: final_episodes,
        seed: search.seed,
        mean_return: report.final_after,
        sem_return: report.final_sem_after,
    };
    // The per-node sample counts were of the old thresholds.
    write_tuned(out, source_tree, refined, &[], ("refine", note), eval)
}

/// `dtpo-train train --algo viper`: a new distillation in `out` (with `teacher`, or a PPO
/// teacher trained in `out/teacher` first), or the one in `resume` continued; prints the
/// summary without the per-episode returns.
pub fn distill(
    config: Option<DistillConfig>,
    teacher: Option<PathBuf>,
    teacher_preset: crate::algo::baselines::BaselinePreset,
    out: &Path,
    resume: bool,
    quiet: bool,
    stop: &StopFlag,
) -> Result<()> {
    let run = match (resume, config) {
        (true, _) | (false, None) => distill_run::resume(out)?,
        (false, Some(c)) => distill_run::start_with_preset(c, teacher, teacher_preset, out)?,
    };
    println!("{}", distill_stage(run, out, quiet, stop)?);
    Ok(())
}

/// A distillation run to its end in `out`; returns the summary line [`distill`] prints.
pub fn distill_stage(
    run: crate::store::lock::Locked<distill_run::DistillRun>,
    out: &Path,
    quiet: bool,
    stop: &StopFlag,
) -> Result<serde_json::Value> {
    let mut summary = distill_run::run_to_end_or_stop(
        run,
        out,
        &mut |m| {
            if !quiet {
                eprintln!(
                    "iteration {}: {} samples, selection return {:.2}, agreement {:.3}",
                    m.iteration, m.samples, m.selection_return, m.agreement
                );
            }
        },
        stop,
    )?;
    if let Some(obj) = summary.as_object_mut() {
        obj.remove("returns");
    }
    Ok(summary)
}

/// The line `train` prints when a signal stops a route in its refinement stage at `state`.
fn stopped_in_refinement(stopped: &crate::store::stop::Stopped, state: &SearchState, stage: &RefineStage) -> String {
    let by = match stopped.exit_code() {
        130 => " by SIGINT",
        143 => " by SIGTERM",
        _ => "",
    };
    let (trees, budget, rounds) = (state.evaluations, stage.budget, stage.rounds);
    let round = match &state.round {
        Some(_) => format!("in round {} of at most {rounds}", state.rounds_done + 1),
        None => format!("{} of at most {rounds} rounds done", state.rounds_done),
    };
    format!(
        "stopped{by} in the refinement stage after {trees} of at most {budget} trees ({round}), its checkpoint \
         saved; continue with: dtpo-train train --resume {}",
        stopped.dir.display()
    )
}

/// Seconds between two checkpoints a refinement writes within a round (it writes one at the
/// end of every round, and one when stopped).
pub const MID_ROUND_CHECKPOINT_SECONDS: f64 = 10.0;

/// The refined tree of a route with a rollout stage, kept beside the final `tree.json`.
pub const REFINED_TREE: &str = "tree-refined.json";
/// Its summary.json.
pub const REFINED_SUMMARY: &str = "summary-refined.json";
/// Where a route's rollout stage runs its distillation, inside the run directory.
pub const ROLLOUT_DIR: &str = "rollout";

/// The rollout stage of a route in `dir`, once its refinement has written `tree.json` and
/// `summary.json`: keeps them as [`REFINED_TREE`] and [`REFINED_SUMMARY`], distils the refined
/// tree's rollout policy in `dir/`[`ROLLOUT_DIR`] (started, resumed or already finished), with the
/// training stage's leaf budget, the run's seed and final evaluation, and the student refined
/// with `stage`'s budget; then writes its tree and held-out return as the final `tree.json` and
/// `summary.json`. Returns the line `train` prints.
pub fn rollout_stage(
    dir: &Path,
    route: Route,
    stage: &RefineStage,
    rollout: &RolloutStage,
    stop: &StopFlag,
) -> Result<serde_json::Value> {
    let _lock = crate::store::lock::lock_if_run_dir(dir)?;
    let clock = std::time::Instant::now();
    copy_atomic(&dir.join(TREE), &dir.join(REFINED_TREE))?;
    copy_atomic(&dir.join(SUMMARY), &dir.join(REFINED_SUMMARY))?;
    let refined = RunSummary::read_file(&dir.join(REFINED_SUMMARY))?;
    let trained = RunSummary::read_file(&dir.join(TRAINED_SUMMARY))?;
    let sub = dir.join(ROLLOUT_DIR);
    if !sub.join(SUMMARY).is_file() {
        let run = if crate::store::layout::run_kind(&sub) == Some(crate::store::layout::RunKind::Distill) {
            distill_run::resume(&sub)?
        } else {
            let plant = crate::sim::registry::make(&refined.env)?;
            let mut c = DistillConfig::for_actions(&refined.env, &plant.action_space());
            c.seed = refined.seed;
            c.max_leaf_nodes = training_leaf_budget(dir).unwrap_or(refined.leaves.unwrap_or(c.max_leaf_nodes));
            c.refine_budget = stage.budget;
            c.evaluation_rollouts = refined.episodes;
            c.iterations = rollout.iterations;
            c.steps_per_iteration = rollout.steps_per_iteration;
            distill_run::start(c, Some(dir.join(REFINED_TREE)), &sub)?
        };
        distill_stage(run, &sub, true, stop)?;
    }
    let student = RunSummary::read(&sub)?;
    let to = dir.join(TREE);
    copy_atomic(&sub.join(TREE), &to)?;
    let summary = RunSummary {
        mean_return: student.mean_return,
        sem_return: student.sem_return,
        unpolished_mean_return: Some(trained.mean_return),
        returns: student.returns.clone(),
        wall_seconds: refined.wall_seconds + clock.elapsed().as_secs_f64(),
        leaves: student.leaves,
        ..refined.clone()
    };
    summary.write(dir)?;
    Ok(json!({
        "tree": to, "route": route.name(), "trained_tree": dir.join(TRAINED_TREE), "refined_tree": dir.join(REFINED_TREE),
        "episodes": summary.episodes, "mean_return": summary.mean_return, "sem_return": summary.sem_return,
        "trained_mean_return": trained.mean_return, "refined_mean_return": refined.mean_return,
        "wall_seconds": summary.wall_seconds, "target_return": summary.target_return,
    }))
}

/// The training stage's `max_leaf_nodes`, from `dir`'s config.json.
fn training_leaf_budget(dir: &Path) -> Option<usize> {
    let text = std::fs::read_to_string(dir.join(CONFIG)).ok()?;
    let config: serde_json::Value = serde_json::from_str(&text).ok()?;
    config.get("max_leaf_nodes")?.as_u64().map(|n| n as usize)
}

/// The trained tree of a refining route, kept beside the final `tree.json`.
pub const TRAINED_TREE: &str = "tree-trained.json";
/// The training stage's summary.json, kept beside the final one.
pub const TRAINED_SUMMARY: &str = "summary-trained.json";

/// A route's refinement stage: the search's settings (its seed is the run's).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RefineStage {
    /// At most this many trees evaluated.
    pub budget: usize,
    /// Selection episodes (of the run's seed; the final evaluation's never are).
    pub episodes: usize,
    /// Rounds over every coordinate.
    pub rounds: usize,
    /// Screened head: a candidate runs all `episodes` only when it beats the current tree on
    /// the first `screen` (absent in the config.json of runs from before screening: none).
    /// Not in the refinement checkpoint, whose format predates it: a resumed stage reads it
    /// from config.json, as it reads the other settings.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub screen: Option<usize>,
}

impl RefineStage {
    /// `polish --thresholds --budget budget`'s search, as docs/results.md measured it.
    pub fn with_budget(budget: usize) -> Self {
        RefineStage {
            budget,
            episodes: crate::config::POLISH_EPISODES,
            rounds: crate::config::POLISH_ROUNDS,
            screen: None,
        }
    }
}

/// A route's rollout stage: the distillation's length (its other settings are
/// [`DistillConfig::for_actions`]'s).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RolloutStage {
    /// DAgger iterations.
    pub iterations: usize,
    /// Steps rolled out, each labelled by rollouts, per iteration.
    pub steps_per_iteration: usize,
}

impl Default for RolloutStage {
    fn default() -> Self {
        let d = DistillConfig::new("");
        RolloutStage {
            iterations: d.iterations,
            steps_per_iteration: d.steps_per_iteration,
        }
    }
}

/// What config.json records of the route a run follows (under `"route"`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RouteRecord {
    /// [`Route::name`].
    pub name: String,
    /// The refinement stage, if the route refines.
    pub refine: Option<RefineStage>,
    /// The rollout stage, if the route has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rollout: Option<RolloutStage>,
}

impl RouteRecord {
    /// The record of `route` with the refinement `refine` (dropped when the route does not refine).
    pub fn new(route: Route, refine: RefineStage) -> Self {
        RouteRecord {
            name: route.name().to_owned(),
            refine: route.refine.then_some(refine),
            rollout: route.rollout.then(RolloutStage::default),
        }
    }

    /// The route it names.
    pub fn route(&self) -> Result<Route> {
        Route::from_name(&self.name).with_context(|| format!("config.json: unknown route {:?}", self.name))
    }
}

/// Adds `record` to `dir`'s config.json (written by the training stage's start) as `"route"`.
pub fn record_route(dir: &Path, record: &RouteRecord) -> Result<()> {
    let path = dir.join(CONFIG);
    let text = std::fs::read_to_string(&path).with_context(|| format!("{}", path.display()))?;
    let mut config: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not valid JSON", path.display()))?;
    let obj = config
        .as_object_mut()
        .with_context(|| format!("{}: not a JSON object", path.display()))?;
    obj.insert("route".into(), serde_json::to_value(record)?);
    write_atomic(&path, (serde_json::to_string_pretty(&config)? + "\n").as_bytes())
        .with_context(|| format!("{}", path.display()))
}

/// The route `dir`'s config.json records (`None`: none, a run started with `--algo` or before
/// routes existed).
pub fn recorded_route(dir: &Path) -> Result<Option<RouteRecord>> {
    let path = dir.join(CONFIG);
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(None);
    };
    let config: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not valid JSON", path.display()))?;
    config
        .get("route")
        .map(|r| serde_json::from_value(r.clone()).with_context(|| format!("{}: route", path.display())))
        .transpose()
}

/// Whether the training stage of the route in `dir` is over (its tree is kept as
/// [`TRAINED_TREE`]).
pub fn trained(dir: &Path) -> bool {
    dir.join(TRAINED_TREE).is_file()
}

/// The refinement stage of a route in `dir`, once its training stage has written `tree.json`
/// and `summary.json`: keeps them as [`TRAINED_TREE`] and [`TRAINED_SUMMARY`] (once), refines
/// the trained tree on the selection episodes of the run's seed, and writes the final tree.json
/// and summary.json (the refined tree's held-out return on the training stage's final start
/// states). Returns the line `train` prints.
///
/// The search writes [`REFINE_CHECKPOINT`] after every round, and after a coordinate when
/// [`MID_ROUND_CHECKPOINT_SECONDS`] have passed since the last write; it reads `stop` before
/// every evaluation. A stopped stage writes where it stands and ends with
/// [`Stopped`](crate::store::stop::Stopped), losing at most the coordinate in flight (a killed
/// one loses at most that much more), and the next call goes on from the checkpoint to the tree
/// an unstopped search ends in. A finished checkpoint is not searched again (a route resumed in
/// a later stage refines nothing twice).
pub fn refine_stage(dir: &Path, route: Route, stage: &RefineStage, stop: &StopFlag) -> Result<serde_json::Value> {
    let clock = std::time::Instant::now();
    let (tree, trained_tree) = (dir.join(TREE), dir.join(TRAINED_TREE));
    if !trained_tree.is_file() {
        copy_atomic(&tree, &trained_tree)?;
    }
    // The final summary.json is written only after the training stage's is kept.
    let (summary, trained_summary) = (dir.join(SUMMARY), dir.join(TRAINED_SUMMARY));
    if !trained_summary.is_file() {
        std::fs::rename(&summary, &trained_summary).with_context(|| format!("{}", summary.display()))?;
    }
    let trained = RunSummary::read_file(&trained_summary)?;
    let search = Search {
        episodes: stage.episodes,
        seed: trained.seed,
        rounds: stage.rounds,
        budget: stage.budget,
    };
    let TuneInput { loaded, lock: _lock } = tune_input(&trained_tree, &tree)?;
    let (plant, seed, encoding) = (loaded.plant.as_ref(), trained.seed, loaded.encoding);
    let source = loaded.policy.tree();
    let checkpoint_path = dir.join(REFINE_CHECKPOINT);
    let from = match checkpoint::read(&checkpoint_path)? {
        Some(c) => {
            if c.search != search || c.source_nodes != source.nodes() || c.source_params != source.params() {
                anyhow::bail!(
                    "{}: the checkpoint of another refinement (its settings or its trained tree differ from \
                     {TRAINED_TREE} and config.json); delete it to refine from the start",
                    checkpoint_path.display()
                );
            }
            Some(c.state)
        }
        None => None,
    };
    let options = RefineOptions {
        episodes: search.episodes,
        budget: search.budget,
        rounds: search.rounds,
        leaves: true,
        final_episodes: trained.episodes,
        screen: stage.screen,
    };
    let save = |state: &SearchState| {
        let c = RefineCheckpoint {
            search,
            source_nodes: source.nodes().to_vec(),
            source_params: source.params().to_vec(),
            state: state.clone(),
        };
        checkpoint::write(&checkpoint_path, &c)
    };
    let mut write_error = None;
    let mut last_write = std::time::Instant::now();
    let mut after_step = |state: &SearchState| {
        // Every round's end; within a round, a coordinate on a slow plant (the lander's take
        // tens of seconds) but not each of a native plant's (milliseconds), which would spend
        // more time syncing files than searching.
        let due = last_write.elapsed().as_secs_f64() >= MID_ROUND_CHECKPOINT_SECONDS;
        if state.round.is_some() && !due {
            return Ok(());
        }
        last_write = std::time::Instant::now();
        save(state).map_err(|e| {
            let message = format!("{e:#}");
            write_error = Some(e);
            crate::error::Error::Checkpoint(message)
        })
    };
    let hooks = SearchHooks {
        after_step: &mut after_step,
        stop: &|| stop.reason().is_some(),
    };
    let starts = start_states(plant, seed, Stream::Selection, search.episodes);
    let end = crate::sim::failure::catch_plant_failure(|| {
        refine_from(plant, &loaded.policy, encoding, &starts, &options, from, hooks)
    })
    .map_err(anyhow::Error::new)?;
    if let Some(e) = write_error {
        return Err(e);
    }
    let r = match end.map_err(|e| anyhow::anyhow!("{}: {e}", trained_tree.display()))? {
        SearchEnd::Finished(r) => r,
        SearchEnd::Stopped(state) => {
            // The last state handed out, which the throttle may not have written.
            save(&state)?;
            let stopped = crate::store::stop::Stopped {
                dir: dir.to_path_buf(),
                iteration: state.rounds_done,
                signal: stop.reason().unwrap_or(1),
            };
            let line = stopped_in_refinement(&stopped, &state, stage);
            return Err(anyhow::Error::new(stopped).context(line));
        }
    };
    let finals = final_start_states(plant, seed, trained.episodes);
    let eval = crate::sim::failure::catch_plant_failure(|| evaluate(plant, &r.policy, encoding, &finals, 0.99))
        .map_err(anyhow::Error::new)?;
    let rounds_run = r.rounds;
    let report = RefineReport {
        search_before: r.before,
        search_after: r.after,
        final_before: trained.mean_return,
        final_after: eval.mean_return(),
        final_sem_after: eval.sem_return(),
        threshold_moves: r.threshold_moves,
        leaf_moves: r.leaf_moves,
        evaluations: r.evaluations,
        screen: options.screen_on(options.episodes),
    };
    write_refined(
        &tree,
        &loaded,
        &r.policy,
        TRAINED_TREE,
        &search,
        &report,
        trained.episodes,
        Some(rounds_run),
    )?;
    let summary = RunSummary {
        mean_return: eval.mean_return(),
        sem_return: eval.sem_return(),
        unpolished_mean_return: Some(trained.mean_return),
        returns: eval.returns.clone(),
        wall_seconds: trained.wall_seconds + clock.elapsed().as_secs_f64(),
        leaves: Some(r.policy.tree().n_leaves()),
        ..trained.clone()
    };
    let r = report;
    summary.write(dir)?;
    Ok(json!({
        "tree": tree, "route": route.name(), "trained_tree": trained_tree,
        "episodes": summary.episodes, "mean_return": summary.mean_return, "sem_return": summary.sem_return,
        "trained_mean_return": trained.mean_return,
        "selection_return_before": r.search_before, "selection_return_after": r.search_after,
        "threshold_moves": r.threshold_moves, "leaf_moves": r.leaf_moves, "evaluations": r.evaluations,
        "rounds_run": rounds_run,
        "wall_seconds": summary.wall_seconds, "target_return": summary.target_return,
    }))
}
