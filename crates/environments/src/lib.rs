//! Grid maps, MovingAI parsing, the paper's path-planning MDP and oracle distances.
//!
//! Everything a learner or planner needs to know about the world, and nothing about learning:
//!
//! - [`Grid`]: a W×H map of free and blocked [`Cell`]s, `(x, y)` = (column, row), origin top left,
//!   y growing downward (the MovingAI and image convention).
//! - [`load_map`] / [`parse_map`]: MovingAI `.map` files and a plain ASCII form;
//!   [`parse_scenarios`] reads MovingAI `.scen` files.
//! - [`Connectivity`]: 4-connected moves, or 8-connected with cost √2 and no corner cutting.
//! - [`Mdp`]: the paper's reward (+1 goal, −1 collision, 0 otherwise) over a precomputed
//!   transition table, with a [`CollisionMode`] and a step cap.
//! - [`DistanceField`]: the exact optimal length from every cell to the goal (the oracle).
//! - [`generate()`]: seeded, machine-independent map families ([`Family`]: random obstacles,
//!   mazes, rooms, warehouses), with [`far_endpoints`] to pick a far-apart reachable pair.
//! - [`Mover`] and [`Traffic`]: moving obstacles (patrols, random walkers) whose positions are
//!   a pure function of the seed and the time step, and the one collision rule among them.
//!
//! ```
//! use qpath_environments::{parse_map, Cell, Connectivity, DistanceField};
//! let grid = parse_map("...\n.#.\n...\n", "inline".as_ref()).unwrap();
//! let oracle = DistanceField::to_goal(&grid, Cell::new(2, 2), Connectivity::Four);
//! assert_eq!(oracle.distance(Cell::new(0, 0)), Some(4.0));
//! ```

mod dynamic;
mod error;
mod generate;
mod grid;
mod mdp;
mod movers;
mod oracle;
mod parse;

pub use dynamic::{DynamicMdp, Environment, episode_seed, step_among};
pub use error::{EndpointError, MapError};
pub use generate::{
    Bay, Family, GenerateError, far_endpoints, generate, with_bay, workshop_endpoints,
};
pub use grid::{Cell, Connectivity, Grid};
pub use mdp::{COLLISION, CollisionMode, Mdp, MdpConfig, Outcome, episode_reward, reward};
pub use movers::{Motion, Mover, MoverError, Traffic, splitmix64};
pub use oracle::DistanceField;
pub use parse::{Scenario, load_map, load_scenarios, parse_map, parse_scenarios, to_movingai};
