//! The commands of the newer training routes: `polish --thresholds` (reward-driven refinement
//! of a tree's thresholds and leaves, [`crate::algo::refine`]) and `train --algo viper`
//! (distillation of a neural teacher, [`crate::store::distill_run`]).

use crate::algo::distill::DistillConfig;
use crate::algo::refine::{RefineOptions, refine};
use crate::store::artifacts::{LoadedTree, read_policy};
use crate::store::distill_run;
use crate::store::stop::StopFlag;
use anyhow::{Context, Result};
use serde_json::json;
use std::path::{Path, PathBuf};

/// `dtpo-train polish --thresholds`: coordinate search over the thresholds and the leaves on
/// the selection start states of `seed`, at most `budget` trees evaluated; writes the tree with
/// the held-out evaluation (1000 final start states of `seed`) beside the search's figures.
pub fn refine_tree(tree: &Path, out: &Path, episodes: usize, seed: u64, rounds: usize, budget: usize) -> Result<()> {
    let out_dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let _lock = crate::store::lock::lock_if_run_dir(out_dir)?;
    let LoadedTree {
        policy,
        encoding,
        plant,
        doc,
    } = read_policy(tree)?;
    let options = RefineOptions {
        episodes,
        budget,
        rounds,
        leaves: true,
        final_episodes: 1000,
    };
    let (refined, r) = refine(plant.as_ref(), &policy, encoding, seed, &options)
        .map_err(|e| anyhow::anyhow!("{}: {e}", tree.display()))?;
    let mut training = doc.training.clone();
    training.insert(
        "refine".into(),
        json!({
            "source": tree.display().to_string(),
            "search_episodes": episodes, "search_seed": seed, "rounds": rounds, "budget": budget,
            "search_return_before": r.search_before, "search_return_after": r.search_after,
            "threshold_moves": r.threshold_moves, "leaf_moves": r.leaf_moves, "evaluations": r.evaluations,
        }),
    );
    training.insert(
        "final_evaluation".into(),
        json!({"episodes": 1000, "mean_return": r.final_after, "sem_return": r.final_sem_after, "seed": seed,
               "initial_states": format!("dtpo-train eval --seed {seed} --episodes 1000")}),
    );
    // The per-node sample counts were of the old thresholds.
    let new_doc = crate::store::artifacts::document(plant.as_ref(), &refined, encoding, &[], training);
    crate::store::artifacts::write_atomic(out, new_doc.to_json().as_bytes())
        .with_context(|| format!("{}", out.display()))?;
    println!(
        "{}",
        json!({"out": out.display().to_string(), "final_return_before": r.final_before, "final_return_after": r.final_after,
               "final_sem_after": r.final_sem_after, "search_return_before": r.search_before,
               "search_return_after": r.search_after, "threshold_moves": r.threshold_moves,
               "leaf_moves": r.leaf_moves, "evaluations": r.evaluations})
    );
    Ok(())
}

/// `dtpo-train train --algo viper`: a new distillation in `out` (with `teacher`, or a PPO
/// teacher trained in `out/teacher` first), or the one in `resume` continued; prints the
/// summary without the per-episode returns.
pub fn distill(
    config: Option<DistillConfig>,
    teacher: Option<PathBuf>,
    out: &Path,
    resume: bool,
    quiet: bool,
    stop: &StopFlag,
) -> Result<()> {
    let run = match (resume, config) {
        (true, _) | (false, None) => distill_run::resume(out)?,
        (false, Some(c)) => distill_run::start(c, teacher, out)?,
    };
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
    println!("{summary}");
    Ok(())
}
