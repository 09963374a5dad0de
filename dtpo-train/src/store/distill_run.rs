//! A distillation run on disk (`--algo viper`): `config.json` (the [`DistillConfig`] and the
//! teacher's directory), `metrics.csv` (one row per DAgger iteration), `distill-checkpoint.bin`
//! (after every iteration: the aggregated data set and the trees, so a killed run resumes to
//! the same tree), and at the end `tree.json` and `summary.json`.
//!
//! The teacher is an RPO/PPO run directory ([`crate::store::baseline_run`]): the one given
//! (`--teacher DIR`), or `DIR/teacher`, trained by [`run_to_end_or_stop`] first with CleanRL's
//! defaults for the plant (`ppo.py` on discrete actions, RPO for 1 M steps on a box) and its
//! tuned preset (the zoo's PPO on the landers), or the zoo's PPO ([`start_with_preset`],
//! `--teacher-preset zoo`), itself checkpointed and resumed like any baseline run. Or it is a tree (`--teacher TREE.json`, or a
//! run directory holding a `tree.json` and no neural checkpoint) on a plant with discrete
//! actions: the tree improved by rollouts ([`RolloutTeacher`]). Its bytes are copied into the run
//! as [`TEACHER_TREE`] before the first iteration, so a resumed run reads the same teacher
//! whatever happened to the original file. A teacher that is missing, was trained on another
//! plant, or whose checkpoint or tree does not read is an [`Error`] naming it.
//!
//! Like the other runs: the directory is locked by the value [`start`] and [`resume`] return,
//! the loop stops after a checkpoint when asked, and a failed plant is an error.

use crate::algo::baselines::{BaselineConfig, BaselinePreset, BaselineTrainer, Variant};
use crate::algo::distill::rollout::RolloutTeacher;
use crate::algo::distill::{BaselineTeacher, DistillCheckpoint, DistillConfig, DistillMetrics, Distiller, Teacher};
use crate::algo::refine::{RefineOptions, SearchEnd, SearchHooks, refine_from};
use crate::error::Error;
use crate::sim::failure::catch_plant_failure;
use crate::sim::plant::Plant;
use crate::sim::registry;
use crate::sim::rollout::{evaluate, final_start_states};
use crate::store::artifacts::{document, write_atomic};
use crate::store::layout::{RunKind, run_kind};
use crate::store::lock::{DirLock, Locked, claim_new_run_dir};
use crate::store::run::{CONFIG, METRICS, TREE};
use crate::store::stop::{StopFlag, Stopped};
use crate::store::summary::SUMMARY;
use anyhow::{Context, Result, bail};
use serde_json::json;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The resumable state of a distillation run.
pub const CHECKPOINT: &str = crate::store::layout::DISTILL_CHECKPOINT;
/// Where a teacher trained in the same command lives, inside the run directory.
pub const TEACHER: &str = "teacher";
/// The copy of a tree teacher, inside the run directory.
pub const TEACHER_TREE: &str = "teacher-tree.json";
/// The columns of `metrics.csv`.
pub const HEADER: &str = "iteration,samples,selection_return,agreement,driver_return";

/// A distillation and the teacher it imitates.
#[derive(Debug)]
pub struct DistillRun {
    /// The distillation.
    pub distiller: Distiller,
    /// The teacher's run directory (`None`: `DIR/teacher`, trained first).
    pub teacher: Option<PathBuf>,
    /// The hyperparameters of a teacher trained first (config.json's `teacher_preset`; absent
    /// in one written before it existed: the script's).
    pub teacher_preset: BaselinePreset,
}

/// The trained RPO/PPO teacher in `dir`, checked to be for `env_id`.
pub fn load_teacher(dir: &Path, env_id: &str) -> Result<BaselineTrainer, Error> {
    let d = dir.display();
    if !dir.is_dir() {
        return Err(Error::Checkpoint(format!("teacher {d}: no such directory")));
    }
    let path = dir.join(crate::store::layout::BASELINE_CHECKPOINT);
    let bytes = std::fs::read(&path).map_err(|e| {
        Error::Checkpoint(format!(
            "teacher {d}: not an RPO/PPO run directory ({}: {e})",
            crate::store::layout::BASELINE_CHECKPOINT
        ))
    })?;
    let cp = crate::store::baseline_run::decode_checkpoint(&bytes, &path)
        .map_err(|e| Error::Checkpoint(format!("teacher {d}: {e:#}")))?;
    if cp.config.env_id != env_id {
        return Err(Error::Plant(format!(
            "teacher {d}: trained on {}, not on {env_id}",
            cp.config.env_id
        )));
    }
    catch_plant_failure(|| BaselineTrainer::from_checkpoint(cp))
        .map_err(|f| Error::Plant(f.0))?
        .map_err(|e| Error::Checkpoint(format!("teacher {d}: {e}")))
}

/// The tree file a `--teacher` path names, if it names a tree rather than a neural run: a file,
/// or a directory with a `tree.json` and no RPO/PPO checkpoint.
pub fn teacher_tree_file(path: &Path) -> Option<PathBuf> {
    if path.is_file() {
        return Some(path.to_path_buf());
    }
    let neural = path.join(crate::store::layout::BASELINE_CHECKPOINT).exists();
    (path.is_dir() && !neural && path.join(TREE).is_file()).then(|| path.join(TREE))
}

/// The tree teacher in the file `path`, checked to be a tree for `plant` with discrete actions.
pub fn load_tree_teacher(path: &Path, plant: &dyn Plant) -> Result<RolloutTeacher, Error> {
    let p = path.display();
    let bytes = std::fs::read(path).map_err(|e| Error::Checkpoint(format!("teacher {p}: {e}")))?;
    let doc = dtpo_core::format::read_tree_json(&bytes, dtpo_core::format::ReadOptions::default())
        .map_err(|e| Error::Checkpoint(format!("teacher {p}: {e}")))?;
    if doc.env != plant.id() {
        return Err(Error::Plant(format!(
            "teacher {p}: a tree for {}, not for {}",
            doc.env,
            plant.id()
        )));
    }
    let loaded = crate::store::artifacts::read_policy_for(path, doc, plant.clone_box())
        .map_err(|e| Error::Checkpoint(format!("teacher {e:#}")))?;
    if loaded.encoding.is_some() {
        return Err(Error::Plant(format!(
            "teacher {p}: a tree on fixed-point inputs cannot teach (its rollouts would see other observations than its own)"
        )));
    }
    RolloutTeacher::new(plant, loaded.policy).map_err(|e| Error::Plant(format!("teacher {p}: {e}")))
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn save_checkpoint(dir: &Path, cp: &DistillCheckpoint) -> Result<()> {
    let bytes = crate::store::checkpoint_file::encode(cp).context("encoding the checkpoint")?;
    let path = dir.join(CHECKPOINT);
    write_atomic(&path, &bytes).map_err(io(&path))?;
    Ok(())
}

/// Starts a distillation in `dir` (which must hold no run) on the registered plant
/// `config.env_id`; a given teacher is checked before anything is written. A teacher trained
/// first gets the script's preset ([`start_with_preset`] picks another).
pub fn start(config: DistillConfig, teacher: Option<PathBuf>, dir: &Path) -> Result<Locked<DistillRun>> {
    start_with_preset(config, teacher, BaselinePreset::Script, dir)
}

/// [`start`], a teacher trained first with `preset`'s hyperparameters (checked to exist for
/// the plant before anything is written).
pub fn start_with_preset(
    config: DistillConfig,
    teacher: Option<PathBuf>,
    teacher_preset: BaselinePreset,
    dir: &Path,
) -> Result<Locked<DistillRun>> {
    let tree_teacher = teacher.as_deref().and_then(teacher_tree_file);
    let (distiller, lock) = claim_new_run_dir(dir, || {
        let plant = registry::make(&config.env_id)?;
        match (&teacher, &tree_teacher) {
            (_, Some(tree)) => drop(load_tree_teacher(tree, plant.as_ref())?),
            (Some(t), None) => drop(load_teacher(t, &config.env_id)?),
            (None, None) => drop(BaselineConfig::for_plant_preset(
                config.teacher_algo,
                plant.as_ref(),
                teacher_preset,
            )?),
        }
        Ok(Distiller::new(config, plant)?)
    })?
    .into_parts();
    if let Some(tree) = &tree_teacher {
        crate::store::artifacts::copy_atomic(tree, &dir.join(TEACHER_TREE))?;
    }
    let teacher = teacher.map(|t| std::path::absolute(&t).unwrap_or(t));
    let kind = if tree_teacher.is_some() { "rollout" } else { "neural" };
    let mut cfg = json!({"algo": "viper", "distill": distiller.config(), "teacher": teacher, "teacher_kind": kind});
    if teacher_preset != BaselinePreset::Script {
        cfg["teacher_preset"] = json!(teacher_preset);
    }
    write_atomic(
        &dir.join(CONFIG),
        (serde_json::to_string_pretty(&cfg)? + "\n").as_bytes(),
    )
    .map_err(io(&dir.join(CONFIG)))?;
    write_atomic(&dir.join(METRICS), format!("{HEADER}\n").as_bytes()).map_err(io(&dir.join(METRICS)))?;
    save_checkpoint(dir, distiller.checkpoint())?;
    Ok(Locked::new(
        DistillRun {
            distiller,
            teacher,
            teacher_preset,
        },
        lock,
    ))
}

/// Reopens the distillation in `dir`; metrics rows after the checkpoint are dropped.
pub fn resume(dir: &Path) -> Result<Locked<DistillRun>> {
    let path = dir.join(CHECKPOINT);
    if run_kind(dir) != Some(RunKind::Distill) {
        bail!("{}: holds no distillation run", dir.display());
    }
    let lock = DirLock::acquire(dir)?;
    let bytes = std::fs::read(&path).map_err(io(&path))?;
    let cp: DistillCheckpoint = crate::store::checkpoint_file::decode(&bytes, &path)?;
    let text = std::fs::read_to_string(dir.join(CONFIG)).map_err(io(&dir.join(CONFIG)))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not valid JSON", dir.join(CONFIG).display()))?;
    if v.get("distill") != Some(&serde_json::to_value(&cp.config)?) {
        bail!(
            "{}: the checkpoint is not of the run config.json describes",
            path.display()
        );
    }
    let teacher = v.get("teacher").and_then(|t| t.as_str()).map(PathBuf::from);
    let teacher_preset = match v.get("teacher_preset") {
        None => BaselinePreset::Script,
        Some(p) => serde_json::from_value(p.clone())
            .with_context(|| format!("{}: teacher_preset {p}", dir.join(CONFIG).display()))?,
    };
    let plant = registry::make(&cp.config.env_id)?;
    let rows = cp.iteration;
    let distiller = Distiller::from_checkpoint(cp, plant).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let metrics = dir.join(METRICS);
    let text = std::fs::read_to_string(&metrics).map_err(io(&metrics))?;
    let kept: String = text
        .lines()
        .enumerate()
        .filter(|(i, l)| {
            *i == 0
                || l.split(',')
                    .next()
                    .and_then(|v| v.parse::<usize>().ok())
                    .is_some_and(|it| it < rows)
        })
        .map(|(_, l)| format!("{l}\n"))
        .collect();
    write_atomic(&metrics, kept.as_bytes()).map_err(io(&metrics))?;
    Ok(Locked::new(
        DistillRun {
            distiller,
            teacher,
            teacher_preset,
        },
        lock,
    ))
}

/// Trains (or finishes) the teacher in `dir/teacher` with `preset`'s hyperparameters for the
/// plant ([`BaselineConfig::for_plant_preset`]: the script's defaults and the plant's tuned
/// preset, or the zoo's), and evaluates it on the same held-out episodes as the tree.
fn train_teacher(dir: &Path, config: &DistillConfig, preset: BaselinePreset, stop: &StopFlag) -> Result<PathBuf> {
    let tdir = dir.join(TEACHER);
    if tdir.join(SUMMARY).is_file() {
        return Ok(tdir);
    }
    let trainer = if run_kind(&tdir).is_some() {
        crate::store::baseline_run::resume(&tdir)?
    } else {
        let plant = registry::make(&config.env_id)?;
        let mut c = BaselineConfig::for_plant_preset(config.teacher_algo, plant.as_ref(), preset)?;
        c.seed = config.seed;
        if config.teacher_algo == Variant::Rpo {
            c.total_timesteps = 1_000_000;
        }
        if let Some(t) = config.teacher_timesteps {
            c.total_timesteps = t;
        }
        crate::store::baseline_run::start(c, &tdir)?
    };
    // The teacher's final evaluation is the tree's protocol (the seed's held-out start states,
    // `evaluation_rollouts` of them), so the two figures compare; in-training ones every 10.
    let every = 10;
    crate::store::baseline_run::run_to_end_every_or_stop(
        trainer,
        &tdir,
        config.evaluation_rollouts,
        every,
        &mut |_, _| {},
        stop,
    )?;
    Ok(tdir)
}

/// Runs the distillation to the end (training its teacher first when none was given), then
/// refines the selected tree when asked, evaluates it on the final start states and writes
/// tree.json and summary.json (a [`crate::store::summary::RunSummary`]; `wall_seconds` is this
/// process's, the teacher's is in its own directory). Ends with [`Stopped`] after an
/// iteration's checkpoint once `stop` is set. Returns the summary with the selection, the
/// refinement and the teacher beside it.
pub fn run_to_end_or_stop(
    run: Locked<DistillRun>,
    dir: &Path,
    progress: &mut dyn FnMut(&DistillMetrics),
    stop: &StopFlag,
) -> Result<serde_json::Value> {
    let (run, _lock) = run.into_parts();
    catch_plant_failure(|| run_locked(run, dir, progress, stop))?
}

fn run_locked(
    run: DistillRun,
    dir: &Path,
    progress: &mut dyn FnMut(&DistillMetrics),
    stop: &StopFlag,
) -> Result<serde_json::Value> {
    let DistillRun {
        mut distiller,
        teacher,
        teacher_preset,
    } = run;
    let clock = std::time::Instant::now();
    let cfg = distiller.config().clone();
    let tree_file = dir.join(TEACHER_TREE);
    let (teacher_dir, trainer, mut rollout) = if tree_file.is_file() {
        let t = load_tree_teacher(&tree_file, distiller.plant())?;
        (teacher.unwrap_or_else(|| tree_file.clone()), None, Some(t))
    } else {
        let teacher_dir = match teacher {
            Some(t) => t,
            None => train_teacher(dir, &cfg, teacher_preset, stop)?,
        };
        let trainer = load_teacher(&teacher_dir, &cfg.env_id)?;
        (teacher_dir, Some(trainer), None)
    };
    let mut neural = trainer.as_ref().map(BaselineTeacher::new);
    let teacher: &mut dyn Teacher = match (&mut rollout, &mut neural) {
        (Some(r), _) => r,
        (None, Some(n)) => n,
        (None, None) => unreachable!("a distillation has a tree or a neural teacher"),
    };
    let mut metrics = std::fs::OpenOptions::new()
        .append(true)
        .open(dir.join(METRICS))
        .map_err(io(&dir.join(METRICS)))?;
    while let Some(m) = distiller.step(teacher) {
        writeln!(
            metrics,
            "{},{},{},{},{}",
            m.iteration,
            m.samples,
            m.selection_return,
            m.agreement,
            m.driver_return.map_or(String::new(), |v| v.to_string())
        )?;
        metrics.flush()?;
        save_checkpoint(dir, distiller.checkpoint())?;
        progress(&m);
        if let Some(signal) = stop.reason() {
            return Err(Stopped {
                dir: dir.to_path_buf(),
                iteration: distiller.iteration(),
                signal,
            }
            .into());
        }
    }
    let (best, samples, score, best_iteration) = distiller.best().context("a finished distillation has a tree")?;
    let plant = distiller.plant();
    let (policy, refined) = if cfg.refine_budget > 0 {
        let options = RefineOptions {
            episodes: cfg.eval_episodes,
            budget: cfg.refine_budget,
            ..RefineOptions::default()
        };
        // A signal mid-search stops the run at its last iteration's checkpoint: the refinement
        // (a pure function of the selected tree) runs again on resume.
        let hooks = SearchHooks {
            after_step: &mut |_| Ok(()),
            stop: &|| stop.reason().is_some(),
        };
        let r = match refine_from(plant, &best, None, distiller.selection(), &options, None, hooks)? {
            SearchEnd::Finished(r) => r,
            SearchEnd::Stopped(_) => {
                return Err(Stopped {
                    dir: dir.to_path_buf(),
                    iteration: distiller.iteration(),
                    signal: stop.reason().unwrap_or(1),
                }
                .into());
            }
        };
        let note = json!({"budget": cfg.refine_budget, "selection_return_before": r.before,
                          "selection_return_after": r.after, "threshold_moves": r.threshold_moves,
                          "leaf_moves": r.leaf_moves, "evaluations": r.evaluations});
        (r.policy, Some(note))
    } else {
        (best, None)
    };
    let finals = final_start_states(plant, cfg.seed, cfg.evaluation_rollouts);
    let eval = evaluate(plant, &policy, None, &finals, 0.99);
    let teacher_note = if rollout.is_some() {
        // The tree's own held-out figure, where its tree.json records one.
        let tree: Option<serde_json::Value> = std::fs::read_to_string(&tree_file)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok());
        let final_return = tree
            .as_ref()
            .and_then(|t| t.pointer("/training/final_evaluation/mean_return").cloned());
        json!({"dir": teacher_dir, "algo": "rollout", "tree": TEACHER_TREE, "tree_mean_return": final_return})
    } else {
        let teacher_summary: Option<serde_json::Value> = std::fs::read_to_string(teacher_dir.join(SUMMARY))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok());
        json!({
            "dir": teacher_dir,
            "algo": teacher_summary.as_ref().and_then(|s| s.get("algo").cloned()),
            "mean_return": teacher_summary.as_ref().and_then(|s| s.get("mean_return").cloned()),
            "wall_seconds": teacher_summary.as_ref().and_then(|s| s.get("wall_seconds").cloned()),
        })
    };
    let seed = cfg.seed;
    let final_evaluation = json!({
        "episodes": cfg.evaluation_rollouts, "mean_return": eval.mean_return(), "sem_return": eval.sem_return(),
        "initial_states": format!("dtpo-train eval --seed {seed} --episodes {}", cfg.evaluation_rollouts), "seed": seed,
    });
    let mut training = serde_json::Map::new();
    training.insert("algorithm".into(), json!("viper"));
    training.insert("seed".into(), json!(seed));
    training.insert("distillation".into(), serde_json::to_value(&cfg)?);
    training.insert("teacher".into(), teacher_note.clone());
    training.insert("best_iteration".into(), json!(best_iteration));
    training.insert("best_selection_return".into(), json!(score));
    if let Some(r) = &refined {
        training.insert("refine".into(), r.clone());
    }
    training.insert("final_evaluation".into(), final_evaluation);
    let samples = if refined.is_some() { Vec::new() } else { samples };
    let doc = document(plant, &policy, None, &samples, training);
    write_atomic(&dir.join(TREE), doc.to_json().as_bytes()).map_err(io(&dir.join(TREE)))?;
    let unrefined = match &refined {
        Some(_) => {
            let (before, ..) = distiller.best().context("a finished distillation has a tree")?;
            evaluate(plant, &before, None, &finals, 0.99).mean_return()
        }
        None => eval.mean_return(),
    };
    let summary = crate::store::summary::RunSummary {
        algo: "viper".into(),
        seed,
        env: cfg.env_id.clone(),
        episodes: cfg.evaluation_rollouts,
        mean_return: eval.mean_return(),
        sem_return: eval.sem_return(),
        unpolished_mean_return: Some(unrefined),
        returns: eval.returns.clone(),
        iterations: distiller.iteration(),
        timesteps: (distiller.iteration() * cfg.steps_per_iteration) as u64,
        wall_seconds: clock.elapsed().as_secs_f64(),
        target_return: registry::target_return(plant),
        first_reach_target: None,
        first_training_ma20_reach: None,
        leaves: Some(policy.tree().n_leaves()),
        num_discrete_actions: plant.action_space().n().map(|n| n as usize),
    };
    summary.write(dir)?;
    let mut summary = serde_json::to_value(&summary)?;
    if let Some(m) = summary.as_object_mut() {
        m.insert("best_iteration".into(), json!(best_iteration));
        m.insert("best_selection_return".into(), json!(score));
        m.insert("refine".into(), json!(refined));
        m.insert("teacher".into(), teacher_note);
    }
    Ok(summary)
}

#[cfg(test)]
mod tests;
