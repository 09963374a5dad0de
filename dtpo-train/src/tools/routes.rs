//! The commands of the newer training routes: `polish --thresholds` (reward-driven refinement
//! of a tree's thresholds and leaves, [`crate::algo::refine`]) and `train --algo viper`
//! (distillation of a neural teacher, [`crate::store::distill_run`]).

use crate::algo::distill::DistillConfig;
use crate::algo::refine::{RefineOptions, RefineReport, refine};
use crate::tools::commands::{FinalEvaluation, TuneInput, tune_input, tuned_line, write_tuned};
use crate::store::distill_run;
use crate::store::stop::StopFlag;
use anyhow::Result;
use serde_json::json;
use std::path::{Path, PathBuf};

/// `dtpo-train polish --thresholds`: coordinate search over the thresholds and the leaves on
/// the selection start states of `seed`, at most `budget` trees evaluated; writes the tree with
/// the held-out evaluation (1000 final start states of `seed`) beside the search's figures.
pub fn refine_tree(tree: &Path, out: &Path, episodes: usize, seed: u64, rounds: usize, budget: usize) -> Result<()> {
    let search = Search {
        episodes,
        seed,
        rounds,
        budget,
    };
    let (r, _) = refine_file(tree, &tree.display().to_string(), out, &search, 1000)?;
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
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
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
/// evaluation on `final_episodes` final start states; returns the report and the refined policy.
pub(crate) fn refine_file(
    tree: &Path,
    source: &str,
    out: &Path,
    search: &Search,
    final_episodes: usize,
) -> Result<(RefineReport, crate::sim::policy::Policy)> {
    let TuneInput { loaded, lock: _lock } = tune_input(tree, out)?;
    let &Search {
        episodes,
        seed,
        rounds,
        budget,
    } = search;
    let options = RefineOptions {
        episodes,
        budget,
        rounds,
        leaves: true,
        final_episodes,
    };
    let (refined, r) = refine(loaded.plant.as_ref(), &loaded.policy, loaded.encoding, seed, &options)
        .map_err(|e| anyhow::anyhow!("{}: {e}", tree.display()))?;
    let note = json!({
        "source": source,
        "search_episodes": episodes, "search_seed": seed, "rounds": rounds, "budget": budget,
        "search_return_before": r.search_before, "search_return_after": r.search_after,
        "threshold_moves": r.threshold_moves, "leaf_moves": r.leaf_moves, "evaluations": r.evaluations,
    });
    let eval = FinalEvaluation {
        episodes: final_episodes,
        seed,
        mean_return: r.final_after,
        sem_return: r.final_sem_after,
    };
    // The per-node sample counts were of the old thresholds.
    write_tuned(out, &loaded, &refined, &[], ("refine", note), eval)?;
    Ok((r, refined))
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
