//! Routes: which training stages `dtpo-train train` runs, as data. A route is a training stage
//! (DTPO with the plant's preset, or distillation of a teacher) optionally followed by a
//! refinement of the trained tree's thresholds and leaves ([`crate::algo::refine`], what
//! `polish --thresholds` runs). [`TABLE`] maps every plant measured in docs/results.md
//! ("Refinement and distillation") to the route and leaf budget that measured best there;
//! [`auto`] reads it, and a plant not in it gets [`FALLBACK`], the route that wins most often in
//! the table (a unit test keeps the two in agreement), or through the bridge
//! [`BRIDGE_FALLBACK`], the route measured best there, refined where [`bridged_refinement`]
//! names a measured budget.
//!
//! The invariant: the table holds only measured rows (each names its figure), every row's plant
//! is registered, and the fallback is the table's most frequent route. [`crate::tools::routes`]
//! runs a route in one run directory.

use crate::algo::baselines::BaselinePreset;
use crate::sim::registry;

/// A route's training stage.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Train {
    /// DTPO-c or DTPO (by the plant's actions) with the plant's preset ([`crate::store::run`]).
    Dtpo,
    /// Distillation of a PPO/RPO teacher, VIPER's weighting ([`crate::store::distill_run`]).
    Viper,
}

/// A route: a training stage, then a refinement or not, then (on a discrete plant) a
/// distillation of the refined tree improved by rollouts or not.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Route {
    /// The training stage.
    pub train: Train,
    /// Refine the trained tree afterwards.
    pub refine: bool,
    /// Then distil the refined tree's rollout policy into a tree of the same leaf budget,
    /// itself refined ([`crate::algo::distill::rollout`]; only after a refinement).
    pub rollout: bool,
}

impl Route {
    /// DTPO alone: what `train` ran before routes existed.
    pub const DTPO: Route = Route {
        train: Train::Dtpo,
        refine: false,
        rollout: false,
    };
    /// Distillation alone.
    pub const VIPER: Route = Route {
        train: Train::Viper,
        refine: false,
        rollout: false,
    };
    /// DTPO, then refinement.
    pub const DTPO_REFINE: Route = Route {
        train: Train::Dtpo,
        refine: true,
        rollout: false,
    };
    /// Distillation, then refinement.
    pub const VIPER_REFINE: Route = Route {
        train: Train::Viper,
        refine: true,
        rollout: false,
    };
    /// DTPO, refinement, then the refined tree's rollout policy distilled and refined.
    pub const DTPO_REFINE_ROLLOUT: Route = Route {
        train: Train::Dtpo,
        refine: true,
        rollout: true,
    };
    /// Every route, by name.
    pub const ALL: [Route; 5] = [
        Route::DTPO,
        Route::VIPER,
        Route::DTPO_REFINE,
        Route::VIPER_REFINE,
        Route::DTPO_REFINE_ROLLOUT,
    ];

    /// The name `--route` and config.json spell it with: `dtpo`, `viper`, `dtpo+refine`,
    /// `viper+refine`, `dtpo+refine+rollout`.
    pub fn name(self) -> &'static str {
        match (self.train, self.refine, self.rollout) {
            (Train::Dtpo, false, _) => "dtpo",
            (Train::Viper, false, _) => "viper",
            (Train::Dtpo, true, false) => "dtpo+refine",
            (Train::Viper, true, false) => "viper+refine",
            (Train::Dtpo, true, true) => "dtpo+refine+rollout",
            (Train::Viper, true, true) => "viper+refine+rollout",
        }
    }

    /// The route named `name` ([`Route::name`]).
    pub fn from_name(name: &str) -> Option<Route> {
        Route::ALL.into_iter().find(|r| r.name() == name)
    }
}

/// The refinement's budget in every measured row: at most this many trees evaluated (the
/// 4000 rows of docs/results.md; `polish --thresholds`'s default).
pub const REFINE_BUDGET: usize = 4000;

/// One measured row: the plant, its best route and the leaf budget it was measured at.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Row {
    /// The registered plant's id.
    pub env: &'static str,
    /// The route that measured best.
    pub route: Route,
    /// The training stage's leaf budget (issue 19's target size for the plant).
    pub leaves: usize,
    /// DTPO's iterations, where the route needs fewer than the preset's (`None`: the preset's).
    pub iterations: Option<usize>,
    /// The hyperparameters of the teacher a distillation route trains first.
    pub teacher_preset: BaselinePreset,
    /// The distillation's selection episodes, where the route uses more than its default 20
    /// (`None`: the default).
    pub selection_episodes: Option<usize>,
    /// Its figure in docs/results.md: median held-out return over the seeds.
    pub measured: &'static str,
}

/// The best route per plant, from docs/results.md ("Refinement and distillation (issue 19)",
/// the refinement at [`REFINE_BUDGET`]).
pub const TABLE: &[Row] = &[
    Row {
        env: "CartPole-v1",
        route: Route::VIPER_REFINE,
        leaves: 4,
        iterations: None,
        teacher_preset: BaselinePreset::Script,
        selection_episodes: None,
        measured: "500.0, seeds 1-5",
    },
    Row {
        env: "Acrobot-v1",
        route: Route::VIPER_REFINE,
        leaves: 16,
        iterations: None,
        // The zoo's PPO teaches better trees than ppo.py's (-80.7 on seeds 1-3 with it), and
        // 100 selection episodes pick better iterates than 20 (-77.4 with 20; over seeds 1-10
        // a mean of -75.6 against -77.3 before the weight fix of 2026-12-25, after which
        // seeds 6-10 give -72.0).
        teacher_preset: BaselinePreset::Zoo,
        selection_episodes: Some(100),
        measured: "-72.1, seeds 1-5",
    },
    Row {
        env: "MountainCar-v0",
        // 200 of the preset's 600 iterations: every seed's tree reaches the flag by then
        // (iterations 40-100), and the rollout stage needs no better base than that.
        route: Route::DTPO_REFINE_ROLLOUT,
        leaves: 8,
        iterations: Some(200),
        teacher_preset: BaselinePreset::Script,
        selection_episodes: None,
        measured: "-99.4, seeds 1-5",
    },
    Row {
        env: "MountainCarContinuous-v0",
        route: Route::DTPO_REFINE,
        leaves: 16,
        iterations: None,
        teacher_preset: BaselinePreset::Script,
        selection_episodes: None,
        measured: "98.8, seeds 1-5",
    },
    Row {
        env: "Pendulum-v1",
        route: Route::DTPO_REFINE,
        leaves: 32,
        iterations: None,
        teacher_preset: BaselinePreset::Script,
        selection_episodes: None,
        measured: "-149.4, seeds 1-5",
    },
];

/// The route of a native plant [`TABLE`] does not hold: the one that is best on most of its
/// rows, at the preset's own leaf budget. DTPO then refinement and distillation then
/// refinement are best on two rows each; the tie goes to DTPO then refinement, which needs no
/// teacher and is best on both box plants (a user's plant is more often a box than a choice).
pub const FALLBACK: Route = Route::DTPO_REFINE;

/// The route of a bridged plant (`gym:…`) without a [`bridged_refinement`]: distillation
/// alone, the route best through the bridge (docs/results.md, "LunarLander by distillation" and
/// "Zoo teachers": medians 155.0 and 210.5 with 32 leaves (the latter with
/// `bridged_distillation`'s settings) against DTPO's −13.7 and 76.9 on gym:LunarLander-v3 and
/// gym:LunarLanderContinuous-v3, the zoo's PPO teaching both). No refinement: through the
/// bridge each of its evaluations is hundreds of episodes stepped in Python, and on the
/// continuous lander 100 trees judged on 50 episodes each lost 7 points on the held-out ones.
pub const BRIDGE_FALLBACK: Route = Route::VIPER;

/// The refinement of a bridged plant that measured better than its distillation alone, as
/// (budget, screen) on the default 200 selection episodes: on gym:LunarLander-v3, 3000 trees
/// screened on 50 episodes (docs/results.md, "Screened refinement of the discrete lander's
/// tree": median 200.9 on seeds 1-3, median share of episodes >= 200 80.5 %, against 196.5
/// with 2000 trees, 181.3 with 1000 and distillation's 155.0; 21.5 minutes of refinement
/// alone with the bridge's two workers).
/// `None` elsewhere: the plant gets [`BRIDGE_FALLBACK`].
fn bridged_refinement(env_id: &str) -> Option<(usize, usize)> {
    match crate::sim::gym::gym_id(env_id) {
        Some("LunarLander-v3") => Some((3000, 50)),
        _ => None,
    }
}

/// What `--route auto` runs on a plant: the route, the training stage's leaf budget (`None`:
/// the stage's own default) and the refinement's budget.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Plan {
    /// The route.
    pub route: Route,
    /// Leaf budget of the training stage, unless `--max-leaf-nodes` says otherwise.
    pub leaves: Option<usize>,
    /// DTPO's iterations, unless `--max-iterations` says otherwise (`None`: the preset's).
    pub iterations: Option<usize>,
    /// The teacher's hyperparameters, unless `--teacher-preset` says otherwise (`None`: the
    /// script's).
    pub teacher_preset: Option<BaselinePreset>,
    /// The distillation's selection episodes, unless `--eval-episodes` says otherwise (`None`:
    /// its default).
    pub selection_episodes: Option<usize>,
    /// The distillation's steps per DAgger iteration, unless `--simulation-steps` says
    /// otherwise (`None`: its default, 10 000).
    pub steps_per_iteration: Option<usize>,
    /// Trees the refinement may evaluate (when the route refines).
    pub budget: usize,
    /// The refinement's selection episodes (when the route refines; `None`: its default).
    pub refine_episodes: Option<usize>,
    /// The refinement's screen: a candidate runs all its selection episodes only when it beats
    /// the current tree on this many (`None`: every candidate runs all).
    pub screen: Option<usize>,
}

/// The distillation settings of a bridged plant's route that measured better than the
/// defaults, as (steps per DAgger iteration, selection episodes): on
/// gym:LunarLanderContinuous-v3, 40 000 steps and 100 episodes (docs/results.md, "Zoo
/// teachers": median 210.5 on seeds 1-3 against the defaults' 192.7, and 198.9, 231.4 on the
/// fresh seeds 4-5 against 188.6, 231.9; the sixth variant tried, so the margin on seeds 1-3
/// is optimistic). `(None, None)` elsewhere.
fn bridged_distillation(env_id: &str) -> (Option<usize>, Option<usize>) {
    match crate::sim::gym::gym_id(env_id) {
        Some("LunarLanderContinuous-v3") => (Some(40_000), Some(100)),
        _ => (None, None),
    }
}

/// The table's row for `env_id`: only the registered native ids have one. A bridged id
/// (`gym:…`) has none, even with a native twin: the routes were measured natively, and the
/// command line distils only registered plants.
pub fn row(env_id: &str) -> Option<&'static Row> {
    registry::lookup(env_id).ok()?;
    TABLE.iter().find(|r| r.env == env_id)
}

/// The leaf budget the bridged preset of `env_id` gives its DTPO trees (the landers': 32), so
/// that its distilled tree has the size its DTPO tree would have had.
fn bridged_leaves(env_id: &str) -> Option<usize> {
    let tune = registry::bridged_tune(env_id)?;
    let mut c = crate::config::TrainConfig::preset(crate::config::Preset::Best, crate::config::Algo::Dtpo);
    tune(&mut c, crate::config::Preset::Best);
    Some(c.max_leaf_nodes)
}

impl Plan {
    /// The plan of `route` named on `env_id`: the stages' own defaults, but a bridged plant's
    /// leaf budget ([`bridged_leaves`]), distillation ([`bridged_distillation`], when the route
    /// distils) and refinement ([`bridged_refinement`]), as its auto route has them (4000
    /// unscreened trees through the bridge would take hours).
    pub fn named(route: Route, env_id: &str) -> Plan {
        let refinement = bridged_refinement(env_id);
        let (steps_per_iteration, selection_episodes) = match route.train {
            Train::Viper => bridged_distillation(env_id),
            Train::Dtpo => (None, None),
        };
        Plan {
            route,
            leaves: bridged_leaves(env_id),
            iterations: None,
            teacher_preset: None,
            selection_episodes,
            steps_per_iteration,
            budget: refinement.map_or(REFINE_BUDGET, |(budget, _)| budget),
            refine_episodes: None,
            screen: refinement.map(|(_, screen)| screen),
        }
    }
}

/// The plan of `--route auto` for `env_id`: its row of [`TABLE`], else [`BRIDGE_FALLBACK`] for
/// a bridged id (refined where [`bridged_refinement`] says), else [`FALLBACK`].
pub fn auto(env_id: &str) -> Plan {
    match row(env_id) {
        Some(r) => Plan {
            route: r.route,
            leaves: Some(r.leaves),
            iterations: r.iterations,
            teacher_preset: Some(r.teacher_preset),
            selection_episodes: r.selection_episodes,
            steps_per_iteration: None,
            budget: REFINE_BUDGET,
            refine_episodes: None,
            screen: None,
        },
        None => {
            let route = if bridged_refinement(env_id).is_some() {
                Route::VIPER_REFINE
            } else if crate::sim::gym::gym_id(env_id).is_some() {
                BRIDGE_FALLBACK
            } else {
                FALLBACK
            };
            Plan::named(route, env_id)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_known_plant_gets_its_row_and_an_unknown_one_the_fallback() {
        let p = auto("CartPole-v1");
        assert_eq!((p.route, p.leaves), (Route::VIPER_REFINE, Some(4)));
        let p = auto("Pendulum-v1");
        assert_eq!((p.route, p.leaves, p.budget), (Route::DTPO_REFINE, Some(32), 4000));
        let p = auto("Acrobot-v1");
        assert_eq!((p.route, p.leaves), (Route::VIPER_REFINE, Some(16)));
        // Its teacher: the zoo's PPO (measured better there than ppo.py's), its selection on
        // 100 episodes; the other rows keep the script's teacher and the default selection.
        assert_eq!(
            (p.teacher_preset, p.selection_episodes),
            (Some(BaselinePreset::Zoo), Some(100))
        );
        let p = auto("CartPole-v1");
        assert_eq!(
            (p.teacher_preset, p.selection_episodes),
            (Some(BaselinePreset::Script), None)
        );
        let p = auto("MountainCar-v0");
        assert_eq!(
            (p.route, p.leaves, p.iterations),
            (Route::DTPO_REFINE_ROLLOUT, Some(8), Some(200))
        );
        for bridged in ["gym:LunarLanderContinuous-v3", "gym:CartPole-v1"] {
            assert_eq!(auto(bridged).route, BRIDGE_FALLBACK, "{bridged}");
            assert_eq!((auto(bridged).budget, auto(bridged).screen), (REFINE_BUDGET, None));
        }
        // The discrete lander refines its distilled tree: 3000 trees, screened on 50 episodes.
        let p = auto("gym:LunarLander-v3");
        assert_eq!((p.route, p.budget, p.screen), (Route::VIPER_REFINE, 3000, Some(50)));
        // The landers' distilled trees have the 32 leaves their DTPO trees had (as measured).
        assert_eq!(auto("gym:LunarLanderContinuous-v3").leaves, Some(32));
        assert_eq!(auto("gym:CartPole-v1").leaves, None);
        // A native id without a row (none is registered today; the name stands for one).
        assert_eq!(
            auto("MyPlant-v0"),
            Plan {
                route: FALLBACK,
                leaves: None,
                iterations: None,
                teacher_preset: None,
                selection_episodes: None,
                steps_per_iteration: None,
                budget: REFINE_BUDGET,
                refine_episodes: None,
                screen: None,
            }
        );
        // The continuous lander's distillation: 40 000 steps per iteration, 100 selection
        // episodes (measured better); the discrete one keeps the defaults.
        let p = auto("gym:LunarLanderContinuous-v3");
        assert_eq!((p.steps_per_iteration, p.selection_episodes), (Some(40_000), Some(100)));
        let p = auto("gym:LunarLander-v3");
        assert_eq!((p.steps_per_iteration, p.selection_episodes), (None, None));
    }

    #[test]
    fn the_table_holds_registered_plants_once_and_the_fallback_is_its_most_frequent_route() {
        let mut seen = std::collections::HashSet::new();
        for r in TABLE {
            assert!(registry::lookup(r.env).is_ok(), "{} is not registered", r.env);
            assert!(seen.insert(r.env), "{} twice", r.env);
            assert!(r.leaves >= 2);
        }
        let count = |route: Route| TABLE.iter().filter(|r| r.route == route).count();
        let most = Route::ALL.into_iter().map(count).max().unwrap();
        assert_eq!(count(FALLBACK), most);
        // Of the routes tied for most rows, the fallback is the one best on the box plants.
        let boxed = |route: Route| {
            TABLE
                .iter()
                .filter(|r| r.route == route && registry::make(r.env).unwrap().action_space().n().is_none())
                .count()
        };
        for r in Route::ALL.into_iter().filter(|&r| count(r) == most) {
            assert!(boxed(FALLBACK) >= boxed(r), "{} is best on more box plants", r.name());
        }
    }

    #[test]
    fn route_names_read_back() {
        for r in Route::ALL {
            assert_eq!(Route::from_name(r.name()), Some(r));
        }
        assert_eq!(Route::from_name("auto"), None);
    }
}
