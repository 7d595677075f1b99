//! Tabular reinforcement-learning learners and grid planners over the qpath MDP.
//!
//! - [`plan`]: A*, Dijkstra and jump point search (one flat-array best-first search of our own)
//!   and BFS (through the `pathfinding` crate).
//! - [`DStarLite`]: incremental replanning (D* Lite) while cells become blocked or free under a
//!   moving start.
//! - [`execute`]: drives a robot among movers with a controller — a learned policy
//!   ([`policy_moves`]), a fixed path ([`path_moves`]) or D* Lite ([`dstar_moves`]) — and an
//!   [`Avoidance`] rule; [`train_in`] trains a learner among movers.
//! - [`train`]: runs one learner ([`Algorithm`]) on an [`Mdp`](qpath_environments::Mdp) for a
//!   number of episodes from a seed, reporting each episode to an [`Observer`]. Every learner
//!   shares one hot loop: a flat Q table, the MDP's precomputed transitions, one draw of a
//!   portable seeded generator (`Xoshiro256PlusPlus`) per step, no allocation per step, and
//!   Q arithmetic that stays exact but fast when values sink toward zero (`subnormal`).
//! - [`greedy_path`]: the greedy rollout of a learned [`Policy`], scored against the oracle.
//! - [`solve`]: the exact fixed point of a learner's objective (value iteration), to tell a
//!   wrong objective from slow learning.
//! - [`Algorithm::from_params`]: learners are named and configured from `key=value` pairs, and
//!   validated once there.
//!
//! - [`Backend`]: how runs are executed (a vector kernel for lanes, the arithmetic near zero),
//!   a value the caller chooses; it changes no bit of any result.
//!
//! This crate does no I/O, reads no clock, has no global RNG and no process-wide setting:
//! randomness comes in as a seed, the backend as a value.
//!
//! ```
//! use qpath_algorithms::{train, Algorithm, Arithmetic, NoObserver, greedy_path};
//! use qpath_environments::{parse_map, Cell, Connectivity, CollisionMode, Mdp, MdpConfig};
//! let grid = parse_map(".....\n.###.\n.....\n", "inline".as_ref()).unwrap();
//! let config = MdpConfig { connectivity: Connectivity::Four, collision: CollisionMode::Stay, step_cap: 200 };
//! let mdp = Mdp::new(grid, Cell::new(0, 0), Cell::new(4, 2), config).unwrap();
//! let algorithm = Algorithm::from_params("q-learning", &[("alpha", "0.5")]).unwrap();
//! let trained = train(&mdp, &algorithm, 300, 7, Arithmetic::Hardware, &mut NoObserver);
//! let path = greedy_path(&mdp, trained.policy.as_ref());
//! assert_eq!(path.length, Some(6.0));
//! ```

// Every match on a learner's variant names each variant: a new one is a compile error in
// each, not a silent catch-all (docs/contributing.md, "Adding a learner").
#![deny(clippy::wildcard_enum_match_arm)]

mod backend;
mod dstar;
mod dynamic;
mod evaluate;
mod heuristic;
mod learners;
mod params;
mod planners;
mod registry;
pub mod rng;
mod solve;
mod subnormal;
pub mod yardstick;

pub use backend::{Arithmetic, Backend, Kernel, UnsupportedKernel};
pub use dstar::DStarLite;
pub use dynamic::{Avoidance, Execution, dstar_moves, execute, path_moves, policy_moves};
pub use evaluate::{GreedyEvaluations, GreedyPath, greedy_path, greedy_reaches_within};
pub use heuristic::Heuristic;
pub use learners::{
    EpisodeStats, NoObserver, Observer, Policy, Trained, kernel_lanes, reduced_moves, train,
    train_in, train_lanes, train_lanes_on, train_lanes_steps, train_steps,
};
pub use params::{
    Algorithm, Common, EpsilonSchedule, HeuristicUse, ImprovedConfig, ParamError, Potential,
    Reduction, RnhConfig, Variant,
};
pub use planners::{
    PlannedPath, Planner, ScenarioCheck, ScenarioSizeError, check_scenarios, path_length, plan,
};
pub use registry::{COMMON_PARAMS, LEARNERS, Learner, Param, learner, learner_names};
pub use solve::{Objective, Solution, solve, solve_objective};
