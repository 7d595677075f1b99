//! The vector kernel, written once over [`Vector`]: `W` lanes of one learner stepped together
//! until one ends its episode, bit for bit the scalar lanes. `avx512` instantiates it with
//! eight lanes, `avx2` with four.
//!
//! Each lane keeps its own Q tables, generator and episode; the rows come by the
//! instantiation's gathers or loads, the updates go back by its scatter or stores (never two to
//! one table: a lane writes only its own), the generator's four words are four vectors, and the
//! ε-greedy's masks come from vector compares. The arithmetic is the scalar loop's, operation for
//! operation in the same order, in IEEE double precision: the same bits. Episode ends, observers
//! and budgets stay in the scalar loop (`lanes::run_lanes`).

use qpath_environments::{COLLISION, CollisionMode, Mdp, reward};

use super::vector::Vector;
use super::{WideKind as Kind, WideLearner};
use crate::learners::tabular::{Operators, expectation_in};
use crate::learners::{CANDIDATES, EpisodeStats};

/// One lane as a kernel reads and writes it: where its episode stands, and its learner.
pub(crate) struct WideLane<'a> {
    /// The lane's map: lanes of one kernel may step on different maps (of one collision mode or
    /// another), each through its own transition table.
    pub(crate) mdp: &'a Mdp,
    pub(crate) rng: &'a mut [u64; 4],
    pub(crate) state: &'a mut usize,
    pub(crate) action: &'a mut usize,
    pub(crate) stats: &'a mut EpisodeStats,
    pub(crate) discount: &'a mut f64,
    pub(crate) discount_settled: &'a mut bool,
    /// Whether the episode's last step arrived at the goal, once it has ended.
    pub(crate) arrived: &'a mut bool,
    pub(crate) episode_cap: usize,
    pub(crate) learner: WideLearner<'a>,
}

/// Checks what a kernel's reads and writes rely on: every lane of one learner, of one kind and
/// bias, on a 4-action MDP, with every table its lane's `n_states · 4` long (a `u32` of HAQL's
/// preferred action and of the visited flag per state), its state and action in range. Returns
/// the lanes' kind and HAQL's ξ and η.
///
/// # Panics
/// If any of that does not hold.
fn checked(lanes: &[WideLane<'_>]) -> (Kind, (f64, f64)) {
    let (kind, bias) = (lanes[0].learner.kind, lanes[0].learner.bias);
    assert!(
        lanes
            .iter()
            .all(|lane| lane.learner.kind == kind && lane.learner.bias == bias)
    );
    let has_terms = !lanes[0].learner.terms.is_empty();
    assert!(!has_terms || kind == Kind::QLearning);
    let has_allowed = !lanes[0].learner.allowed.is_empty();
    assert!(!has_allowed || kind == Kind::QLearning);
    let marks_visits = lanes[0].learner.visits.is_some();
    assert!(lanes.iter().all(|lane| {
        let (mdp, learner) = (lane.mdp, &lane.learner);
        let n_states = mdp.n_states();
        let table_len = n_states * 4;
        let sized = |len: usize, present: bool| len == if present { table_len } else { 0 };
        mdp.n_actions() == 4
            && mdp.transition_table().len() == table_len
            && learner.table.len() == table_len
            && sized(learner.second.len(), kind == Kind::DoubleQ)
            && sized(learner.terms.len(), has_terms)
            && sized(learner.allowed.len(), has_allowed)
            && sized(4 * learner.preferred.len(), kind == Kind::Haql)
            && learner.visits.as_ref().map(|(visited, _)| visited.len())
                == marks_visits.then_some(n_states)
            && *lane.state < n_states
            && *lane.action < 4
    }));
    (kind, bias)
}

/// For each 4-bit mask of candidate actions and each `j` below its count, the `j`-th candidate
/// (ascending), at `4 · mask + j`: the scalar loop's [`CANDIDATES`] for 4 actions, as the 64-bit
/// entries a vector lookup reads.
static CANDIDATE: [u64; 64] = {
    let mut table = [0; 64];
    let mut at = 0;
    while at < 64 {
        table[at] = CANDIDATES[at / 4].1[at % 4] as u64;
        at += 1;
    }
    table
};

/// ε as the bound that the top 53 bits of a draw stay below when the scalar test
/// `rng::unit(bits) < ε` holds: those bits over 2⁵³ are exact, so the test is `k < ε · 2⁵³`,
/// which for an integer `k` is `k < ⌈ε · 2⁵³⌉`.
fn explore_bound(epsilon: f64) -> i64 {
    let scaled = (epsilon * (1u64 << 53) as f64).ceil();
    // NaN fails every test, as the scalar comparison does; an ε above 1 passes every one.
    if scaled.is_nan() {
        0
    } else {
        scaled.clamp(0.0, (1u64 << 53) as f64) as i64
    }
}

/// The generator's four words, lane by lane.
struct Generators<I>([I; 4]);

impl<I: Copy> Generators<I> {
    /// One xoshiro256++ draw per lane; lanes outside `active` keep their words.
    #[inline(always)]
    fn draw<const W: usize, V: Vector<W, I = I>>(&mut self, v: V, active: V::M) -> I {
        let [s0, s1, s2, s3] = self.0;
        let result = v.add(v.rotate_left::<23, 41>(v.add(s0, s3)), s0);
        let t = v.shl::<17>(s1);
        let s2 = v.xor(s2, s0);
        let s3 = v.xor(s3, s1);
        let s1 = v.xor(s1, s2);
        let s0 = v.xor(s0, s3);
        let s2 = v.xor(s2, t);
        let s3 = v.rotate_left::<45, 19>(s3);
        let [w0, w1, w2, w3] = self.0;
        self.0 = [
            v.select(active, w0, s0),
            v.select(active, w1, s1),
            v.select(active, w2, s2),
            v.select(active, w3, s3),
        ];
        result
    }
}

/// `[f(0), f(1), f(2), f(3)]`, one per action, written out: `std::array::from_fn` is not
/// inlined into the instantiations' `#[target_feature]` functions, and the operations in its
/// closure are then calls.
#[inline(always)]
pub(super) fn each_action<T>(mut f: impl FnMut(usize) -> T) -> [T; 4] {
    [f(0), f(1), f(2), f(3)]
}

/// The largest of each lane's row.
#[inline(always)]
fn largest<const W: usize, V: Vector<W>>(v: V, [q0, q1, q2, q3]: [V::F; 4]) -> V::F {
    v.max_f(v.max_f(q0, q1), v.max_f(q2, q3))
}

/// Each lane's entry of `rows` at its action.
#[inline(always)]
fn entry<const W: usize, V: Vector<W>>(v: V, rows: [V::F; 4], actions: V::I) -> V::F {
    let mut value = rows[0];
    #[expect(
        clippy::needless_range_loop,
        reason = "of the forms tried (a fold, an iterator, written out), the AVX2 instantiation \
                  compiles this one to the fewest instructions (.ci/instruction-counts)"
    )]
    for a in 1..4 {
        value = v.select_f(v.eq(actions, v.splat(a as i64)), value, rows[a]);
    }
    value
}

/// `rows` with each lane of `lanes` holding `value` at its action instead.
#[inline(always)]
fn with_entry<const W: usize, V: Vector<W>>(
    v: V,
    rows: [V::F; 4],
    lanes: V::M,
    actions: V::I,
    value: V::F,
) -> [V::F; 4] {
    each_action(|a| {
        let here = v.and_m(lanes, v.eq(actions, v.splat(a as i64)));
        v.select_f(here, rows[a], value)
    })
}

/// `first`'s rows for lanes outside `mask`, `second`'s for those in it.
#[inline(always)]
fn blend_rows<const W: usize, V: Vector<W>>(
    v: V,
    mask: V::M,
    first: [V::F; 4],
    second: [V::F; 4],
) -> [V::F; 4] {
    each_action(|a| v.select_f(mask, first[a], second[a]))
}

/// The sum of each lane's two rows, value by value (Double Q's preference).
#[inline(always)]
fn sum<const W: usize, V: Vector<W>>(v: V, a: [V::F; 4], b: [V::F; 4]) -> [V::F; 4] {
    each_action(|i| v.add_f(a[i], b[i]))
}

/// The rows of Q at the next states that a step read before its update.
#[derive(Clone, Copy)]
enum NextRows<F, M> {
    None,
    One([F; 4]),
    /// Double Q's two tables, and the lanes in which the second one learns.
    Two([F; 4], [F; 4], M),
}

/// HAQL's preferences from each lane's `row` and `preferred` action: Q, but for the preferred
/// action Q + ξ·((max Q − Q) + η), as the scalar `Haql::biased` (none when `preferred` is
/// `u32::MAX`).
#[inline(always)]
fn haql_preferences<const W: usize, V: Vector<W>>(
    v: V,
    row: [V::F; 4],
    preferred: V::I,
    (xi, eta): (V::F, V::F),
) -> [V::F; 4] {
    let q = entry(v, row, preferred);
    let gap = v.add_f(v.sub_f(largest(v, row), q), eta);
    let biased = v.add_f(q, v.mul_f(xi, gap));
    with_entry(v, row, v.all(), preferred, biased)
}

/// The vector's operators, for the rules written once for the scalar loop and the kernel
/// (`tabular::expectation_in`).
struct InLanes<const W: usize, V>(V);

impl<const W: usize, V: Vector<W>> Operators<V::F> for InLanes<W, V> {
    #[inline(always)]
    fn add(&self, a: V::F, b: V::F) -> V::F {
        self.0.add_f(a, b)
    }
    #[inline(always)]
    fn sub(&self, a: V::F, b: V::F) -> V::F {
        self.0.sub_f(a, b)
    }
    #[inline(always)]
    fn mul(&self, x: V::F, c: V::F) -> V::F {
        self.0.mul_f(x, c)
    }
    #[inline(always)]
    fn constant(&self, c: f64) -> V::F {
        self.0.splat_f(c)
    }
}

/// ε-greedy on each lane's `row`, ties broken at random, from one draw per lane: the scalar
/// `epsilon_greedy`, among the moves of `allowed` (a 4-bit mask per lane; all when `None`).
/// `explore_below` is each lane's ε as a bound on the draw's top 53 bits ([`explore_bound`]).
/// Only lanes in `active` draw; the others' actions are meaningless (but below 4).
#[inline(always)]
fn epsilon_greedy<const W: usize, V: Vector<W>>(
    v: V,
    generators: &mut Generators<V::I>,
    row: [V::F; 4],
    explore_below: V::I,
    active: V::M,
    allowed: Option<V::I>,
) -> V::I {
    let bits = generators.draw(v, active);
    // Moves a reduction deletes count as −∞ and are never candidates (the scalar `masks`).
    let allowed_moves = allowed.unwrap_or(v.splat(0xF));
    let row = match allowed {
        None => row,
        Some(allowed) => each_action(|a| {
            let kept = v.has_bit(allowed, 1 << a);
            v.select_f(kept, v.splat_f(f64::NEG_INFINITY), row[a])
        }),
    };
    let best = largest(v, row);
    let maximisers = v.action_bits(each_action(|a| v.eq_f(row[a], best)));
    let maximisers = v.and(maximisers, allowed_moves);
    // `rng::unit(bits) < ε`, in integers.
    let explore = v.gt(explore_below, v.shr::<11>(bits));
    let candidates = v.select(explore, maximisers, allowed_moves);
    // `rng::pick` of the count, from the low 11 bits.
    let count = v.count_4bits(candidates);
    let low = v.and(bits, v.splat(0x7FF));
    let j = v.shr::<11>(v.mul_low32(low, count));
    let at = v.add(v.shl::<2>(candidates), j);
    // SAFETY: `candidates < 16` and `j < count ≤ 4` (0 when the count is), so `at < 64`.
    let action = unsafe { v.lookup(&CANDIDATE, at) };
    // Every move deleted: any of the 4, by `rng::pick` (the reductions never leave a state so).
    let none = v.eq(count, v.splat(0));
    let any = v.shr::<11>(v.shl::<2>(low));
    v.select(none, action, any)
}

/// Each lane's moves that a reduction allows at its state, as a 4-bit mask, from its table of
/// a `bool` per (state, action), read as a `u32` per state.
///
/// # Safety
/// Each lane's state is below its number of states.
#[inline(always)]
unsafe fn allowed_moves<const W: usize, V: Vector<W>>(
    v: V,
    allowed: V::Table,
    states: V::Index,
) -> V::I {
    // SAFETY: the caller's.
    let bytes = unsafe { v.u32s(allowed, states) };
    let move_bit = |byte: i64| v.and(v.shr_lanes(bytes, v.splat(7 * byte)), v.splat(1 << byte));
    v.or(
        v.or(move_bit(0), move_bit(1)),
        v.or(move_bit(2), move_bit(3)),
    )
}

/// Steps every lane of `lanes` (all one learner, of one kind, with `alpha` and `gamma`, each in
/// its MDP, all with 4 actions) until at least one ends its episode; returns the mask of those
/// that did (bit `i` for `lanes[i]`), whose stats then say how. Each lane is left where its
/// scalar `Lane::step` calls would leave it. `emulating` forms the products by α and γ near
/// zero in integers, where `v` can ([`Vector::factor`]).
///
/// Inlined into each instantiation's `#[target_feature]` function, where `v`'s operations
/// compile to their instructions (elsewhere each would be a call).
///
/// # Panics
/// If an MDP has other than 4 actions or a table is not its lane's `n_states · 4` long.
#[inline(always)]
pub(super) fn run<const W: usize, V: Vector<W>>(
    v: V,
    alpha: f64,
    gamma: f64,
    emulating: bool,
    lanes: &mut [WideLane<'_>; W],
) -> u8 {
    // Every read and write below is of entry `state · 4 + action` (or the row from `state · 4`)
    // of a lane's own tables or of its MDP's transition table, all `n_states · 4` long, or of
    // entry `state` of its HAQL's preferred actions, its allowed moves or its visited flags
    // (asserted): states and actions start in range (asserted), every action is one of the 4,
    // and every next state is one the lane's transition table names or the state kept on a
    // collision.
    // A lane is a bit of the `u8` masks handed back.
    const { assert!(W <= 8) };
    let (kind, (xi, eta)) = checked(&lanes[..]);
    let per_lane =
        |value: &dyn Fn(&WideLane<'_>) -> u64| v.load(std::array::from_fn(|i| value(&lanes[i])));
    let per_lane_f =
        |value: &dyn Fn(&WideLane<'_>) -> f64| v.load_f(std::array::from_fn(|i| value(&lanes[i])));
    let lane_mask =
        |test: &dyn Fn(&WideLane<'_>) -> bool| v.mask(std::array::from_fn(|i| test(&lanes[i])));
    let mut generators = Generators([
        per_lane(&|l| l.rng[0]),
        per_lane(&|l| l.rng[1]),
        per_lane(&|l| l.rng[2]),
        per_lane(&|l| l.rng[3]),
    ]);
    let mut states = per_lane(&|l| *l.state as u64);
    let mut actions = per_lane(&|l| *l.action as u64);
    let mut steps = per_lane(&|l| l.stats.steps as u64);
    let mut collisions = per_lane(&|l| l.stats.collisions as u64);
    let mut discounted_return = per_lane_f(&|l| l.stats.discounted_return);
    let mut discount = per_lane_f(&|l| *l.discount);
    let mut settled = lane_mask(&|l| *l.discount_settled);
    // The step after which an episode ends by the cap, within the signed compare's range: a
    // cap of 0 ends it after one step, as `Lane::step` does, a cap beyond 2⁶³ never.
    let last_step = per_lane(&|l| {
        (l.episode_cap as u64)
            .saturating_sub(1)
            .min(i64::MAX as u64)
    });
    let epsilon = per_lane_f(&|l| l.learner.epsilon);
    let explore_below = per_lane(&|l| explore_bound(l.learner.epsilon) as u64);
    let terminal_on_collision =
        lane_mask(&|l| l.mdp.config().collision == CollisionMode::Terminate);
    let goal = per_lane(&|l| l.mdp.goal() as u64);
    let has_terms = !lanes[0].learner.terms.is_empty();
    let has_allowed = !lanes[0].learner.allowed.is_empty();
    // The visited flags are written through these pointers only, and read through them or at
    // the addresses formed from them (`Vector::table`) while the kernel runs.
    let visited: [*mut u32; W] = std::array::from_fn(|i| {
        lanes[i]
            .learner
            .visits
            .as_mut()
            .map_or(std::ptr::null_mut(), |(visited, _)| visited.as_mut_ptr())
    });
    let marks_visits = lanes[0].learner.visits.is_some();
    // The Q tables are written only through these pointers (AVX2) or, by the scatter, at
    // the addresses formed from lane 0's and each lane's offset from it (AVX-512): the only
    // tables made with write permission, and the only ones `Vector::set` is given.
    let firsts: [*mut f64; W] = std::array::from_fn(|i| lanes[i].learner.table.as_mut_ptr());
    let seconds: [*mut f64; W] = std::array::from_fn(|i| lanes[i].learner.second.as_mut_ptr());
    let base = firsts[0];
    let table = |pointer: &dyn Fn(usize) -> *const u8| v.table(base, std::array::from_fn(pointer));
    let first = table(&|i| firsts[i].cast_const().cast());
    let second = table(&|i| seconds[i].cast_const().cast());
    let terms = table(&|i| lanes[i].learner.terms.as_ptr().cast());
    let preferred = table(&|i| lanes[i].learner.preferred.as_ptr().cast());
    let allowed = has_allowed.then(|| table(&|i| lanes[i].learner.allowed.as_ptr().cast()));
    let visited_flags = marks_visits.then(|| table(&|i| visited[i].cast_const().cast()));
    let transitions = table(&|i| lanes[i].mdp.transition_table().as_ptr().cast());
    let bias = (v.splat_f(xi), v.splat_f(eta));
    let (alpha, gamma) = (v.factor(alpha, emulating), v.factor(gamma, emulating));
    let collision = v.splat(i64::from(COLLISION));
    let (zero, one) = (v.splat(0), v.splat(1));
    let every_lane = u8::MAX >> (8 - W);
    // What the behaviour policy is ε-greedy on, from its Q rows at `states`.
    // SAFETY (the closure's callers): states in range.
    let preferences = |states, rows| match kind {
        Kind::Haql => {
            haql_preferences(v, rows, unsafe { v.u32s(preferred, v.index(states)) }, bias)
        }
        Kind::QLearning | Kind::Sarsa | Kind::ExpectedSarsa | Kind::DoubleQ => rows,
    };
    let (ended, terminal, arrived) = loop {
        // The environment step (`Mdp::step`).
        let pairs = v.index(v.add(v.shl::<2>(states), actions));
        // SAFETY: pairs below the transition tables' lengths.
        let targets = unsafe { v.u32s(transitions, pairs) };
        let collided = v.eq(targets, collision);
        let next = v.select(collided, targets, states);
        let at_goal = v.and_not_m(v.eq(next, goal), collided);
        // Eq. 1, by selects.
        let reward = v.select_f(
            collided,
            v.select_f(
                at_goal,
                v.splat_f(reward(false, false)),
                v.splat_f(reward(false, true)),
            ),
            v.splat_f(reward(true, false)),
        );
        let terminal = v.or_m(at_goal, v.and_m(collided, terminal_on_collision));
        // The episode's stats (`Lane::step`). γᵗ·r is γᵗ, −γᵗ or +0 (γᵗ ≥ +0, r ∈ {1, −1, 0}):
        // exactly the product, without the slow path of a subnormal γᵗ.
        steps = v.add(steps, one);
        let discounted = v.select_f(collided, v.keep_f(at_goal, discount), v.neg_f(discount));
        discounted_return = v.add_f(discounted_return, discounted);
        if v.bits(settled) != every_lane {
            let next_discount = v.select_f(settled, v.times(gamma, discount), discount);
            settled = v.or_m(settled, v.same_bits(next_discount, discount));
            discount = next_discount;
        }
        collisions = v.increment(collisions, collided);
        // The learner's update (`Agent::learn`, then `QTable::td_update`), its draws in the
        // scalar order.
        let mut learner = first;
        // Q at `next` before this update, read to bootstrap from: for Double Q both tables'
        // rows and the coin that says which one learns.
        let mut next_rows = NextRows::None;
        // SAFETY: states and actions in range, as above.
        let (next_value, next_actions) = unsafe {
            match kind {
                Kind::QLearning | Kind::Haql => {
                    let rows = v.rows(first, next);
                    next_rows = NextRows::One(rows);
                    (largest(v, rows), actions)
                }
                Kind::Sarsa => {
                    let rows = v.rows(first, next);
                    let going_on = v.not_m(terminal);
                    let next_actions =
                        epsilon_greedy(v, &mut generators, rows, explore_below, going_on, None);
                    (entry(v, rows, next_actions), next_actions)
                }
                Kind::ExpectedSarsa => {
                    let rows = v.rows(first, next);
                    next_rows = NextRows::One(rows);
                    (
                        expectation_in(&InLanes(v), &rows, largest(v, rows), epsilon),
                        actions,
                    )
                }
                Kind::DoubleQ => {
                    let coin = v.has_bit(generators.draw(v, v.all()), 1);
                    learner = v.pick(coin, first, second);
                    let (firsts, seconds) = (v.rows(first, next), v.rows(second, next));
                    let learners = blend_rows(v, coin, firsts, seconds);
                    let best = epsilon_greedy(v, &mut generators, learners, zero, v.all(), None);
                    next_rows = NextRows::Two(firsts, seconds, coin);
                    (
                        entry(v, blend_rows(v, coin, seconds, firsts), best),
                        actions,
                    )
                }
            }
        };
        let bootstrapped = v.add_f(reward, v.times(gamma, next_value));
        let target = v.select_f(terminal, bootstrapped, reward);
        let target = if has_terms {
            // SAFETY: as above; `terms` is as long as the table (asserted).
            v.add_f(target, unsafe { v.get(terms, pairs) })
        } else {
            target
        };
        // SAFETY: as above; each lane reads and writes its own table.
        let q = unsafe { v.get(learner, pairs) };
        let updated = v.add_f(q, v.times(alpha, v.sub_f(target, q)));
        // SAFETY: as above.
        unsafe { v.set(learner, pairs, updated) };
        // The behaviour policy reads Q at `next` after the update, which changed it only in the
        // lanes that stayed in place (a collision), at their action: so the rows read before it
        // serve, patched there, instead of reads after the writes (stalled 128×128 warehouse,
        // 8 AVX-512 lanes, ns per env step: Expected SARSA 19.4–21.0 → 12.5–12.6, 63d77b7).
        let stayed = v.eq(next, states);
        let behaviour_rows = match next_rows {
            // SARSA picked its next action as it learnt.
            NextRows::None => None,
            NextRows::One(rows) => Some(with_entry(v, rows, stayed, actions, updated)),
            NextRows::Two(firsts, seconds, coin) => Some(sum(
                v,
                with_entry(v, firsts, v.and_not_m(stayed, coin), actions, updated),
                with_entry(v, seconds, v.and_m(stayed, coin), actions, updated),
            )),
        };
        states = next;
        let ended = v.or_m(terminal, v.gt(steps, last_step));
        // The paper's reduction notes the states that the lanes going on select in for the
        // first time (the scalar `Improved::select`).
        if let Some(flags) = visited_flags {
            // SAFETY: states in range; the table has one `u32` per state.
            let unvisited = v.eq(unsafe { v.u32s(flags, v.index(states)) }, zero);
            let first_visits = v.bits(v.and_not_m(unvisited, ended));
            if first_visits != 0 {
                let now = v.store(states);
                for i in (0..W).filter(|i| first_visits & (1 << i) != 0) {
                    // SAFETY: states in range; no other reference to the flags is used while
                    // the kernel runs.
                    unsafe { *visited[i].add(now[i] as usize) = 1 };
                    if let Some((_, newly_visited)) = lanes[i].learner.visits.as_mut() {
                        newly_visited.push(now[i] as usize);
                    }
                }
            }
        }
        // SAFETY: states in range; the table has 4 bytes per state.
        let kept = allowed.map(|allowed| unsafe { allowed_moves(v, allowed, v.index(states)) });
        actions = match behaviour_rows {
            None => next_actions,
            Some(rows) => epsilon_greedy(
                v,
                &mut generators,
                preferences(states, rows),
                explore_below,
                v.not_m(ended),
                kept,
            ),
        };
        let ended = v.bits(ended);
        if ended != 0 {
            break (ended, v.bits(terminal), v.bits(at_goal));
        }
    };
    let [w0, w1, w2, w3] = generators.0;
    let exit = Exit {
        words: [v.store(w0), v.store(w1), v.store(w2), v.store(w3)],
        states: v.store(states),
        actions: v.store(actions),
        steps: v.store(steps),
        collisions: v.store(collisions),
        discounted_return: v.store_f(discounted_return),
        discount: v.store_f(discount),
        settled: v.bits(settled),
        ended,
        terminal,
        arrived,
    };
    hand_back(lanes, exit)
}

/// Where a kernel leaves its `W` lanes, lane by lane (bit `i` of a mask for lane `i`).
struct Exit<const W: usize> {
    /// The generators' four words.
    words: [[u64; W]; 4],
    states: [u64; W],
    actions: [u64; W],
    steps: [u64; W],
    collisions: [u64; W],
    discounted_return: [f64; W],
    discount: [f64; W],
    settled: u8,
    /// The lanes whose episode ended, and of those the ones that ended on a terminal step and
    /// the ones whose last step arrived at the goal.
    ended: u8,
    terminal: u8,
    arrived: u8,
}

/// Writes `exit` back to the lanes, as their scalar steps would have left them; returns the
/// mask of the lanes whose episode ended.
fn hand_back<const W: usize>(lanes: &mut [WideLane<'_>; W], exit: Exit<W>) -> u8 {
    let Exit {
        words,
        states,
        actions,
        steps,
        collisions,
        discounted_return,
        discount,
        settled,
        ended,
        terminal,
        arrived,
    } = exit;
    for (i, lane) in lanes.iter_mut().enumerate() {
        *lane.rng = [words[0][i], words[1][i], words[2][i], words[3][i]];
        *lane.state = states[i] as usize;
        *lane.action = actions[i] as usize;
        *lane.discount = discount[i];
        *lane.discount_settled = settled & (1 << i) != 0;
        let stats = &mut *lane.stats;
        stats.steps = steps[i] as usize;
        stats.collisions = collisions[i] as usize;
        stats.discounted_return = discounted_return[i];
        if ended & (1 << i) != 0 {
            stats.reached_goal = *lane.state == lane.mdp.goal();
            stats.truncated = terminal & (1 << i) == 0;
            *lane.arrived = arrived & (1 << i) != 0;
        }
    }
    ended
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng;
    use proptest::prelude::*;

    proptest! {
        /// The kernel's integer test of a draw against ε is the scalar `rng::unit(bits) < ε`.
        #[test]
        fn the_explore_bound_is_the_scalar_test(
            bits in any::<u64>(),
            epsilon in prop_oneof![
                Just(0.0), Just(1.0), Just(0.1), Just(0.05), Just(f64::NAN), Just(1.5),
                Just(-0.1), Just(f64::MIN_POSITIVE), (0.0..1.0f64),
            ],
        ) {
            let below = ((bits >> 11) as i64) < explore_bound(epsilon);
            prop_assert_eq!(below, rng::unit(bits) < epsilon, "{:#x} against {}", bits, epsilon);
        }
    }

    /// At the bound itself: the draws just below, at and above ε · 2⁵³.
    #[test]
    fn draws_next_to_epsilon_fall_where_the_scalar_test_puts_them() {
        for epsilon in [0.1, 0.3, 0.5, 1.0 / 3.0] {
            let edge = explore_bound(epsilon) as u64;
            for k in [edge - 1, edge, edge + 1] {
                let bits = k << 11;
                assert_eq!(
                    ((bits >> 11) as i64) < explore_bound(epsilon),
                    rng::unit(bits) < epsilon,
                    "{k} against {epsilon}"
                );
            }
            assert!(rng::unit((edge - 1) << 11) < epsilon && rng::unit(edge << 11) >= epsilon);
        }
    }
}
