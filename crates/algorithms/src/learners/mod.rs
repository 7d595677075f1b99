//! The learners and the one episode loop they share.

/// `$body` with a grid's number of moves `$n` (4 or 8) as the constant `$width`, for rows of
/// that width: a row is then one bounds check and the loops over it unroll (Q-learning on the
/// workshop: 180 → 160 instructions per step). One match a call, always taken the same way.
macro_rules! by_width {
    ($n:expr, $width:ident => $body:expr) => {
        match $n {
            4 => {
                const $width: usize = 4;
                $body
            }
            8 => {
                const $width: usize = 8;
                $body
            }
            n => unreachable!("grids have 4 or 8 moves, not {n}"),
        }
    };
}

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;
mod guided;
#[cfg(target_arch = "x86_64")]
mod kernel;
mod rnh;
mod tabular;

pub use guided::reduced_moves;
pub(crate) use guided::{haql_preferred, heuristic_terms};

use qpath_environments::{Environment, Mdp, Outcome, episode_reward};

use crate::params::{Algorithm, Common, Variant};
use crate::rng::{self, Rng};
use wide::f64x4;

use crate::subnormal::{
    add, emulating, fraction, mul, near_zero, subnormal_or_zero, td_step_among_subnormals,
};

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
    /// Whether [`Observer::on_episode`] should get the visit counts; asked once, before the
    /// first episode. Counting costs a store per step to one more array, which on a large map
    /// is one more cache miss, so observers that do not read them say `false`.
    fn wants_visits(&self) -> bool {
        true
    }
    /// Called after each episode with its stats, its states (empty unless asked for), the
    /// visit count of every state so far (empty unless asked for), and the learner as it stands.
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
    fn wants_visits(&self) -> bool {
        false
    }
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
    train_with_budget(env, algorithm, Budget::episodes(episodes), seed, observer)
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
    train_with_budget(
        &mut &*mdp,
        algorithm,
        Budget::steps(env_steps),
        seed,
        observer,
    )
}

/// When training stops: after `episodes` episodes or `env_steps` steps, whichever comes first.
#[derive(Debug, Clone, Copy)]
struct Budget {
    episodes: usize,
    env_steps: u64,
}

impl Budget {
    fn episodes(episodes: usize) -> Self {
        Self {
            episodes,
            env_steps: u64::MAX,
        }
    }

    fn steps(env_steps: u64) -> Self {
        Self {
            episodes: usize::MAX,
            env_steps,
        }
    }
}

fn train_with_budget<E: Environment>(
    env: &mut E,
    algorithm: &Algorithm,
    budget: Budget,
    seed: u64,
    observer: &mut dyn Observer,
) -> Trained {
    struct Single<'a, E> {
        env: &'a mut E,
        budget: Budget,
        seed: u64,
        observer: &'a mut dyn Observer,
    }
    impl<E: Environment> WithAgent for Single<'_, E> {
        type Output = Trained;
        fn run<A: Agent>(self, make: impl Fn(&Mdp) -> A) -> Trained {
            let agent = make(self.env.mdp());
            run(self.env, agent, self.budget, self.seed, self.observer)
        }
    }
    with_agent(
        algorithm,
        Single {
            env,
            budget,
            seed,
            observer,
        },
    )
}

/// What to do with a learner once its type is known: [`with_agent`] matches on the algorithm
/// once and hands over a constructor, so each loop is monomorphised per learner.
trait WithAgent {
    type Output;
    fn run<A: Agent>(self, make: impl Fn(&Mdp) -> A) -> Self::Output;
}

/// The one place where an [`Algorithm`] becomes a learner type.
fn with_agent<J: WithAgent>(algorithm: &Algorithm, job: J) -> J::Output {
    let common = algorithm.common;
    match algorithm.variant {
        Variant::QLearning => job.run(|mdp| tabular::QLearning::new(mdp, common)),
        Variant::Sarsa => job.run(|mdp| tabular::Sarsa::new(mdp, common)),
        Variant::ExpectedSarsa => job.run(|mdp| tabular::ExpectedSarsa::new(mdp, common)),
        Variant::DoubleQ => job.run(|mdp| tabular::DoubleQ::new(mdp, common)),
        Variant::DynaQ { planning_steps } => {
            job.run(|mdp| tabular::DynaQ::new(mdp, common, planning_steps))
        }
        Variant::Haql { heuristic, xi, eta } => {
            job.run(|mdp| guided::Haql::new(mdp, common, heuristic, xi, eta))
        }
        Variant::Improved(config) => job.run(|mdp| guided::Improved::new(mdp, common, config)),
        Variant::RnhQl(config) => job.run(|mdp| rnh::RnhQl::new(mdp, common, config)),
    }
}

/// The learners the vector lanes kernels step (`avx512`, `avx2`, x86-64 only), by how they
/// bootstrap.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) enum WideKind {
    /// From the next state's best value, plus the reward addend of `terms` when it has one
    /// (Q-learning; `improved-ql` and `shaped-ql` in the readings that add to the reward, among
    /// the moves their reduction allows).
    QLearning,
    /// From the value of the next action the behaviour policy takes.
    Sarsa,
    /// From the mean of the next state's values under the ε-greedy policy.
    ExpectedSarsa,
    /// A coin picks which table learns, from the other's value of its own best next action.
    DoubleQ,
    /// Q-learning acting on HAQL's biased preferences.
    Haql,
}

/// What the vector lanes kernels read and write of a learner.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) struct WideLearner<'a> {
    kind: WideKind,
    /// The Q table, 4 actions per state (Double Q's first).
    table: &'a mut [f64],
    /// Double Q's second table; empty for the others.
    second: &'a mut [f64],
    /// The reward addend of each (state, action), or empty for none.
    terms: &'a [f64],
    /// HAQL's preferred action per state (`u32::MAX` for none), or empty.
    preferred: &'a [u32],
    /// HAQL's ξ and η.
    bias: (f64, f64),
    /// Which moves a reduction allows, per (state, action), or empty for all.
    allowed: &'a [bool],
    /// The paper's reduction: the visited flag per state, and the states first visited this
    /// episode, which the kernel sets and adds to as the scalar `select` does.
    visits: Option<(&'a mut [u32], &'a mut Vec<usize>)>,
    epsilon: f64,
}

impl<'a> WideLearner<'a> {
    /// A learner of one table and no reward addend.
    fn single(kind: WideKind, table: &'a mut QTable, epsilon: f64) -> Self {
        Self {
            kind,
            table: &mut table.values,
            second: &mut [],
            terms: &[],
            preferred: &[],
            bias: (0.0, 0.0),
            allowed: &[],
            visits: None,
            epsilon,
        }
    }
}

/// The learner side of the episode loop.
pub(crate) trait Agent: Policy + Send + Sync + 'static {
    /// On-policy learners (SARSA) need the next action before they update.
    const ON_POLICY: bool = false;
    /// Whether [`Agent::wide`] may give the learner to the vector lanes kernels: a constant, so
    /// the lanes loop of every other learner carries no test for it (`improved-ql` has it, and
    /// `wide` says per configuration).
    const WIDE: bool = false;
    /// The learner as the vector lanes kernels step it, for learners with `WIDE`.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    fn wide(&mut self) -> Option<WideLearner<'_>> {
        None
    }
    /// α, γ, ε (γ also discounts the reported return).
    fn common(&self) -> &Common;
    /// Called before each episode (ε schedules, reductions taking effect).
    fn begin_episode(&mut self, episode: usize);
    /// The behaviour policy's action in `state`.
    fn select(&mut self, state: usize, rng: &mut Rng) -> usize;
    /// Learns from one transition; `next_action` is meaningful only when `ON_POLICY`. `EMULATE`:
    /// whether updates near zero take [`subnormal`](crate::subnormal)'s paths, a constant of the
    /// loop so that it carries no test for it.
    fn learn<const EMULATE: bool>(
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
    agent: A,
    budget: Budget,
    seed: u64,
    observer: &mut dyn Observer,
) -> Trained {
    let mut lane = Lane::new(env.mdp(), agent, budget, seed, observer.wants_visits());
    if emulating() {
        run_lane::<true, A, E>(env, &mut lane, observer);
    } else {
        run_lane::<false, A, E>(env, &mut lane, observer);
    }
    lane.finish()
}

/// [`run`]'s episodes, in the arithmetic `EMULATE` says ([`Agent::learn`]).
#[inline(always)]
fn run_lane<const EMULATE: bool, A: Agent, E: Environment>(
    env: &mut E,
    lane: &mut Lane<A>,
    observer: &mut dyn Observer,
) {
    while lane.begin_episode(env, observer) {
        // No call leaves this loop, so the lane's fields stay in registers.
        while !lane.step::<EMULATE, E>(env) {}
        lane.end_episode(observer);
    }
}

/// Trains one run per seed in `seeds`, stepped in turn on one core: each step is a chain of
/// dependent loads (Q row, argmax, next state, Q row, update), and the chains of independent
/// runs overlap where one alone leaves the core waiting. Each run is bit for bit what
/// [`train`] gives for its seed; `observers[i]` watches the run of `seeds[i]`. Static MDPs only:
/// among movers every run would need its own environment clock.
///
/// # Panics
/// If `observers` and `seeds` differ in length.
pub fn train_lanes<O: Observer>(
    mdp: &Mdp,
    algorithm: &Algorithm,
    episodes: usize,
    seeds: &[u64],
    observers: &mut [O],
) -> Vec<Trained> {
    train_lanes_on(
        &vec![mdp; seeds.len()],
        algorithm,
        episodes,
        seeds,
        observers,
    )
}

/// [`train_lanes`] with the run of `seeds[i]` on `mdps[i]`: runs on different maps share a
/// core, so that the seeds a map leaves over after its full kernels fill a kernel together with
/// other maps' (a map set's ten seeds per map are eight and two with AVX-512, four, four and two
/// with AVX2). Each run is
/// bit for bit what [`train`] gives on its map.
///
/// # Panics
/// If `mdps`, `seeds` and `observers` differ in length.
pub fn train_lanes_on<O: Observer>(
    mdps: &[&Mdp],
    algorithm: &Algorithm,
    episodes: usize,
    seeds: &[u64],
    observers: &mut [O],
) -> Vec<Trained> {
    train_lanes_with_budget(
        mdps,
        algorithm,
        Budget::episodes(episodes),
        seeds,
        observers,
    )
}

/// [`train_lanes`] for exactly `env_steps` environment steps per run, for benchmarks.
pub fn train_lanes_steps(
    mdp: &Mdp,
    algorithm: &Algorithm,
    env_steps: u64,
    seeds: &[u64],
) -> Vec<Trained> {
    let mut observers = vec![NoObserver; seeds.len()];
    train_lanes_with_budget(
        &vec![mdp; seeds.len()],
        algorithm,
        Budget::steps(env_steps),
        seeds,
        &mut observers,
    )
}

fn train_lanes_with_budget<O: Observer>(
    mdps: &[&Mdp],
    algorithm: &Algorithm,
    budget: Budget,
    seeds: &[u64],
    observers: &mut [O],
) -> Vec<Trained> {
    struct Lanes<'a, O> {
        mdps: &'a [&'a Mdp],
        budget: Budget,
        seeds: &'a [u64],
        observers: &'a mut [O],
    }
    impl<O: Observer> WithAgent for Lanes<'_, O> {
        type Output = Vec<Trained>;
        fn run<A: Agent>(self, make: impl Fn(&Mdp) -> A) -> Vec<Trained> {
            let agents = self.mdps.iter().map(|mdp| make(mdp));
            run_lanes(self.mdps, agents, self.budget, self.seeds, self.observers)
        }
    }
    assert_eq!(seeds.len(), observers.len(), "one observer per seed");
    assert_eq!(seeds.len(), mdps.len(), "one MDP per seed");
    with_agent(
        algorithm,
        Lanes {
            mdps,
            budget,
            seeds,
            observers,
        },
    )
}

/// The hot loop over several lanes: one step of each live lane in turn; a lane whose episode
/// ends reports it and starts its next one, and leaves the rotation when its budget is spent.
fn run_lanes<A: Agent, O: Observer>(
    mdps: &[&Mdp],
    agents: impl Iterator<Item = A>,
    budget: Budget,
    seeds: &[u64],
    observers: &mut [O],
) -> Vec<Trained> {
    // Every job but a packed one has one map for all its lanes: then the map's fields stay in
    // registers through the scalar loop, where a lookup per step costs 7 instructions
    // (`q-learning:4` of the instruction gate).
    if let [first, rest @ ..] = mdps
        && rest.iter().all(|mdp| std::ptr::eq(*mdp, *first))
    {
        run_lanes_on(|_| *first, agents, budget, seeds, observers)
    } else {
        run_lanes_on(|index| mdps[index], agents, budget, seeds, observers)
    }
}

/// [`run_lanes`] with lane `i` on `mdp_of(i)`, in the process's arithmetic ([`Agent::learn`]).
fn run_lanes_on<'m, A: Agent, O: Observer>(
    mdp_of: impl Fn(usize) -> &'m Mdp + Copy,
    agents: impl Iterator<Item = A>,
    budget: Budget,
    seeds: &[u64],
    observers: &mut [O],
) -> Vec<Trained> {
    if emulating() {
        run_lanes_in::<true, A, O>(mdp_of, agents, budget, seeds, observers)
    } else {
        run_lanes_in::<false, A, O>(mdp_of, agents, budget, seeds, observers)
    }
}

/// [`run_lanes_on`] in the arithmetic `EMULATE` says.
fn run_lanes_in<'m, const EMULATE: bool, A: Agent, O: Observer>(
    mdp_of: impl Fn(usize) -> &'m Mdp + Copy,
    agents: impl Iterator<Item = A>,
    budget: Budget,
    seeds: &[u64],
    observers: &mut [O],
) -> Vec<Trained> {
    let mut live: Vec<(usize, Lane<A>)> = Vec::with_capacity(seeds.len());
    let mut done: Vec<Option<Trained>> = seeds.iter().map(|_| None).collect();
    for (index, (agent, &seed)) in agents.zip(seeds).enumerate() {
        let mut env = mdp_of(index);
        let mut lane = Lane::new(env, agent, budget, seed, observers[index].wants_visits());
        if lane.begin_episode(&mut env, &mut observers[index]) {
            live.push((index, lane));
        } else {
            done[index] = Some(lane.finish());
        }
    }
    // Read once: the scalar loop asks after every round of steps. A learner of a kernel kind
    // (`Agent::WIDE`) may still be in a reading that no kernel steps (`Agent::wide` is `None`).
    #[cfg(target_arch = "x86_64")]
    let kernel = match live.first_mut() {
        Some((_, lane)) if A::WIDE => lane.agent.wide().and(kernel_width()),
        _ => None,
    };
    while !live.is_empty() {
        #[cfg(target_arch = "x86_64")]
        if let Some(width) = kernel
            && live.len() == width
            && let Some(ended) = step_wide(width, mdp_of, &mut live)
        {
            // Highest position first: `swap_remove` moves only a lane already seen.
            for position in (0..live.len()).rev().filter(|p| ended & (1 << p) != 0) {
                let (index, lane) = &mut live[position];
                lane.end_episode(&mut observers[*index]);
                if !lane.begin_episode(&mut mdp_of(*index), &mut observers[*index]) {
                    let (index, lane) = live.swap_remove(position);
                    done[index] = Some(lane.finish());
                }
            }
            continue;
        }
        let mut position = 0;
        while position < live.len() {
            let (index, lane) = &mut live[position];
            let mut env = mdp_of(*index);
            if lane.step::<EMULATE, _>(&mut env) {
                lane.end_episode(&mut observers[*index]);
                if !lane.begin_episode(&mut env, &mut observers[*index]) {
                    let (index, lane) = live.swap_remove(position);
                    done[index] = Some(lane.finish());
                    continue;
                }
            }
            position += 1;
        }
    }
    done.into_iter()
        .map(|trained| trained.expect("every lane finishes"))
        .collect()
}

/// How many lanes of `algorithm` on `mdp` ([`train_lanes`] with that many seeds) a vector
/// kernel steps together on this CPU, or `None` when its lanes run the scalar loop (either way
/// they give the same bits): 8 with AVX-512, 4 with AVX2 in the hardware's arithmetic (an AVX2
/// CPU that takes the slow path on subnormals runs the scalar loop's exact integer paths
/// instead, [`subnormal`](crate::subnormal)). For Q-learning, SARSA, Expected SARSA, Double Q,
/// HAQL, and `improved-ql` (or `shaped-ql`) in a reading that adds to the reward, on
/// 4-connected grids.
pub fn kernel_lanes(algorithm: &Algorithm, mdp: &Mdp) -> Option<usize> {
    let has_kernel = match &algorithm.variant {
        Variant::QLearning
        | Variant::Sarsa
        | Variant::ExpectedSarsa
        | Variant::DoubleQ
        | Variant::Haql { .. } => true,
        Variant::Improved(config) => guided::is_q_learning_with_addend(config),
        Variant::DynaQ { .. } | Variant::RnhQl(_) => false,
    };
    kernel_width().filter(|_| has_kernel && mdp.n_actions() == 4)
}

/// The lanes of this CPU's vector kernel, if it has one ([`kernel_lanes`]).
fn kernel_width() -> Option<usize> {
    #[cfg(target_arch = "x86_64")]
    if avx512::available() {
        return Some(avx512::WIDTH);
    } else if avx2::available() && !emulating() {
        return Some(avx2::WIDTH);
    }
    None
}

/// Steps `live`, `width` lanes ([`kernel_width`]), with the vector kernel until a lane ends its
/// episode, when they are of a learner it steps, on 4-action grids, with no lane recording paths
/// or visits; returns the mask of the lanes whose episode ended, or `None` for the scalar loop
/// to step them.
#[cfg(target_arch = "x86_64")]
fn step_wide<'m, A: Agent>(
    width: usize,
    mdp_of: impl Fn(usize) -> &'m Mdp,
    live: &mut [(usize, Lane<A>)],
) -> Option<u8> {
    if live.iter().any(|(index, lane)| {
        mdp_of(*index).n_actions() != 4 || lane.record || !lane.visits.is_empty()
    }) {
        return None;
    }
    let (alpha, gamma) = (live[0].1.agent.common().alpha, live[0].1.gamma);
    let mut lanes = Vec::with_capacity(width);
    for (index, lane) in live.iter_mut() {
        let Lane {
            agent,
            rng,
            state,
            action,
            stats,
            discount,
            discount_settled,
            arrived,
            episode_cap,
            ..
        } = lane;
        lanes.push(kernel::WideLane {
            mdp: mdp_of(*index),
            rng: &mut rng.words,
            state,
            action,
            stats,
            discount,
            discount_settled,
            arrived,
            episode_cap: *episode_cap,
            learner: agent.wide()?,
        });
    }
    Some(if width == avx2::WIDTH {
        let lanes = lanes.as_mut_slice().try_into().ok()?;
        avx2::step_until_an_episode_ends(alpha, gamma, lanes)
    } else {
        let lanes = lanes.as_mut_slice().try_into().ok()?;
        avx512::step_until_an_episode_ends(alpha, gamma, lanes)
    })
}

/// One run in progress: the learner, its generator, its counters and the episode it is in.
/// [`run`] steps one lane to the end; [`run_lanes`] steps several in turn.
struct Lane<A> {
    agent: A,
    rng: Rng,
    budget: Budget,
    gamma: f64,
    start: usize,
    goal: usize,
    step_cap: usize,
    /// Visits per state, or empty when no observer reads them.
    visits: Vec<u32>,
    path: Vec<usize>,
    env_steps: u64,
    episode: usize,
    /// The episode in progress.
    stats: EpisodeStats,
    state: usize,
    action: usize,
    discount: f64,
    /// Whether γᵗ has reached its fixed point (below).
    discount_settled: bool,
    record: bool,
    /// Whether this episode records its path or counts visits.
    watched: bool,
    /// Whether the episode's last step arrived at the goal (from elsewhere: a start on the goal
    /// is not an arrival), once it has ended.
    arrived: bool,
    episode_cap: usize,
}

impl<A: Agent> Lane<A> {
    fn new(mdp: &Mdp, agent: A, budget: Budget, seed: u64, count_visits: bool) -> Self {
        Self {
            gamma: agent.common().gamma,
            agent,
            rng: rng::seeded(seed),
            budget,
            start: mdp.start(),
            goal: mdp.goal(),
            step_cap: mdp.config().step_cap,
            visits: if count_visits {
                vec![0; mdp.n_states()]
            } else {
                Vec::new()
            },
            path: Vec::new(),
            env_steps: 0,
            episode: 0,
            stats: EpisodeStats::default(),
            state: mdp.start(),
            action: 0,
            discount: 1.0,
            discount_settled: false,
            record: false,
            watched: false,
            arrived: false,
            episode_cap: 0,
        }
    }

    /// Starts the next episode; `false` when the budget is spent.
    fn begin_episode<E: Environment>(&mut self, env: &mut E, observer: &mut dyn Observer) -> bool {
        if self.episode >= self.budget.episodes || self.env_steps >= self.budget.env_steps {
            return false;
        }
        let left = (self.budget.env_steps - self.env_steps).min(usize::MAX as u64) as usize;
        self.episode_cap = self.step_cap.min(left);
        self.agent.begin_episode(self.episode);
        env.begin_episode(self.episode);
        self.record = observer.wants_path(self.episode);
        self.watched = self.record || !self.visits.is_empty();
        self.path.clear();
        self.stats = EpisodeStats::default();
        self.state = self.start;
        self.discount = 1.0;
        self.discount_settled = false;
        self.action = self.agent.select(self.state, &mut self.rng);
        true
    }

    /// One step; `true` when it ended the episode.
    #[inline(always)]
    fn step<const EMULATE: bool, E: Environment>(&mut self, env: &mut E) -> bool {
        let state = self.state;
        // One test a step for both, as most runs are watched for neither.
        if self.watched {
            if let Some(count) = self.visits.get_mut(state) {
                *count = count.saturating_add(1);
            }
            if self.record {
                self.path.push(state);
            }
        }
        let outcome = env.step(state, self.action);
        let stats = &mut self.stats;
        stats.steps += 1;
        // γᵗ turns subnormal some 6700 steps into an episode at γ = 0.9; its product with the
        // reward is slow then only on the rare nonzero reward.
        stats.discounted_return += self.discount * outcome.reward;
        // Rounded at every step, γᵗ then reaches a fixed point and stays there (at γ = 0.9, five
        // units of 2⁻¹⁰⁷⁴ from step 7051: 5 × 0.9 is just above 4.5 and rounds back to 5): the
        // product is not worked out again, which in a run that never reaches the goal was two
        // thirds of its steps (29 instructions each). The product depends only on γᵗ and γ.
        if !self.discount_settled {
            let next = mul(self.discount, self.gamma);
            self.discount_settled = next.to_bits() == self.discount.to_bits();
            self.discount = next;
        }
        stats.collisions += usize::from(outcome.collided);
        let next_action = if A::ON_POLICY && !outcome.terminal {
            self.agent.select(outcome.next, &mut self.rng)
        } else {
            0
        };
        self.agent
            .learn::<EMULATE>(state, self.action, outcome, next_action, &mut self.rng);
        self.state = outcome.next;
        if outcome.terminal || self.stats.steps >= self.episode_cap {
            self.stats.reached_goal = self.state == self.goal;
            self.stats.truncated = !outcome.terminal;
            // A terminal step that moved, as a collision stays put.
            self.arrived = outcome.terminal && outcome.next != state;
            return true;
        }
        self.action = if A::ON_POLICY {
            next_action
        } else {
            self.agent.select(self.state, &mut self.rng)
        };
        false
    }

    /// Reports the finished episode to `observer`.
    fn end_episode(&mut self, observer: &mut dyn Observer) {
        if self.record {
            self.path.push(self.state);
        }
        self.env_steps += self.stats.steps as u64;
        // Summed at the end from the counts, not a step at a time (the same bits).
        self.stats.total_reward = episode_reward(self.stats.collisions, self.arrived);
        observer.on_episode(
            self.episode,
            &self.stats,
            &self.path,
            &self.visits,
            &self.agent,
        );
        self.episode += 1;
    }

    fn finish(self) -> Trained {
        Trained {
            policy: Box::new(self.agent),
            env_steps: self.env_steps,
        }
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

    /// The row of `state` for rows of the constant width `N`: one bounds check, and loops over
    /// it unroll.
    #[inline(always)]
    pub(crate) fn row_n<const N: usize>(&self, state: usize) -> &[f64; N] {
        debug_assert_eq!(self.n_actions, N);
        &self.values.as_chunks::<N>().0[state]
    }

    /// Moves Q(s, a) a step α toward `target`.
    #[inline]
    pub(crate) fn update<const EMULATE: bool>(
        &mut self,
        state: usize,
        action: usize,
        alpha: f64,
        target: f64,
    ) {
        let q = &mut self.values[state * self.n_actions + action];
        *q = step::<EMULATE>(*q, target, alpha);
    }

    /// Moves Q(`pair`) a step α toward the TD target of `outcome` ([`td_target`], with
    /// `next_value` for v(s′)) plus `extra_reward` (`0.0` without shaping: no reward is −0, so
    /// no target is, and adding +0 leaves it as it is).
    #[inline(always)]
    pub(crate) fn td_update<const EMULATE: bool>(
        &mut self,
        pair: usize,
        common: &Common,
        outcome: &Outcome,
        next_value: f64,
        extra_reward: f64,
    ) {
        let q = &mut self.values[pair];
        *q = td_step::<EMULATE>(*q, common, outcome, next_value, extra_reward);
    }

    /// Q-learning updates of `(pair, outcome)` in turn, for rows of the constant width `N`
    /// (Dyna-Q's replays).
    #[inline(always)]
    pub(crate) fn q_learning_updates<const EMULATE: bool, const N: usize>(
        &mut self,
        common: &Common,
        transitions: impl Iterator<Item = (usize, Outcome)>,
    ) {
        for (pair, outcome) in transitions {
            let next_value = largest(self.row_n::<N>(outcome.next));
            let q = &mut self.values[pair];
            *q = td_step::<EMULATE>(*q, common, &outcome, next_value, 0.0);
        }
    }
}

/// `q` after the TD update of [`QTable::td_update`].
#[inline(always)]
fn td_step<const EMULATE: bool>(
    q: f64,
    common: &Common,
    outcome: &Outcome,
    next_value: f64,
    extra_reward: f64,
) -> f64 {
    if EMULATE && !outcome.terminal && near_zero(next_value) {
        td_step_near_zero(q, common, outcome.reward, next_value, extra_reward)
    } else {
        let target = td_target::<EMULATE>(outcome, common.gamma, next_value) + extra_reward;
        step::<EMULATE>(q, target, common.alpha)
    }
}

/// `q` moved a step α toward `target`.
#[inline(always)]
fn step<const EMULATE: bool>(q: f64, target: f64, alpha: f64) -> f64 {
    // Subnormal steps need both ends near zero; a small target is the sign of it.
    if EMULATE && near_zero(target) {
        step_near_zero(q, target, alpha)
    } else {
        q + alpha * (target - q)
    }
}

/// The largest of `values` (−∞ when empty) by compare-and-select: no NaN ever enters a Q table,
/// so `f64::max`'s NaN handling would only cost instructions on the hot path.
#[inline(always)]
pub(crate) fn largest(values: &[f64]) -> f64 {
    values.iter().fold(
        f64::NEG_INFINITY,
        |best, &v| if v > best { v } else { best },
    )
}

/// The TD target r + γ·v(s′), with no bootstrap past a terminal step. A step-cap truncation is
/// not terminal: the episode was cut, the state still has a future.
#[inline]
pub(crate) fn td_target<const EMULATE: bool>(
    outcome: &Outcome,
    gamma: f64,
    next_value: f64,
) -> f64 {
    if outcome.terminal {
        outcome.reward
    } else if EMULATE && near_zero(next_value) {
        add(outcome.reward, mul(next_value, gamma))
    } else {
        outcome.reward + gamma * next_value
    }
}

/// [`QTable::td_update`] of a step that did not end the episode, toward a next value near zero;
/// out of line, as most updates are far from it.
#[inline(never)]
fn td_step_near_zero(
    q: f64,
    common: &Common,
    reward: f64,
    next_value: f64,
    extra_reward: f64,
) -> f64 {
    // No reward, and both ends subnormal: most updates of a run that never reaches the goal,
    // in integers instead of four guarded operations (Double Q on the 128×128 warehouse:
    // 427 → 385 instructions per step).
    if reward.to_bits() | extra_reward.to_bits() == 0
        && subnormal_or_zero(q)
        && subnormal_or_zero(next_value)
        && fraction(common.gamma)
        && fraction(common.alpha)
    {
        td_step_among_subnormals(q, next_value, common.gamma, common.alpha)
    } else {
        let target = add(reward, mul(next_value, common.gamma)) + extra_reward;
        step::<true>(q, target, common.alpha)
    }
}

/// [`step`] in [`subnormal`](crate::subnormal)'s arithmetic: the same result
/// as the plain one, without the subnormal slow path. Out of line, as most updates are far from
/// zero.
#[inline(never)]
fn step_near_zero(q: f64, target: f64, alpha: f64) -> f64 {
    add(q, mul(add(target, -q), alpha))
}

/// For each mask of candidate actions (bit `a` set when action `a` is a candidate), how many
/// there are and which, in ascending order: the j-th candidate is a table lookup, not a loop
/// whose branches depend on the Q values.
const CANDIDATES: [(u8, [u8; 8]); 256] = {
    let mut table = [(0u8, [0u8; 8]); 256];
    let mut mask = 0;
    while mask < 256 {
        let mut action = 0;
        while action < 8 {
            if mask & (1 << action) != 0 {
                let (count, actions) = &mut table[mask];
                actions[*count as usize] = action as u8;
                *count += 1;
            }
            action += 1;
        }
        mask += 1;
    }
    table
};

/// ε-greedy over `preference` among `allowed` actions (of `N`, the grid's moves) with random
/// tie-breaking, from one draw.
///
/// Branch-free in the values: the maximisers and the allowed actions become bit masks, the draw
/// selects one mask without a jump, and [`CANDIDATES`] names its j-th action. A data-dependent
/// branch here is mispredicted on every exploring step and on every tie, and each miss stalls
/// the step's chain of dependent loads (see the `bench` notes in the README). The candidates and
/// the draw are those of the plain loop (maximisers in ascending order, the j-th picked), so
/// every run is bit for bit what it was.
#[inline(always)]
pub(crate) fn epsilon_greedy<const N: usize>(
    epsilon: f64,
    rng: &mut Rng,
    preference: impl Fn(usize) -> f64,
    allowed: impl Fn(usize) -> bool,
) -> usize {
    let bits = rng::draw(rng);
    let (allowed_mask, best_mask) = masks::<N>(&preference, &allowed);
    let explore = 0usize.wrapping_sub(usize::from(rng::unit(bits) < epsilon));
    let mask = (allowed_mask & explore) | (best_mask & !explore);
    let (count, actions) = &CANDIDATES[mask];
    if *count == 0 {
        // Every action masked: the reduction must never leave a state without a move.
        return rng::pick(bits, N);
    }
    actions[rng::pick(bits, usize::from(*count))] as usize
}

/// The allowed actions and, among them, the maximisers of `preference`, as bit masks.
#[inline(always)]
fn masks<const N: usize>(
    preference: &impl Fn(usize) -> f64,
    allowed: &impl Fn(usize) -> bool,
) -> (usize, usize) {
    let mut values = [f64::NEG_INFINITY; N];
    let mut allowed_mask = 0usize;
    for (a, value) in values.iter_mut().enumerate() {
        let is_allowed = allowed(a);
        allowed_mask |= usize::from(is_allowed) << a;
        let preferred = preference(a);
        *value = if is_allowed {
            preferred
        } else {
            f64::NEG_INFINITY
        };
    }
    (allowed_mask, maximisers(&values) & allowed_mask)
}

/// Bit `a` set for each `values[a]` equal to their maximum (`N` a multiple of 4), four at a time
/// in SIMD (`wide`: SSE2 on the default x86-64 target): one max and one equality test per four
/// values instead of a compare-and-select and a compare per value, on the hot path of every
/// step. Only equality with the maximum matters, so which of +0 and −0 the vector max keeps does
/// not: the mask is the scalar loop's.
#[inline(always)]
fn maximisers<const N: usize>(values: &[f64; N]) -> usize {
    const { assert!(N.is_multiple_of(4), "grids have 4 or 8 moves") };
    let quad = |i: usize| {
        f64x4::from_array([
            values[4 * i],
            values[4 * i + 1],
            values[4 * i + 2],
            values[4 * i + 3],
        ])
    };
    let mut top = quad(0);
    for i in 1..N / 4 {
        top = top.fast_max(quad(i));
    }
    let best = f64x4::splat(top.fast_reduce_max());
    (0..N / 4).fold(0, |mask, i| {
        mask | (quad(i).simd_eq(best).to_bitmask() as usize) << (4 * i)
    })
}
