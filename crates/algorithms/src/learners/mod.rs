//! The learners and the one episode loop they share.

mod guided;
mod rnh;
mod tabular;

pub use guided::reduced_moves;
pub(crate) use guided::{haql_preferred, heuristic_terms};

use qpath_environments::{Environment, Mdp, Outcome};

use crate::params::{Algorithm, Common, Variant};
use crate::rng::{self, Rng};

/// What a trained learner exposes: Q values and how it picks its greedy action.
pub trait Policy {
    /// Q(s, a).
    fn q(&self, state: usize, action: usize) -> f64;
    /// What greedy action selection maximises; Q itself unless the learner biases its choice
    /// with a heuristic (HAQL, `improved-ql` with `action-bias`).
    fn preference(&self, state: usize, action: usize) -> f64 {
        self.q(state, action)
    }
    /// Whether the learner still considers the action (search-space reduction).
    fn allowed(&self, _state: usize, _action: usize) -> bool {
        true
    }
}

/// What one training episode did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EpisodeStats {
    /// Steps taken.
    pub steps: usize,
    /// Sum of rewards.
    pub total_reward: f64,
    /// Σ γ^t r_t, the paper's "cost value" (Eq. 12).
    pub discounted_return: f64,
    /// Whether the goal was reached.
    pub reached_goal: bool,
    /// Moves into an obstacle or the border.
    pub collisions: usize,
    /// Whether the step cap ended it.
    pub truncated: bool,
}

/// Watches training, once per episode.
pub trait Observer {
    /// Whether the states of `episode` should be recorded for [`Observer::on_episode`].
    fn wants_path(&mut self, _episode: usize) -> bool {
        false
    }
    /// Called after each episode with its stats, its states (empty unless asked for), the
    /// visit count of every state so far, and the learner as it stands.
    fn on_episode(
        &mut self,
        episode: usize,
        stats: &EpisodeStats,
        path: &[usize],
        visits: &[u32],
        policy: &dyn Policy,
    );
}

/// An observer that ignores everything.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoObserver;

impl Observer for NoObserver {
    fn on_episode(&mut self, _: usize, _: &EpisodeStats, _: &[usize], _: &[u32], _: &dyn Policy) {}
}

/// The result of [`train`].
pub struct Trained {
    /// The learned policy.
    pub policy: Box<dyn Policy + Send + Sync>,
    /// Environment steps taken over all episodes (planning updates of Dyna-Q not counted).
    pub env_steps: u64,
}

/// Trains `algorithm` on `mdp` for `episodes` episodes from `seed`. Deterministic: the same
/// arguments give the same result on any machine.
pub fn train(
    mdp: &Mdp,
    algorithm: &Algorithm,
    episodes: usize,
    seed: u64,
    observer: &mut dyn Observer,
) -> Trained {
    train_in(&mut &*mdp, algorithm, episodes, seed, observer)
}

/// Trains like [`train`] in any [`Environment`], e.g. among movers
/// ([`DynamicMdp`](qpath_environments::DynamicMdp)).
pub fn train_in<E: Environment>(
    env: &mut E,
    algorithm: &Algorithm,
    episodes: usize,
    seed: u64,
    observer: &mut dyn Observer,
) -> Trained {
    let budget = Budget {
        episodes,
        env_steps: u64::MAX,
    };
    train_with_budget(env, algorithm, budget, seed, observer)
}

/// Trains for exactly `env_steps` environment steps (the last episode is cut short), for
/// benchmarks that compare learners per step.
pub fn train_steps(
    mdp: &Mdp,
    algorithm: &Algorithm,
    env_steps: u64,
    seed: u64,
    observer: &mut dyn Observer,
) -> Trained {
    let budget = Budget {
        episodes: usize::MAX,
        env_steps,
    };
    train_with_budget(&mut &*mdp, algorithm, budget, seed, observer)
}

/// When training stops: after `episodes` episodes or `env_steps` steps, whichever comes first.
#[derive(Debug, Clone, Copy)]
struct Budget {
    episodes: usize,
    env_steps: u64,
}

fn train_with_budget<E: Environment>(
    env: &mut E,
    algorithm: &Algorithm,
    budget: Budget,
    seed: u64,
    observer: &mut dyn Observer,
) -> Trained {
    let common = algorithm.common;
    match algorithm.variant {
        Variant::QLearning => {
            let agent = tabular::QLearning::new(env.mdp(), common);
            run(env, agent, budget, seed, observer)
        }
        Variant::Sarsa => {
            let agent = tabular::Sarsa::new(env.mdp(), common);
            run(env, agent, budget, seed, observer)
        }
        Variant::ExpectedSarsa => {
            let agent = tabular::ExpectedSarsa::new(env.mdp(), common);
            run(env, agent, budget, seed, observer)
        }
        Variant::DoubleQ => {
            let agent = tabular::DoubleQ::new(env.mdp(), common);
            run(env, agent, budget, seed, observer)
        }
        Variant::DynaQ { planning_steps } => {
            let agent = tabular::DynaQ::new(env.mdp(), common, planning_steps);
            run(env, agent, budget, seed, observer)
        }
        Variant::Haql { heuristic, xi, eta } => {
            let agent = guided::Haql::new(env.mdp(), common, heuristic, xi, eta);
            run(env, agent, budget, seed, observer)
        }
        Variant::Improved(config) => {
            let agent = guided::Improved::new(env.mdp(), common, config);
            run(env, agent, budget, seed, observer)
        }
        Variant::RnhQl(config) => {
            let agent = rnh::RnhQl::new(env.mdp(), common, config);
            run(env, agent, budget, seed, observer)
        }
    }
}

/// The learner side of the episode loop.
pub(crate) trait Agent: Policy + Send + Sync + 'static {
    /// On-policy learners (SARSA) need the next action before they update.
    const ON_POLICY: bool = false;
    /// α, γ, ε (γ also discounts the reported return).
    fn common(&self) -> &Common;
    /// Called before each episode (ε schedules, reductions taking effect).
    fn begin_episode(&mut self, episode: usize);
    /// The behaviour policy's action in `state`.
    fn select(&mut self, state: usize, rng: &mut Rng) -> usize;
    /// Learns from one transition; `next_action` is meaningful only when `ON_POLICY`.
    fn learn(
        &mut self,
        state: usize,
        action: usize,
        outcome: Outcome,
        next_action: usize,
        rng: &mut Rng,
    );
}

/// The one hot loop. Allocation-free per step: the path buffer is reused and grows only when an
/// observer asks for paths.
fn run<A: Agent, E: Environment>(
    env: &mut E,
    mut agent: A,
    budget: Budget,
    seed: u64,
    observer: &mut dyn Observer,
) -> Trained {
    let mut rng = rng::seeded(seed);
    let gamma = agent.common().gamma;
    let (start, goal) = (env.mdp().start(), env.mdp().goal());
    let step_cap = env.mdp().config().step_cap;
    let mut visits = vec![0u32; env.mdp().n_states()];
    let mut path = Vec::new();
    let mut env_steps = 0u64;
    for episode in 0..budget.episodes {
        if env_steps >= budget.env_steps {
            break;
        }
        let step_cap = step_cap.min((budget.env_steps - env_steps).min(usize::MAX as u64) as usize);
        agent.begin_episode(episode);
        env.begin_episode(episode);
        let record = observer.wants_path(episode);
        path.clear();
        let mut stats = EpisodeStats::default();
        let mut state = start;
        let mut discount = 1.0;
        let mut action = agent.select(state, &mut rng);
        loop {
            visits[state] = visits[state].saturating_add(1);
            if record {
                path.push(state);
            }
            let outcome = env.step(state, action);
            stats.steps += 1;
            stats.total_reward += outcome.reward;
            stats.discounted_return += discount * outcome.reward;
            discount *= gamma;
            stats.collisions += usize::from(outcome.collided);
            let next_action = if A::ON_POLICY && !outcome.terminal {
                agent.select(outcome.next, &mut rng)
            } else {
                0
            };
            agent.learn(state, action, outcome, next_action, &mut rng);
            state = outcome.next;
            if outcome.terminal || stats.steps >= step_cap {
                stats.reached_goal = state == goal;
                stats.truncated = !outcome.terminal;
                break;
            }
            action = if A::ON_POLICY {
                next_action
            } else {
                agent.select(state, &mut rng)
            };
        }
        if record {
            path.push(state);
        }
        env_steps += stats.steps as u64;
        observer.on_episode(episode, &stats, &path, &visits, &agent);
    }
    Trained {
        policy: Box::new(agent),
        env_steps,
    }
}

/// A flat Q table, `n_actions` entries per state.
#[derive(Debug, Clone)]
pub(crate) struct QTable {
    values: Vec<f64>,
    n_actions: usize,
}

impl QTable {
    pub(crate) fn new(mdp: &Mdp, init: f64) -> Self {
        Self {
            values: vec![init; mdp.n_states() * mdp.n_actions()],
            n_actions: mdp.n_actions(),
        }
    }

    pub(crate) fn n_actions(&self) -> usize {
        self.n_actions
    }

    #[inline]
    pub(crate) fn get(&self, state: usize, action: usize) -> f64 {
        self.values[state * self.n_actions + action]
    }

    #[inline]
    pub(crate) fn row(&self, state: usize) -> &[f64] {
        &self.values[state * self.n_actions..(state + 1) * self.n_actions]
    }

    #[inline]
    pub(crate) fn max(&self, state: usize) -> f64 {
        self.row(state)
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Moves Q(s, a) a step α toward `target`.
    #[inline]
    pub(crate) fn update(&mut self, state: usize, action: usize, alpha: f64, target: f64) {
        let q = &mut self.values[state * self.n_actions + action];
        *q += alpha * (target - *q);
    }
}

/// The TD target r + γ·v(s′), with no bootstrap past a terminal step. A step-cap truncation is
/// not terminal: the episode was cut, the state still has a future.
#[inline]
pub(crate) fn td_target(outcome: &Outcome, gamma: f64, next_value: f64) -> f64 {
    if outcome.terminal {
        outcome.reward
    } else {
        outcome.reward + gamma * next_value
    }
}

/// ε-greedy over `preference` among `allowed` actions with random tie-breaking, from one draw.
#[inline]
pub(crate) fn epsilon_greedy(
    n_actions: usize,
    epsilon: f64,
    rng: &mut Rng,
    preference: impl Fn(usize) -> f64,
    allowed: impl Fn(usize) -> bool,
) -> usize {
    let bits = rng::draw(rng);
    let mut candidates = [0u8; 8];
    let mut count = 0;
    if rng::unit(bits) < epsilon {
        for a in 0..n_actions {
            if allowed(a) {
                candidates[count] = a as u8;
                count += 1;
            }
        }
    } else {
        let mut best = f64::NEG_INFINITY;
        for a in 0..n_actions {
            if !allowed(a) {
                continue;
            }
            let value = preference(a);
            if value > best {
                best = value;
                count = 0;
            }
            if value == best {
                candidates[count] = a as u8;
                count += 1;
            }
        }
    }
    if count == 0 {
        // Every action masked: the reduction must never leave a state without a move.
        return rng::pick(bits, n_actions);
    }
    candidates[rng::pick(bits, count)] as usize
}
