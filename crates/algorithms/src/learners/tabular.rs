//! The standard tabular baselines: Q-learning, SARSA, Expected SARSA, Double Q, Dyna-Q.

use qpath_environments::{Mdp, Outcome};

use super::{Agent, Policy, QTable, WideKind, WideLearner, epsilon_greedy, largest};
use crate::params::Common;
use crate::rng::{self, Rng};
use crate::subnormal::{add, mul, near_zero};

/// Watkins' Q-learning (paper Eq. 8): Q(s,a) ← (1−α)Q(s,a) + α(r + γ max Q(s′,·)).
pub(crate) struct QLearning {
    pub(super) common: Common,
    pub(super) epsilon: f64,
    pub(super) table: QTable,
}

impl QLearning {
    pub(crate) fn new(mdp: &Mdp, common: Common) -> Self {
        Self {
            common,
            epsilon: common.epsilon.at(0),
            table: QTable::new(mdp, common.q_init),
        }
    }

    /// The table and ε as the vector kernels step them, bootstrapping as `kind` says (Q-learning
    /// and the learners built on its table).
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    pub(super) fn wide_as(&mut self, kind: WideKind) -> WideLearner<'_> {
        WideLearner::single(kind, &mut self.table, self.epsilon)
    }

    /// ε-greedy on Q.
    #[inline(always)]
    fn behave(&self, state: usize, rng: &mut Rng) -> usize {
        by_width!(self.table.n_actions(), N => {
            let row = self.table.row_n::<N>(state);
            epsilon_greedy::<N>(self.epsilon, rng, |a| row[a], |_| true)
        })
    }

    /// One Q-learning update, `extra_reward` added to the environment's reward (shaping).
    #[inline(always)]
    pub(super) fn q_update<const EMULATE: bool>(
        &mut self,
        state: usize,
        action: usize,
        outcome: &Outcome,
        extra_reward: f64,
    ) {
        by_width!(self.table.n_actions(), N => {
            let pair = state * N + action;
            let next_value = largest(self.table.row_n::<N>(outcome.next));
            self.table
                .td_update::<EMULATE>(pair, &self.common, outcome, next_value, extra_reward);
        })
    }
}

impl Policy for QLearning {
    fn q(&self, state: usize, action: usize) -> f64 {
        self.table.get(state, action)
    }
}

impl Agent for QLearning {
    const WIDE: bool = true;
    fn wide(&mut self) -> Option<WideLearner<'_>> {
        Some(self.wide_as(WideKind::QLearning))
    }
    fn common(&self) -> &Common {
        &self.common
    }
    fn begin_episode(&mut self, episode: usize) {
        self.epsilon = self.common.epsilon.at(episode);
    }
    #[inline(always)]
    fn select(&mut self, state: usize, rng: &mut Rng) -> usize {
        self.behave(state, rng)
    }
    #[inline(always)]
    fn learn<const EMULATE: bool>(
        &mut self,
        state: usize,
        action: usize,
        outcome: Outcome,
        _: usize,
        _: &mut Rng,
    ) {
        self.q_update::<EMULATE>(state, action, &outcome, 0.0);
    }
}

/// SARSA: the target uses the action the behaviour policy actually takes next.
pub(crate) struct Sarsa(QLearning);

impl Sarsa {
    pub(crate) fn new(mdp: &Mdp, common: Common) -> Self {
        Self(QLearning::new(mdp, common))
    }
}

impl Policy for Sarsa {
    fn q(&self, state: usize, action: usize) -> f64 {
        self.0.q(state, action)
    }
}

impl Agent for Sarsa {
    const ON_POLICY: bool = true;
    const WIDE: bool = true;
    fn wide(&mut self) -> Option<WideLearner<'_>> {
        Some(self.0.wide_as(WideKind::Sarsa))
    }
    fn common(&self) -> &Common {
        &self.0.common
    }
    fn begin_episode(&mut self, episode: usize) {
        self.0.begin_episode(episode);
    }
    #[inline(always)]
    fn select(&mut self, state: usize, rng: &mut Rng) -> usize {
        self.0.behave(state, rng)
    }
    #[inline(always)]
    fn learn<const EMULATE: bool>(
        &mut self,
        state: usize,
        action: usize,
        outcome: Outcome,
        next_action: usize,
        _: &mut Rng,
    ) {
        let inner = &mut self.0;
        let next_q = inner.table.get(outcome.next, next_action);
        let pair = state * inner.table.n_actions() + action;
        inner
            .table
            .td_update::<EMULATE>(pair, &inner.common, &outcome, next_q, 0.0);
    }
}

/// Expected SARSA: the target averages Q(s′,·) over the ε-greedy policy (ties share the
/// greedy mass, matching how actions are drawn).
pub(crate) struct ExpectedSarsa(QLearning);

impl ExpectedSarsa {
    pub(crate) fn new(mdp: &Mdp, common: Common) -> Self {
        Self(QLearning::new(mdp, common))
    }
}

impl Policy for ExpectedSarsa {
    fn q(&self, state: usize, action: usize) -> f64 {
        self.0.q(state, action)
    }
}

impl Agent for ExpectedSarsa {
    const WIDE: bool = true;
    fn wide(&mut self) -> Option<WideLearner<'_>> {
        Some(self.0.wide_as(WideKind::ExpectedSarsa))
    }
    fn common(&self) -> &Common {
        &self.0.common
    }
    fn begin_episode(&mut self, episode: usize) {
        self.0.begin_episode(episode);
    }
    #[inline(always)]
    fn select(&mut self, state: usize, rng: &mut Rng) -> usize {
        self.0.behave(state, rng)
    }
    #[inline(always)]
    fn learn<const EMULATE: bool>(
        &mut self,
        state: usize,
        action: usize,
        outcome: Outcome,
        _: usize,
        _: &mut Rng,
    ) {
        let inner = &mut self.0;
        by_width!(inner.table.n_actions(), N => {
            let row = inner.table.row_n::<N>(outcome.next);
            let expected = expectation::<EMULATE>(row, largest(row), inner.epsilon);
            let pair = state * N + action;
            inner
                .table
                .td_update::<EMULATE>(pair, &inner.common, &outcome, expected, 0.0);
        })
    }
}

/// The mean of `row` (whose maximum is `best`) under the ε-greedy policy, in the scalar loop:
/// [`expectation_in`] in the plain operators, or in [`subnormal`](crate::subnormal)'s when a
/// value is near zero and the learner emulates.
#[inline(always)]
fn expectation<const EMULATE: bool>(row: &[f64], best: f64, epsilon: f64) -> f64 {
    // The plain operators give the same bits as `add` and `mul`, and are slow only near zero:
    // so they are used unless a value is near zero, one test for the row instead of one per
    // operation (a run that never reaches the goal has its values far from zero).
    if EMULATE && row.iter().fold(false, |any, &q| any | near_zero(q)) {
        expectation_in(&NearZero, row, best, epsilon)
    } else {
        expectation_in(&Plain, row, best, epsilon)
    }
}

/// The operators a rule is computed in: `T` is one `f64` in the scalar loop, a vector of them
/// in the vector kernel (`simd::kernel`), so the rule is written once for both.
pub(crate) trait Operators<T> {
    fn add(&self, a: T, b: T) -> T;
    fn sub(&self, a: T, b: T) -> T;
    /// `x · c`, where `c` is a rate, a probability or a constant.
    fn mul(&self, x: T, c: T) -> T;
    fn constant(&self, c: f64) -> T;
}

/// The hardware's `+`, `−` and `×`.
struct Plain;

impl Operators<f64> for Plain {
    #[inline(always)]
    fn add(&self, a: f64, b: f64) -> f64 {
        a + b
    }
    #[inline(always)]
    fn sub(&self, a: f64, b: f64) -> f64 {
        a - b
    }
    #[inline(always)]
    fn mul(&self, x: f64, c: f64) -> f64 {
        x * c
    }
    #[inline(always)]
    fn constant(&self, c: f64) -> f64 {
        c
    }
}

/// The same bits in integers near zero ([`subnormal`](crate::subnormal)); `1 − ε` has no
/// value near zero to take a slow path on.
struct NearZero;

impl Operators<f64> for NearZero {
    #[inline(always)]
    fn add(&self, a: f64, b: f64) -> f64 {
        add(a, b)
    }
    #[inline(always)]
    fn sub(&self, a: f64, b: f64) -> f64 {
        a - b
    }
    #[inline(always)]
    fn mul(&self, x: f64, c: f64) -> f64 {
        mul(x, c)
    }
    #[inline(always)]
    fn constant(&self, c: f64) -> f64 {
        c
    }
}

/// Expected SARSA's target: the mean of `row` (whose maximum is `best`) under the ε-greedy
/// policy, in `ops`. Exploration spreads ε uniformly; the greedy 1−ε goes to maximisers, all
/// worth `best`. The sum starts from −0.0, and dividing by the power of two 4 or 8 is
/// multiplying by its inverse, exactly.
#[inline(always)]
pub(crate) fn expectation_in<T: Copy>(
    ops: &impl Operators<T>,
    row: &[T],
    best: T,
    epsilon: T,
) -> T {
    let mut sum = ops.constant(-0.0);
    for &q in row {
        sum = ops.add(sum, q);
    }
    let mean = ops.mul(sum, ops.constant(1.0 / row.len() as f64));
    let greedy = ops.sub(ops.constant(1.0), epsilon);
    ops.add(ops.mul(mean, epsilon), ops.mul(best, greedy))
}

/// Double Q-learning (van Hasselt 2010): a coin picks which table learns; it evaluates its own
/// argmax with the other table, removing the max operator's overestimation.
pub(crate) struct DoubleQ {
    common: Common,
    epsilon: f64,
    first: QTable,
    second: QTable,
}

impl DoubleQ {
    pub(crate) fn new(mdp: &Mdp, common: Common) -> Self {
        Self {
            common,
            epsilon: common.epsilon.at(0),
            first: QTable::new(mdp, common.q_init),
            second: QTable::new(mdp, common.q_init),
        }
    }
}

impl Policy for DoubleQ {
    fn q(&self, state: usize, action: usize) -> f64 {
        0.5 * (self.first.get(state, action) + self.second.get(state, action))
    }
}

impl Agent for DoubleQ {
    const WIDE: bool = true;
    fn wide(&mut self) -> Option<WideLearner<'_>> {
        Some(WideLearner {
            kind: WideKind::DoubleQ,
            table: &mut self.first.values,
            second: &mut self.second.values,
            terms: &[],
            preferred: &[],
            bias: (0.0, 0.0),
            allowed: &[],
            visits: None,
            epsilon: self.epsilon,
        })
    }
    fn common(&self) -> &Common {
        &self.common
    }
    fn begin_episode(&mut self, episode: usize) {
        self.epsilon = self.common.epsilon.at(episode);
    }
    #[inline(always)]
    fn select(&mut self, state: usize, rng: &mut Rng) -> usize {
        by_width!(self.first.n_actions(), N => {
            let (a, b) = (self.first.row_n::<N>(state), self.second.row_n::<N>(state));
            // The plain sum, not `subnormal::add`: the same bits, and the assist it could cost
            // needs two normals below 2⁻⁹⁶⁹ of opposite signs, while a run that never reaches
            // the goal (the only one with values that small) has no positive values.
            epsilon_greedy::<N>(self.epsilon, rng, |i| a[i] + b[i], |_| true)
        })
    }
    #[inline(always)]
    fn learn<const EMULATE: bool>(
        &mut self,
        state: usize,
        action: usize,
        outcome: Outcome,
        _: usize,
        rng: &mut Rng,
    ) {
        let (learner, judge) = if rng::draw(rng) & 1 == 0 {
            (&mut self.first, &self.second)
        } else {
            (&mut self.second, &self.first)
        };
        by_width!(learner.n_actions(), N => {
            // The learner's own argmax, ties broken at random: a fixed lowest-index rule would
            // keep judging untried "up" moves, often walls, and drag every estimate down.
            let row = learner.row_n::<N>(outcome.next);
            let best = epsilon_greedy::<N>(0.0, rng, |a| row[a], |_| true);
            let next_value = judge.row_n::<N>(outcome.next)[best];
            let pair = state * N + action;
            learner.td_update::<EMULATE>(pair, &self.common, &outcome, next_value, 0.0);
        })
    }
}

/// Dyna-Q (Sutton 1990): Q-learning plus `planning_steps` updates per real step, replayed from
/// a model of the transitions seen so far. The static MDP is deterministic, so the model is
/// exact there; among movers it replays the last outcome of each (state, action), a mover
/// collision included, until that pair is tried again.
pub(crate) struct DynaQ {
    q_learning: QLearning,
    planning_steps: usize,
    /// The (state, action) pairs tried so far, each with its last outcome, for uniform replay.
    /// The outcome is kept beside the pair, not in a table by pair: a replay then reads one
    /// random entry instead of two (on the scaling spec's largest maps, where Dyna-Q spent
    /// ~230 ns per step in its ten replays, the table by pair was 8 MB).
    seen: Vec<Remembered>,
    /// Where each pair is in `seen`; `UNSEEN` until tried.
    slot: Vec<u32>,
    /// The batch of replays being learnt from, kept here so it is not filled anew each step.
    replays: [Remembered; REPLAY_BATCH],
}

const UNSEEN: u32 = u32::MAX;

/// Replays drawn and read ahead at a time (the default ten planning steps in one batch).
const REPLAY_BATCH: usize = 16;

/// A tried pair and its last outcome, in 8 bytes: eight to a cache line, and on the scaling
/// spec's 256×256 map the whole list in 2 MB instead of 4. The reward is not kept: Eq. 1 gives
/// it from the two flags ([`qpath_environments::reward`]).
#[derive(Clone, Copy, Default)]
struct Remembered {
    pair: u32,
    /// The next state, with the outcome's `terminal` and `collided` in the top two bits: a
    /// state is below 2³⁰, as its 4 or 8 pairs fit in a `u32`.
    next_and_flags: u32,
}

const TERMINAL: u32 = 1 << 31;
const COLLIDED: u32 = 1 << 30;

impl Remembered {
    fn new(pair: usize, outcome: &Outcome) -> Self {
        let flags = if outcome.terminal { TERMINAL } else { 0 }
            | if outcome.collided { COLLIDED } else { 0 };
        Self {
            pair: pair as u32,
            next_and_flags: outcome.next as u32 | flags,
        }
    }

    fn outcome(&self) -> Outcome {
        Outcome {
            next: (self.next_and_flags & !(TERMINAL | COLLIDED)) as usize,
            // By lookup, not by branches on the flags: replays draw collisions at random, and
            // each mispredicted branch would cost more than the load.
            reward: REWARD_BY_FLAGS[(self.next_and_flags >> 30) as usize],
            terminal: self.next_and_flags & TERMINAL != 0,
            collided: self.next_and_flags & COLLIDED != 0,
        }
    }
}

/// Eq. 1's reward by the flags' two bits, `terminal` above `collided`: a terminal step that did
/// not collide arrived at the goal.
const REWARD_BY_FLAGS: [f64; 4] = [
    qpath_environments::reward(false, false),
    qpath_environments::reward(true, false),
    qpath_environments::reward(false, true),
    qpath_environments::reward(true, false),
];

impl DynaQ {
    pub(crate) fn new(mdp: &Mdp, common: Common, planning_steps: usize) -> Self {
        let n_pairs = mdp.n_states() * mdp.n_actions();
        // The transition table is `u32` per pair, so pairs fit too, and states below 2³⁰.
        debug_assert!(n_pairs < UNSEEN as usize);
        Self {
            q_learning: QLearning::new(mdp, common),
            planning_steps,
            seen: Vec::with_capacity(n_pairs),
            slot: vec![UNSEEN; n_pairs],
            replays: [Remembered::default(); REPLAY_BATCH],
        }
    }
}

impl Policy for DynaQ {
    fn q(&self, state: usize, action: usize) -> f64 {
        self.q_learning.q(state, action)
    }
}

impl Agent for DynaQ {
    fn common(&self) -> &Common {
        &self.q_learning.common
    }
    fn begin_episode(&mut self, episode: usize) {
        self.q_learning.begin_episode(episode);
    }
    fn select(&mut self, state: usize, rng: &mut Rng) -> usize {
        self.q_learning.behave(state, rng)
    }
    fn learn<const EMULATE: bool>(
        &mut self,
        state: usize,
        action: usize,
        outcome: Outcome,
        _: usize,
        rng: &mut Rng,
    ) {
        self.q_learning
            .q_update::<EMULATE>(state, action, &outcome, 0.0);
        let pair = state * self.q_learning.table.n_actions() + action;
        let remembered = Remembered::new(pair, &outcome);
        match self.slot[pair] {
            UNSEEN => {
                self.slot[pair] = self.seen.len() as u32;
                self.seen.push(remembered);
            }
            slot => self.seen[slot as usize] = remembered,
        }
        let QLearning { common, table, .. } = &mut self.q_learning;
        // A copy that the table's stores cannot alias, so α and γ stay in registers.
        let common = *common;
        let (seen, batch, steps) = (&self.seen, &mut self.replays, self.planning_steps);
        by_width!(table.n_actions(), N => {
            replay::<EMULATE, N>(table, &common, seen, batch, steps, rng)
        })
    }
}

/// `planning_steps` Q-learning updates from pairs drawn uniformly from `seen`. The picks depend
/// only on the generator and the list's length, which planning does not change: so a batch of
/// them is drawn first and its entries read together, and the reads overlap instead of each
/// waiting on the last update.
#[inline(always)]
fn replay<const EMULATE: bool, const N: usize>(
    table: &mut QTable,
    common: &Common,
    seen: &[Remembered],
    batch: &mut [Remembered; REPLAY_BATCH],
    planning_steps: usize,
    rng: &mut Rng,
) {
    let len = seen.len() as u64;
    let mut remaining = planning_steps;
    while remaining > 0 {
        let size = remaining.min(REPLAY_BATCH);
        remaining -= size;
        for replay in &mut batch[..size] {
            // ⌊u · len⌋ for u the draw's top 53 bits over 2⁵³ (`pick` is exact only for 16-bit
            // ranges; the list can be longer): the high word of those bits times `len`.
            let bits = rng::draw(rng) & !0x7FF;
            *replay = seen[((u128::from(bits) * u128::from(len)) >> 64) as usize];
        }
        table.q_learning_updates::<EMULATE, N>(
            common,
            batch[..size]
                .iter()
                .map(|remembered| (remembered.pair as usize, remembered.outcome())),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use qpath_environments::{Cell, CollisionMode, Connectivity, MdpConfig, parse_map};

    /// Dyna-Q's model gives back every kind of step as the environment made it, the reward
    /// included, though it keeps only the flags.
    #[test]
    fn remembered_steps_come_back_as_they_were() {
        let grid = parse_map("...\n", "corridor".as_ref()).unwrap();
        for collision in [CollisionMode::Stay, CollisionMode::Terminate] {
            let config = MdpConfig {
                connectivity: Connectivity::Four,
                collision,
                step_cap: 10,
            };
            let mdp = Mdp::new(grid.clone(), Cell::new(0, 0), Cell::new(2, 0), config).unwrap();
            let (up, right) = (0, 3);
            // A bump, a move on, an arrival.
            for (state, action) in [(0, up), (0, right), (1, right)] {
                let outcome = mdp.step(state, action);
                let pair = state * mdp.n_actions() + action;
                let remembered = Remembered::new(pair, &outcome);
                assert_eq!(remembered.pair as usize, pair);
                assert_eq!(
                    remembered.outcome(),
                    outcome,
                    "{collision:?}, {state} → {action}"
                );
            }
        }
    }
}
