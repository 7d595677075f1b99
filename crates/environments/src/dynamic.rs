//! What the training loop steps through: the static MDP, or the MDP with moving obstacles.

use crate::movers::{Mover, Traffic};
use crate::{CollisionMode, Mdp, Outcome};

/// An episodic world over the [`Mdp`]'s states and actions. The static MDP (`&Mdp`) is one; a
/// [`DynamicMdp`] adds traffic. Generic (not `dyn`), so the static hot loop pays nothing. Its
/// steps' rewards are Eq. 1's ([`reward`](crate::reward)), which the learners rely on (an
/// episode's total from its counts, Dyna-Q's model from the flags).
pub trait Environment {
    /// The states, actions, start, goal and step cap.
    fn mdp(&self) -> &Mdp;
    /// Called before every episode.
    fn begin_episode(&mut self, episode: usize);
    /// One step; time advances by one.
    fn step(&mut self, state: usize, action: usize) -> Outcome;
}

impl Environment for &Mdp {
    fn mdp(&self) -> &Mdp {
        self
    }

    #[inline]
    fn begin_episode(&mut self, _episode: usize) {}

    #[inline]
    fn step(&mut self, state: usize, action: usize) -> Outcome {
        Mdp::step(self, state, action)
    }
}

/// The MDP among movers: a move that collides with a mover is a collision like a wall (reward
/// −1; the robot stays, or the episode ends in `terminate` mode). Each episode is a new shift:
/// it starts at step 0 of traffic seeded by (seed, episode), so the learner meets the movers
/// at many phases. The state is still the robot's cell only; the movers are not observed.
#[derive(Debug, Clone)]
pub struct DynamicMdp<'a> {
    mdp: &'a Mdp,
    movers: &'a [Mover],
    seed: u64,
    traffic: Traffic,
    time: usize,
}

impl<'a> DynamicMdp<'a> {
    /// The MDP with `movers`, their traffic seeded from `seed`.
    pub fn new(mdp: &'a Mdp, movers: &'a [Mover], seed: u64) -> Self {
        Self {
            mdp,
            movers,
            seed,
            traffic: Traffic::lazy(movers, seed, mdp.config().step_cap),
            time: 0,
        }
    }
}

/// The traffic seed of episode `episode` of a run seeded `seed`.
pub fn episode_seed(seed: u64, episode: usize) -> u64 {
    seed.rotate_left(17) ^ (episode as u64).wrapping_mul(0xD1B5_4A32_D192_ED03)
}

impl Environment for DynamicMdp<'_> {
    fn mdp(&self) -> &Mdp {
        self.mdp
    }

    fn begin_episode(&mut self, episode: usize) {
        // The traffic of the step cap, worked out as far as the episode gets.
        self.traffic = Traffic::lazy(
            self.movers,
            episode_seed(self.seed, episode),
            self.mdp.config().step_cap,
        );
        self.time = 0;
    }

    fn step(&mut self, state: usize, action: usize) -> Outcome {
        self.traffic
            .reach(self.mdp.grid(), self.movers, self.time + 1);
        let outcome = step_among(self.mdp, &self.traffic, self.time, state, action);
        self.time += 1;
        outcome
    }
}

/// One step of `mdp` between time steps `time` and `time + 1` of `traffic`: a move that
/// collides with a mover ([`Traffic::collides`]) is a collision like a wall (−1; the robot
/// stays, or the episode ends in `terminate` mode). The one dynamic step rule, shared by
/// [`DynamicMdp`] and front ends that keep their own clock (the Python environments). Lazy
/// traffic must have [`Traffic::reach`]ed `time + 1`.
pub fn step_among(
    mdp: &Mdp,
    traffic: &Traffic,
    time: usize,
    state: usize,
    action: usize,
) -> Outcome {
    let outcome = mdp.step(state, action);
    let grid = mdp.grid();
    if traffic.collides(grid.cell(state), grid.cell(outcome.next), time) {
        Outcome {
            next: state,
            reward: crate::reward(true, false),
            terminal: mdp.config().collision == CollisionMode::Terminate,
            collided: true,
        }
    } else {
        outcome
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Cell, Connectivity, MdpConfig, Motion, parse_map};

    /// An episode stepped on lazy traffic meets the movers where the whole traffic of its step
    /// cap has them, up to the cap and past it (where they stay put).
    #[test]
    fn an_episode_meets_the_traffic_of_its_step_cap() {
        let grid = parse_map(&".......\n".repeat(7), "hall".as_ref()).unwrap();
        let movers = [
            Mover::new(
                "shuttle",
                Motion::Patrol(vec![Cell::new(3, 0), Cell::new(3, 6)]),
                1.0,
                &grid,
            )
            .unwrap(),
            Mover::new("walker", Motion::RandomWalk(Cell::new(5, 5)), 0.5, &grid).unwrap(),
        ];
        let config = MdpConfig {
            connectivity: Connectivity::Four,
            collision: CollisionMode::Stay,
            step_cap: 150,
        };
        let mdp = Mdp::new(grid, Cell::new(0, 3), Cell::new(6, 6), config).unwrap();
        let mut world = DynamicMdp::new(&mdp, &movers, 9);
        world.begin_episode(0);
        let whole = Traffic::new(mdp.grid(), &movers, episode_seed(9, 0), 150);
        let (mut state, mut met) = (mdp.start(), 0);
        for t in 0..200 {
            // Along row 3 to the right wall and back, across the shuttle's column each way.
            let action = if t % 14 < 7 { 3 } else { 2 };
            let lazy = world.step(state, action);
            assert_eq!(lazy, step_among(&mdp, &whole, t, state, action), "step {t}");
            met += usize::from(lazy.collided && !mdp.step(state, action).collided);
            state = lazy.next;
        }
        assert!(met > 0, "the walk meets a mover");
    }
}
