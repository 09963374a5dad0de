//! The named plants of the command line (`--env`, `dtpo-train envs`), and what the tools need to
//! know of each beyond its `Env`: the return that counts as reaching the goal.

use crate::config::{Algo, Preset, TrainConfig};
use crate::error::Error;
use crate::sim::plant::{EnvPlant, Plant};
use dtpo_core::env::ActionSpace;
use dtpo_core::env::{Acrobot, CartPole, MountainCar, MountainCarContinuous, Pendulum};

/// A plant the command line knows by name.
#[derive(Clone, Copy, Debug)]
pub struct Registered {
    /// The id, as `--env` and tree.json `env` spell it.
    pub id: &'static str,
    /// A fresh plant.
    pub make: fn() -> Box<dyn Plant>,
    /// The return the "first reach" columns measure: gymnasium's solve threshold, or for
    /// Pendulum-v1 (which has none) the paper's −200.
    pub target_return: f64,
    /// One line for `dtpo-train envs`.
    pub summary: &'static str,
    /// The plant's adjustments to the `default` and `best` presets (applied after the preset).
    pub tune: fn(&mut TrainConfig, Preset),
}

impl Registered {
    /// `preset` for this plant: the preset's values, then the plant's own adjustments (episode
    /// lengths, budgets, γ) for `default` and `best`. `paper` stays the reference's settings on
    /// any plant.
    pub fn config(&self, preset: Preset, algo: Algo) -> TrainConfig {
        let mut c = TrainConfig::preset(preset, algo);
        c.env_id = self.id.to_owned();
        if preset != Preset::Paper {
            (self.tune)(&mut c, preset);
        }
        c
    }

    /// The tree algorithm for the plant's actions (see [`tree_algo_for`]).
    pub fn natural_algo(&self) -> Algo {
        tree_algo_for(&(self.make)().action_space())
    }
}

/// `preset` for the plant with id `id`, registered or not: a registered plant gets
/// [`Registered::config`]'s adjustments; any other plant (the caller's own `Env`) gets those of
/// the classic-control plants under `default` and `best` (a 16-leaf tree, 20 selection episodes,
/// 500 or 300 iterations), which suit episodes of a few hundred steps; `paper` stays the
/// reference's settings. Set any field afterwards.
///
/// A bridged id (`gym:ID`) whose gymnasium id is registered natively gets the native plant's
/// adjustments, so the two runs differ only in who steps the plant; LunarLander gets its own
/// ([`bridged_tune`]).
pub fn config_for(id: &str, preset: Preset, algo: Algo) -> TrainConfig {
    if let Ok(plant) = lookup(id) {
        return plant.config(preset, algo);
    }
    if let Some(native) = native_of(id) {
        let mut c = native.config(preset, algo);
        c.env_id = id.to_owned();
        return c;
    }
    let mut c = TrainConfig::preset(preset, algo);
    c.env_id = id.to_owned();
    if preset != Preset::Paper {
        bridged_tune(id).unwrap_or(classic_control_tune)(&mut c, preset);
    }
    c
}

/// The tree algorithm for an action space: DTPO-c on a box, DTPO on discrete actions.
pub fn tree_algo_for(actions: &ActionSpace<Vec<f32>>) -> Algo {
    match actions {
        ActionSpace::Box { .. } => Algo::DtpoC,
        ActionSpace::Discrete(_) => Algo::Dtpo,
    }
}

/// The presets as measured on Pendulum-v1 (README, "Beyond the paper").
fn pendulum_tune(_: &mut TrainConfig, _: Preset) {}

/// What every plant but Pendulum starts from: a 16-leaf tree, 20 selection episodes (their
/// episodes run to 500 or 999 steps, or end early), 300 iterations under `best`. Also what
/// [`config_for`] applies to a plant that is not registered.
fn classic_control_tune(c: &mut TrainConfig, preset: Preset) {
    c.max_leaf_nodes = 16;
    c.max_iterations = if preset == Preset::Best { 300 } else { 500 };
    c.eval_episodes = 20;
}

/// CartPole is solved within 30 iterations (seed 1: 500 from 210 k steps on); 100 leave margin.
fn cartpole_tune(c: &mut TrainConfig, preset: Preset) {
    classic_control_tune(c, preset);
    if preset == Preset::Best {
        c.max_iterations = 100;
    }
}

/// MountainCar's reward is −1 until the flag: with `best`'s η = 0.5 the trees stalled at −116…−156
/// after 300 iterations (seeds 1–2); η = 1 and 600 iterations reach −103…−108.
fn mountain_car_tune(c: &mut TrainConfig, preset: Preset) {
    classic_control_tune(c, preset);
    if preset == Preset::Best {
        c.learning_rate = 1.0;
        c.max_iterations = 600;
    }
}

const PLANTS: &[Registered] = &[
    Registered {
        id: "Pendulum-v1",
        make: || EnvPlant::boxed(Pendulum::default()),
        target_return: -200.0,
        summary: "swing up and balance a pendulum with a bounded torque",
        tune: pendulum_tune,
    },
    Registered {
        id: "CartPole-v1",
        make: || EnvPlant::boxed(CartPole::default()),
        target_return: 475.0,
        summary: "keep a pole upright on a cart pushed left or right",
        tune: cartpole_tune,
    },
    Registered {
        id: "Acrobot-v1",
        make: || EnvPlant::boxed(Acrobot::default()),
        target_return: -100.0,
        summary: "swing a two-link arm's tip above a line with a torque of -1, 0 or +1 on the elbow",
        tune: classic_control_tune,
    },
    Registered {
        id: "MountainCar-v0",
        make: || EnvPlant::boxed(MountainCar::default()),
        target_return: -110.0,
        summary: "drive an underpowered car up a hill by rocking (push left, none, right)",
        tune: mountain_car_tune,
    },
    Registered {
        id: "MountainCarContinuous-v0",
        make: || EnvPlant::boxed(MountainCarContinuous::default()),
        target_return: 90.0,
        summary: "the mountain car with a continuous force and a penalty on its square",
        tune: classic_control_tune,
    },
];

/// Every plant the command line knows, in `dtpo-train envs` order.
pub fn registered() -> &'static [Registered] {
    PLANTS
}

/// The plant registered as `id`.
pub fn lookup(id: &str) -> Result<&'static Registered, Error> {
    PLANTS.iter().find(|p| p.id == id).ok_or_else(|| {
        let known: Vec<&str> = PLANTS.iter().map(|p| p.id).collect();
        Error::Plant(format!("unknown environment {id:?}; known: {}", known.join(", ")))
    })
}

/// A fresh plant registered as `id`, or for `gym:ID` a gymnasium environment stepped by the
/// bridge ([`crate::sim::gym`]; the error says why it cannot start: no Python, no gymnasium, an
/// unknown id, an unsupported space).
pub fn make(id: &str) -> Result<Box<dyn Plant>, Error> {
    if crate::sim::gym::gym_id(id).is_some() {
        let native = native_of(id).map(|p| (p.make)().features());
        return crate::sim::gym::GymPlant::boxed(id, native).map_err(|e| Error::Plant(format!("{id}: {e}")));
    }
    lookup(id).map(|p| (p.make)())
}

/// The registered plant a bridged id steps in Python (`gym:CartPole-v1` → CartPole-v1), so that
/// the bridged run gets the native plant's preset and target and differs only in who steps it.
pub fn native_of(id: &str) -> Option<&'static Registered> {
    crate::sim::gym::gym_id(id).and_then(|g| lookup(g).ok())
}

/// The preset adjustments of a bridged plant that has no native port: LunarLander, whose
/// episodes run up to 1000 steps and which the issue asks for with at most 32 leaves. `None`
/// for any other id (they get the classic-control adjustments, as a user's own plant does).
pub fn bridged_tune(id: &str) -> Option<fn(&mut TrainConfig, Preset)> {
    match crate::sim::gym::gym_id(id)? {
        "LunarLander-v3" => Some(lunar_lander_discrete_tune),
        "LunarLanderContinuous-v3" => Some(lunar_lander_tune),
        _ => None,
    }
}

/// LunarLander (bridged): 32 leaves; 16 environments per rollout, so that each message to the
/// bridge carries 16 steps; 20 selection episodes; a budget of 150 iterations × 10 000 steps;
/// no polish (each of its hundreds of evaluations would be 200 episodes of up to 1000 bridged
/// steps: about an hour).
fn lunar_lander_tune(c: &mut TrainConfig, preset: Preset) {
    classic_control_tune(c, preset);
    c.max_leaf_nodes = 32;
    c.num_envs = 16;
    c.polish_episodes = 0;
    if preset == Preset::Best {
        c.max_iterations = 150;
    }
}

/// The discrete lander: [`lunar_lander_tune`] with 300 iterations instead of 150. Its
/// selection return was still climbing at 150 (docs/results.md, "LunarLander"); at 300, seed 1's
/// best iterate came at 230 (held-out −75.8 → 28.1) and seeds 2 and 3 kept their earlier ones.
/// (DTPO on discrete actions has no schedule tied to the run's length, so the first 150
/// iterations are the 150-iteration run's.)
fn lunar_lander_discrete_tune(c: &mut TrainConfig, preset: Preset) {
    lunar_lander_tune(c, preset);
    if preset == Preset::Best {
        c.max_iterations = 300;
    }
}

/// The return that counts as reaching the goal on `plant`: the registry's (a bridged plant's
/// native twin's), else gymnasium's threshold the plant declares.
pub fn target_return(plant: &dyn Plant) -> Option<f64> {
    let id = plant.id();
    lookup(&id)
        .ok()
        .or_else(|| native_of(&id))
        .map(|p| p.target_return)
        .or_else(|| plant.reward_threshold())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_registered_plant_is_made_under_its_own_id() {
        for p in registered() {
            let plant = (p.make)();
            assert_eq!(plant.id(), p.id);
            assert_eq!(plant.features().len(), plant.obs_dim());
            assert_eq!(target_return(plant.as_ref()), Some(p.target_return));
        }
        let e = make("CartPole-v0").err().unwrap().to_string();
        assert!(
            e.contains("unknown environment \"CartPole-v0\"") && e.contains("Pendulum-v1"),
            "{e}"
        );
    }

    #[test]
    fn the_landers_get_32_leaves_16_environments_and_their_measured_lengths() {
        for (id, iterations) in [("gym:LunarLander-v3", 300), ("gym:LunarLanderContinuous-v3", 150)] {
            let mut c = TrainConfig::preset(Preset::Best, Algo::Dtpo);
            bridged_tune(id).expect("a lander has its adjustments")(&mut c, Preset::Best);
            assert_eq!(
                (c.max_leaf_nodes, c.num_envs, c.polish_episodes, c.max_iterations),
                (32, 16, 0, iterations),
                "{id}"
            );
        }
        assert!(bridged_tune("gym:Acrobot-v1").is_none());
    }

    #[test]
    fn a_plant_outside_the_registry_gets_the_classic_control_adjustments() {
        let mine = config_for("Arm-v0", Preset::Best, Algo::DtpoC);
        assert_eq!(mine.env_id, "Arm-v0");
        assert_eq!(
            (mine.max_leaf_nodes, mine.max_iterations, mine.eval_episodes),
            (16, 300, 20)
        );
        let paper = config_for("Arm-v0", Preset::Paper, Algo::DtpoC);
        assert_eq!(
            paper.max_leaf_nodes,
            TrainConfig::preset(Preset::Paper, Algo::DtpoC).max_leaf_nodes
        );
        let cartpole = lookup("CartPole-v1").unwrap();
        assert_eq!(
            config_for("CartPole-v1", Preset::Best, Algo::Dtpo),
            cartpole.config(Preset::Best, Algo::Dtpo)
        );
    }
}
