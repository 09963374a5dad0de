//! Trains a DTPO-c tree on the planar arm with dtpo-train's library API, writes the run
//! directory, compiles the tree with dtpo-codegen, and prints the final evaluation beside a
//! zero-torque baseline on the same start states.
//!
//! `planar-arm [--resume] [DIR]` (default `runs/planar-arm`): `--resume` continues a run that
//! was stopped, from its checkpoint.
//!
//! `planar-arm fly [--qemu MACHINE] [--episodes N] FIRMWARE [TREE]`: flies the arm's freestanding
//! firmware (`src/bin/firmware.rs`; with `--qemu`, a Cortex-M firmware's ELF in that QEMU machine,
//! over its UART) in the emulated control loop on the N (20) start states of seed 1, and checks
//! every return against the evaluation of TREE (default: the checked-in `tree.json`, the
//! firmware's policy).

use anyhow::{Context, Result, bail};
use dtpo_codegen::{ObsBounds, Options, generate_file};
use dtpo_core::env::Env;
use dtpo_core::format::{ReadOptions, read_tree_json};
use dtpo_train::algo::dtpo::{IterationMetrics, Trainer};
use dtpo_train::config::{Algo, Preset, TrainConfig};
use dtpo_train::sim::plant::{EnvPlant, Plant};
use dtpo_train::sim::rollout;
use dtpo_train::sim::rollout::final_start_states;
use dtpo_train::store::run;
use planar_arm_example::arm::PlanarArm;
use planar_arm_example::spec;
use std::path::{Path, PathBuf};

/// The run this binary makes by default (the README's figures and the checked-in tree.json).
fn config() -> TrainConfig {
    // The preset for a plant outside dtpo's registry: a 16-leaf tree, iterations of 10 000
    // steps, 20 selection episodes, 1 000 final episodes. Its 500 iterations are more than the
    // arm needs: measured, 100 reach −27 in 6 s, 500 −28 in 25 s (the σ schedule decays over
    // the last quarter of either budget).
    let mut c = dtpo_train::sim::registry::config_for(PlanarArm::ID, Preset::Default, Algo::DtpoC);
    c.max_iterations = 100;
    c
}

fn plant() -> Box<dyn Plant> {
    EnvPlant::boxed(PlanarArm::default())
}

/// The code of `tree` (a tree.json file), laid out over the arm's observation box.
fn compile(tree: &Path) -> Result<String> {
    let bytes = std::fs::read(tree).with_context(|| format!("{}", tree.display()))?;
    let bounds = spec::OBS_LOW
        .iter()
        .zip(&spec::OBS_HIGH)
        .map(|(l, h)| (*l, *h))
        .collect();
    let options = Options {
        obs_bounds: Some(ObsBounds::new(bounds)?),
        ..Options::default()
    };
    Ok(generate_file(&tree.display().to_string(), &bytes, &options)?)
}

/// `planar-arm fly [--qemu MACHINE] [--episodes N] FIRMWARE [TREE]`.
fn fly(transport: &dtpo_train::sim::hil::Transport, episodes: usize, firmware: &Path, tree: &Path) -> Result<()> {
    let doc = read_tree_json(
        &std::fs::read(tree).with_context(|| format!("{}", tree.display()))?,
        ReadOptions::default(),
    )?;
    let dtpo_core::format::TreeActions::Continuous { low, high } = doc.action else {
        bail!("{}: not a continuous tree", tree.display())
    };
    let policy = dtpo_train::sim::policy::Policy::Continuous {
        tree: doc.tree,
        low,
        high,
    };
    let plant = plant();
    let starts = final_start_states(plant.as_ref(), 1, episodes);
    let eval = rollout::evaluate(plant.as_ref(), &policy, None, &starts, 0.99);
    let flight = dtpo_train::sim::hil::fly_over(transport, firmware, plant.as_ref(), &starts, None)?;
    let same = eval
        .returns
        .iter()
        .map(|r| r.to_bits())
        .eq(flight.returns.iter().map(|r| r.to_bits()));
    let mean = flight.returns.iter().sum::<f64>() / flight.returns.len() as f64;
    println!(
        "flew {} episodes ({} steps, {} measurements and {} torques per frame): mean return {mean:.2}, \
         eval {:.2}, bit for bit: {same}; safe answers {}, firmware errors {}",
        flight.returns.len(),
        flight.steps,
        plant.measurement_dim(),
        plant.action_space().dim(),
        eval.mean_return(),
        flight.safe_answers,
        flight.firmware_errors
    );
    if !same {
        bail!("the firmware's returns differ from the evaluation's");
    }
    Ok(())
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if let Some((cmd, rest)) = args.split_first()
        && cmd == "fly"
    {
        let usage = "usage: planar-arm fly [--qemu MACHINE] [--episodes N] FIRMWARE [TREE]";
        let (mut transport, mut episodes, mut rest) = (dtpo_train::sim::hil::Transport::Process, 20, rest);
        loop {
            match rest {
                [flag, machine, more @ ..] if flag == "--qemu" => {
                    transport = dtpo_train::sim::hil::Transport::Qemu {
                        machine: machine.clone(),
                    };
                    rest = more;
                }
                [flag, n, more @ ..] if flag == "--episodes" => {
                    episodes = n.parse().with_context(|| format!("--episodes {n}"))?;
                    rest = more;
                }
                _ => break,
            }
        }
        let [firmware, tree @ ..] = rest else { bail!("{usage}") };
        let default_tree = Path::new(env!("CARGO_MANIFEST_DIR")).join("tree.json");
        return fly(
            &transport,
            episodes,
            Path::new(firmware),
            tree.first().map_or(default_tree.as_path(), Path::new),
        );
    }
    let mut resume = false;
    let mut dir = PathBuf::from("runs/planar-arm");
    for arg in std::env::args().skip(1) {
        match arg.as_str() {
            "--resume" => resume = true,
            a if a.starts_with('-') => bail!("unknown option {a:?}; usage: planar-arm [--resume] [DIR]"),
            a => dir = PathBuf::from(a),
        }
    }
    let trainer = if resume {
        run::resume_with_plant(&dir, plant())?
    } else {
        run::start_with_plant(config(), plant(), &dir)?
    };
    let cfg = trainer.config().clone();
    let total = cfg.max_iterations;
    // Progress through the callback: a line per in-training evaluation.
    let mut report = |t: &Trainer, m: &IterationMetrics| {
        if let Some(ret) = m.eval_return {
            println!(
                "iteration {:>4}/{total}  {:>8} steps  {:>6.1} s  return {ret:>8.2}  leaves {}",
                m.iteration + 1,
                m.timesteps,
                m.wall_seconds,
                t.policy().tree().n_leaves()
            );
        }
    };
    let summary = run::run_to_end(trainer, &dir, &mut report)?;

    let tree = dir.join(run::TREE);
    let code = compile(&tree)?;
    let policy = dir.join("policy.rs");
    std::fs::write(&policy, code).with_context(|| format!("{}", policy.display()))?;

    // The same start states as the final evaluation, flown with both torques at zero (which is
    // also what the initial single-leaf tree, μ = 0, does).
    let plant = plant();
    let starts = final_start_states(plant.as_ref(), cfg.seed, summary.episodes);
    let zero = rollout::evaluate_with(plant.as_ref(), &starts, cfg.gamma, |_, action| action.fill(0.0));
    let doc = read_tree_json(&std::fs::read(&tree)?, ReadOptions::default())?;
    let leaves = doc.tree.n_leaves();
    println!(
        "tree ({leaves} leaves): return {:.2} ± {:.2} over {} episodes; zero torque: {:.2} ± {:.2}; \
         {} iterations, {} steps, {:.1} s",
        summary.mean_return,
        summary.sem_return,
        summary.episodes,
        zero.mean_return(),
        zero.sem_return(),
        summary.iterations,
        summary.timesteps,
        summary.wall_seconds
    );
    println!("wrote {} and {}", tree.display(), policy.display());
    Ok(())
}
