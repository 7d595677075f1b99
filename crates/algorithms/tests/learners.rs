//! Learner behaviour on crafted and random maps: updates, determinism, convergence, and the
//! failure modes of the paper's literal readings (docs/paper.md, "Readings").

use proptest::prelude::*;
use std::io::Write;

use qpath_algorithms::{
    Algorithm, Arithmetic, Backend, EpisodeStats, Kernel, NoObserver, Observer, Planner, Policy,
    greedy_path, plan, train, train_lanes, train_lanes_steps, train_steps,
};
use qpath_environments::{
    Cell, CollisionMode, Connectivity, Family, Grid, Mdp, MdpConfig, far_endpoints, generate,
    parse_map,
};

fn mdp(map: &str, start: Cell, goal: Cell, collision: CollisionMode, step_cap: usize) -> Mdp {
    let grid = parse_map(map, "test.map".as_ref()).unwrap();
    let config = MdpConfig {
        connectivity: Connectivity::Four,
        collision,
        step_cap,
    };
    Mdp::new(grid, start, goal, config).unwrap()
}

fn algorithm(name: &str, params: &[(&str, &str)]) -> Algorithm {
    Algorithm::from_params(name, params).unwrap()
}

/// The arithmetic of the tests that are not about it: both give the same bits, which the lanes
/// tests below check under every backend.
const HW: Arithmetic = Arithmetic::Hardware;

/// The scalar loop, for the tests of lanes that are not about the kernels.
const SCALAR: fn() -> Backend = || Backend::scalar(HW);

/// Every backend this CPU supports, each kernel in both arithmetics. The kernels this CPU lacks
/// are named on stderr (written past the test harness's capture, so `cargo test` shows it).
fn backends() -> Vec<Backend> {
    let mut supported = Vec::new();
    for kernel in Kernel::ALL {
        if !kernel.supported() {
            let _ = writeln!(
                std::io::stderr(),
                "lanes tests: skipping the {} kernel, which this CPU does not support",
                kernel.name()
            );
        }
        for arithmetic in Arithmetic::ALL {
            supported.extend(Backend::new(kernel, arithmetic).ok());
        }
    }
    supported
}

/// The lanes `backend`'s vector kernel steps together, as documented on `Kernel`.
fn kernel_width(backend: Backend) -> Option<usize> {
    match (backend.kernel(), backend.arithmetic()) {
        (Kernel::Scalar, _) | (Kernel::Avx2, Arithmetic::Emulated) => None,
        (Kernel::Avx2, Arithmetic::Hardware) => Some(4),
        (Kernel::Avx512, _) => Some(8),
    }
}

#[test]
fn q_learning_first_update_matches_hand_computation() {
    // One episode on a 2-cell corridor with terminal collisions: the first action either
    // reaches the goal (Q = α·1) or bumps (Q = α·(−1)); every other entry stays 0.
    let corridor = mdp(
        "..\n",
        Cell::new(0, 0),
        Cell::new(1, 0),
        CollisionMode::Terminate,
        10,
    );
    let trained = train(
        &corridor,
        &algorithm("q-learning", &[("alpha", "0.25")]),
        1,
        3,
        HW,
        &mut NoObserver,
    );
    let q: Vec<f64> = (0..4).map(|a| trained.policy.q(0, a)).collect();
    let nonzero: Vec<f64> = q.iter().copied().filter(|v| *v != 0.0).collect();
    assert_eq!(nonzero.len(), 1, "{q:?}");
    assert!(nonzero[0] == 0.25 || nonzero[0] == -0.25, "{q:?}");
    assert_eq!(trained.env_steps, 1);
}

#[test]
fn q_learning_converges_to_the_bellman_fixed_point() {
    // 1×3 corridor, stay on collision: Q*(1,right) = 1, Q*(0,right) = γ, Q*(0,left) = −1 + γ².
    let corridor = mdp(
        "...\n",
        Cell::new(0, 0),
        Cell::new(2, 0),
        CollisionMode::Stay,
        50,
    );
    let params = [("alpha", "0.5"), ("epsilon", "0.5")];
    let trained = train(
        &corridor,
        &algorithm("q-learning", &params),
        3000,
        1,
        HW,
        &mut NoObserver,
    );
    let (up, left, right) = (0, 2, 3);
    let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
    assert!(close(trained.policy.q(1, right), 1.0));
    assert!(close(trained.policy.q(0, right), 0.9));
    assert!(close(trained.policy.q(0, left), -1.0 + 0.9 * 0.9));
    assert!(close(trained.policy.q(1, up), -1.0 + 0.9 * 1.0));
}

const ROOMS: &str = "\
.........
.###.###.
.#.....#.
.#.###.#.
...#.#...
.#.#.#.#.
.#.....#.
.###.###.
.........
";

/// `ROOMS` from the corner to the centre, wall bumps staying put.
fn rooms() -> Mdp {
    mdp(
        ROOMS,
        Cell::new(0, 0),
        Cell::new(4, 4),
        CollisionMode::Stay,
        300,
    )
}

#[test]
fn every_learner_is_deterministic_under_a_seed() {
    let world = rooms();
    for name in qpath_algorithms::learner_names() {
        let algo = algorithm(name, &[("alpha", "0.3")]);
        let a = train(&world, &algo, 200, 42, HW, &mut NoObserver);
        let b = train(&world, &algo, 200, 42, HW, &mut NoObserver);
        let c = train(&world, &algo, 200, 43, HW, &mut NoObserver);
        let table = |t: &qpath_algorithms::Trained| -> Vec<u64> {
            (0..world.n_states())
                .flat_map(|s| (0..4).map(move |a| (s, a)))
                .map(|(s, a)| t.policy.q(s, a).to_bits())
                .collect()
        };
        assert_eq!(a.env_steps, b.env_steps, "{name}");
        assert_eq!(table(&a), table(&b), "{name}: same seed, same Q");
        assert_ne!(table(&a), table(&c), "{name}: another seed, another run");
    }
}

/// One call an observer gets, as plain data.
#[derive(Clone, PartialEq, Debug)]
struct Seen {
    episode: usize,
    stats: EpisodeStats,
    path: Vec<usize>,
    visit_sum: u64,
    /// Q(s, 0) along the path, as bits.
    values: Vec<u64>,
}

/// Every call an observer gets.
#[derive(Default, Clone, PartialEq, Debug)]
struct Transcript(Vec<Seen>);

impl Observer for Transcript {
    fn wants_path(&mut self, episode: usize) -> bool {
        episode.is_multiple_of(3)
    }
    fn on_episode(
        &mut self,
        episode: usize,
        stats: &EpisodeStats,
        path: &[usize],
        visits: &[u32],
        policy: &dyn Policy,
    ) {
        let values = path.iter().map(|&s| policy.q(s, 0).to_bits()).collect();
        self.0.push(Seen {
            episode,
            stats: *stats,
            path: path.to_vec(),
            visit_sum: visits.iter().map(|&v| u64::from(v)).sum(),
            values,
        });
    }
}

#[test]
fn lanes_give_every_seed_the_run_it_gets_alone() {
    let world = rooms();
    // Five seeds: lanes end at different episodes' steps and leave the rotation one by one.
    let seeds = [42, 7, 1000, 3, 99];
    for name in qpath_algorithms::learner_names() {
        let algo = algorithm(name, &[("alpha", "0.3")]);
        let mut together = vec![Transcript::default(); seeds.len()];
        let lanes = train_lanes(&world, &algo, 60, &seeds, SCALAR(), &mut together);
        for ((seed, lane), transcript) in seeds.iter().zip(&lanes).zip(&together) {
            let mut alone = Transcript::default();
            let single = train(&world, &algo, 60, *seed, HW, &mut alone);
            assert_eq!(lane.env_steps, single.env_steps, "{name}, seed {seed}");
            assert_eq!(transcript.0.len(), 60, "{name}, seed {seed}");
            assert_eq!(*transcript, alone, "{name}, seed {seed}: same episodes");
            let q = |run: &qpath_algorithms::Trained| -> Vec<u64> {
                (0..world.n_states() * 4)
                    .map(|i| run.policy.q(i / 4, i % 4).to_bits())
                    .collect()
            };
            assert_eq!(q(lane), q(&single), "{name}, seed {seed}: same Q");
        }
    }
}

/// Every episode's stats, bit for bit, and a sum of Q values' bits at episode ends, from an
/// observer that asks for no visits and for the path of every `paths_every`-th episode only
/// (0: none): the vector kernels step only lanes that record neither, so recording
/// episodes hand lanes between the kernel and the scalar loop mid-run.
#[derive(Default, Clone, PartialEq, Debug)]
struct StatsTranscript {
    paths_every: usize,
    episodes: Vec<EpisodeBits>,
}

#[derive(Clone, PartialEq, Debug)]
struct EpisodeBits {
    episode: usize,
    stats: EpisodeStats,
    total_reward: u64,
    discounted_return: u64,
    path: Vec<usize>,
    q_bits_sum: u64,
}

impl Observer for StatsTranscript {
    fn wants_path(&mut self, episode: usize) -> bool {
        self.paths_every != 0 && episode.is_multiple_of(self.paths_every)
    }
    fn wants_visits(&self) -> bool {
        false
    }
    fn on_episode(
        &mut self,
        episode: usize,
        stats: &EpisodeStats,
        path: &[usize],
        _: &[u32],
        policy: &dyn Policy,
    ) {
        self.episodes.push(EpisodeBits {
            episode,
            stats: *stats,
            total_reward: stats.total_reward.to_bits(),
            discounted_return: stats.discounted_return.to_bits(),
            path: path.to_vec(),
            q_bits_sum: (0..64)
                .map(|s| policy.q(s, s % 4).to_bits())
                .fold(0, u64::wrapping_add),
        });
    }
}

/// Every Q entry's bits.
fn q_bits(run: &qpath_algorithms::Trained, world: &Mdp) -> Vec<u64> {
    (0..world.n_states() * 4)
        .map(|i| run.policy.q(i / 4, i % 4).to_bits())
        .collect()
}

/// A learner's name and parameters.
type Learner = (&'static str, &'static [(&'static str, &'static str)]);

/// The learners of the kernel tests, with whether the vector kernels step them.
const KERNEL_LEARNERS: [(Learner, bool); 15] = [
    (("q-learning", &[]), true),
    (("sarsa", &[]), true),
    (("expected-sarsa", &[]), true),
    (("double-q", &[]), true),
    (("haql", &[]), true),
    (("shaped-ql", &[]), true),
    (
        (
            "improved-ql",
            &[("heuristic_use", "bonus"), ("reduction", "off")],
        ),
        true,
    ),
    (
        (
            "improved-ql",
            &[("heuristic_use", "penalty"), ("reduction", "off")],
        ),
        true,
    ),
    // An ε that differs from lane to lane once they are at different episodes.
    (
        (
            "q-learning",
            &[
                ("epsilon_schedule", "linear"),
                ("epsilon_decay_episodes", "20"),
                ("epsilon", "0.5"),
            ],
        ),
        true,
    ),
    // The reductions: moves deleted as the learner visits states, or before it starts.
    (
        (
            "improved-ql",
            &[("heuristic_use", "penalty"), ("reduction", "paper")],
        ),
        true,
    ),
    (
        (
            "improved-ql",
            &[
                ("heuristic_use", "potential"),
                ("reduction", "paper-bump-guard"),
            ],
        ),
        true,
    ),
    (
        (
            "improved-ql",
            &[("heuristic_use", "bonus"), ("reduction", "safe")],
        ),
        true,
    ),
    // No kernel: the lanes in the scalar loop.
    (
        (
            "improved-ql",
            &[("heuristic_use", "action-bias"), ("reduction", "paper")],
        ),
        false,
    ),
    (("dyna-q", &[]), false),
    (("rnh-ql", &[]), false),
];

/// The seeds of the kernel tests: the first four for the AVX2 kernel's lanes, all eight for the
/// AVX-512 one's. Each test runs both counts, so on either CPU one is the kernel and the other
/// the scalar loop.
const KERNEL_SEEDS: [u64; 8] = [42, 7, 1000, 3, 99, 5, 6, 123_456_789];

/// The lane counts of the kernels: AVX2's and AVX-512's.
const KERNEL_WIDTHS: [usize; 2] = [4, 8];

/// The rooms map whose episodes also end on a collision.
fn rooms_ending_on_collisions() -> Mdp {
    mdp(
        ROOMS,
        Cell::new(0, 0),
        Cell::new(4, 4),
        CollisionMode::Terminate,
        300,
    )
}

/// A generated `size`×`size` warehouse between its far corners, 4-connected.
fn warehouse(size: usize, seed: u64, step_cap: usize) -> Mdp {
    let grid = generate(Family::Warehouse, size, size, seed).unwrap();
    let (start, goal) = far_endpoints(&grid).unwrap();
    let config = MdpConfig {
        connectivity: Connectivity::Four,
        collision: CollisionMode::Stay,
        step_cap,
    };
    Mdp::new(grid, start, goal, config).unwrap()
}

/// Four and eight lanes of every learner the vector kernels step (AVX2's four lanes or
/// AVX-512's eight, whichever the CPU runs), and of two they do not, against each seed alone:
/// the same episodes (stats, and the paths of those recorded) and the same Q table, bit for
/// bit. In both collision modes; on a map where episodes end early and often; from subnormal Q
/// values of both signs, where every product takes the hardware's path, the AVX-512 kernel's
/// integer one or the scalar loop's; with lanes that record paths now and
/// then; and on a warehouse whose episodes run past step 7051, where γᵗ settles, at α = 0.3.
#[test]
fn kernel_lanes_give_every_seed_the_run_it_gets_alone() {
    for name in qpath_algorithms::learner_names() {
        let covered = KERNEL_LEARNERS.iter().any(|((n, _), _)| *n == name);
        assert!(covered, "{name} has no entry in KERNEL_LEARNERS");
    }
    let stay = rooms();
    let terminate = rooms_ending_on_collisions();
    let warehouse = warehouse(48, 3, 9000);
    let mut longest_episode = 0;
    for backend in backends() {
        let cpu_kernel =
            qpath_algorithms::kernel_lanes(&algorithm("q-learning", &[]), &stay, backend);
        assert_eq!(cpu_kernel, kernel_width(backend), "{backend:?}");
        for (world, alpha, q_init, episodes, paths_every) in [
            (&stay, "0.5", 0.0, 80, 0),
            (&stay, "0.5", 0.0, 80, 7),
            (&terminate, "0.5", 0.0, 80, 0),
            (&stay, "0.5", 3e-310, 6, 0),
            (&stay, "0.5", -2.5e-312, 6, 0),
            (&warehouse, "0.3", 0.0, 3, 0),
        ] {
            for ((name, params), has_kernel) in KERNEL_LEARNERS {
                let mut algo = algorithm(name, &[&[("alpha", alpha)], params].concat());
                algo.common.q_init = q_init;
                let case = format!("{name} {params:?}, α = {alpha}, Q₀ = {q_init:e}, {backend:?}");
                assert_eq!(
                    qpath_algorithms::kernel_lanes(&algo, world, backend),
                    cpu_kernel.filter(|_| has_kernel),
                    "{case}"
                );
                for seeds in KERNEL_WIDTHS.map(|width| &KERNEL_SEEDS[..width]) {
                    let observer = StatsTranscript {
                        paths_every,
                        episodes: Vec::new(),
                    };
                    let mut together = vec![observer.clone(); seeds.len()];
                    let lanes = train_lanes(world, &algo, episodes, seeds, backend, &mut together);
                    for ((seed, lane), transcript) in seeds.iter().zip(&lanes).zip(&together) {
                        let mut alone = observer.clone();
                        let arithmetic = backend.arithmetic();
                        let single = train(world, &algo, episodes, *seed, arithmetic, &mut alone);
                        let case = format!("{case}, seed {seed}");
                        assert_eq!(lane.env_steps, single.env_steps, "{case}");
                        assert_eq!(transcript.episodes.len(), episodes, "{case}");
                        assert_eq!(*transcript, alone, "{case}: same episodes");
                        assert_eq!(
                            q_bits(lane, world),
                            q_bits(&single, world),
                            "{case}: same Q"
                        );
                        longest_episode = transcript
                            .episodes
                            .iter()
                            .fold(longest_episode, |longest, e| longest.max(e.stats.steps));
                    }
                }
            }
        }
    }
    assert!(
        longest_episode > 7051,
        "no episode reached γᵗ's fixed point"
    );
}

/// Four and eight lanes on three maps of different sizes, goals and collision modes
/// (`train_lanes_on`, as the runner packs a map set's leftover seeds into one kernel), each lane
/// against its seed alone on its map: the same episodes and the same Q table.
#[test]
fn kernel_lanes_on_different_maps_give_every_seed_its_run_there() {
    let (stay, terminate) = (rooms(), rooms_ending_on_collisions());
    let warehouse = warehouse(24, 5, 2000);
    let worlds = [&stay, &warehouse, &terminate];
    for backend in backends() {
        for seeds in KERNEL_WIDTHS.map(|width| &KERNEL_SEEDS[..width]) {
            let mdps: Vec<&Mdp> = (0..seeds.len()).map(|i| worlds[i % worlds.len()]).collect();
            for ((name, params), _) in KERNEL_LEARNERS {
                let algo = algorithm(name, &[&[("alpha", "0.5")], params].concat());
                let observer = StatsTranscript {
                    paths_every: 0,
                    episodes: Vec::new(),
                };
                let mut together = vec![observer.clone(); seeds.len()];
                let lanes = qpath_algorithms::train_lanes_on(
                    &mdps,
                    &algo,
                    40,
                    seeds,
                    backend,
                    &mut together,
                );
                for (((seed, world), lane), transcript) in
                    seeds.iter().zip(&mdps).zip(&lanes).zip(&together)
                {
                    let mut alone = observer.clone();
                    let single = train(world, &algo, 40, *seed, backend.arithmetic(), &mut alone);
                    let case = format!(
                        "{name} {params:?}, seed {seed} of {}, {backend:?}",
                        seeds.len()
                    );
                    assert_eq!(*transcript, alone, "{case}: same episodes");
                    assert_eq!(
                        q_bits(lane, world),
                        q_bits(&single, world),
                        "{case}: same Q"
                    );
                }
            }
        }
    }
}

/// Four and eight lanes with a budget of env steps (`train_lanes_steps`, as `qpath bench`), each
/// lane against `train_steps` of its seed.
#[test]
fn kernel_lanes_of_a_step_budget_give_every_seed_its_run() {
    let world = rooms();
    for backend in backends() {
        for width in KERNEL_WIDTHS {
            let seeds: Vec<u64> = (11..11 + width as u64).collect();
            for ((name, params), _) in KERNEL_LEARNERS {
                let algo = algorithm(name, &[&[("alpha", "0.3")], params].concat());
                let lanes = train_lanes_steps(&world, &algo, 5_000, &seeds, backend);
                for (seed, lane) in seeds.iter().zip(&lanes) {
                    let arithmetic = backend.arithmetic();
                    let single =
                        train_steps(&world, &algo, 5_000, *seed, arithmetic, &mut NoObserver);
                    let case = format!("{name} {params:?}, seed {seed} of {width}, {backend:?}");
                    assert_eq!(lane.env_steps, 5_000, "{case}");
                    assert_eq!(
                        q_bits(lane, &world),
                        q_bits(&single, &world),
                        "{case}: same Q"
                    );
                }
            }
        }
    }
}

/// Every episode's total reward, worked out at its end from its counts, against Eq. 1 read off
/// its path: a step that stays put bumped (−1), one onto the goal from elsewhere arrived (+1).
/// In one lane, in the kernels' 4 and 8, in both collision modes, and from a start on the goal,
/// where an episode can end there without arriving (a bump in terminate mode, or the cap).
#[test]
fn total_rewards_are_the_sums_of_the_steps_rewards() {
    // 64 cells at least: the transcript sums Q over the first 64 states.
    let row = format!("{}\n", ".".repeat(64));
    let corridor = |collision| mdp(&row, Cell::new(0, 0), Cell::new(0, 0), collision, 12);
    let worlds = [
        rooms(),
        rooms_ending_on_collisions(),
        corridor(CollisionMode::Terminate),
        corridor(CollisionMode::Stay),
    ];
    let mut arrivals = 0;
    for world in &worlds {
        for name in ["q-learning", "sarsa", "double-q", "dyna-q"] {
            let algo = algorithm(name, &[("alpha", "0.5")]);
            for seeds in [&KERNEL_SEEDS[..1], &KERNEL_SEEDS[..4], &KERNEL_SEEDS[..]] {
                let observer = StatsTranscript {
                    paths_every: 1,
                    episodes: Vec::new(),
                };
                let mut transcripts = vec![observer; seeds.len()];
                train_lanes(world, &algo, 30, seeds, Backend::best(HW), &mut transcripts);
                for episode in transcripts.iter().flat_map(|t| &t.episodes) {
                    let rewards = episode.path.windows(2).map(|pair| {
                        if pair[0] == pair[1] {
                            -1.0
                        } else if pair[1] == world.goal() {
                            arrivals += 1;
                            1.0
                        } else {
                            0.0
                        }
                    });
                    let sum: f64 = rewards.fold(0.0, |sum, r| sum + r);
                    let case =
                        format!("{name}, {} lanes, episode {}", seeds.len(), episode.episode);
                    assert_eq!(episode.total_reward, sum.to_bits(), "{case}");
                }
            }
        }
    }
    assert!(arrivals > 0, "no episode arrived at a goal");
}

#[test]
fn bonus_reading_learns_loops_penalty_does_not() {
    // An open room: a progress bonus pays w per step toward the goal and nothing back, so a
    // step-away-step-back cycle is worth w/(1−γ²) ≈ 5.3 > the goal's 1. The agent learns to loop.
    let room = ".......\n.......\n.......\n.......\n.......\n";
    let world = mdp(
        room,
        Cell::new(0, 4),
        Cell::new(6, 0),
        CollisionMode::Stay,
        200,
    );
    let episodes = 3000;
    let bonus = algorithm(
        "improved-ql",
        &[
            ("heuristic_use", "bonus"),
            ("weight", "1"),
            ("alpha", "0.2"),
        ],
    );
    let looped = train(&world, &bonus, episodes, 5, HW, &mut NoObserver);
    assert_eq!(
        greedy_path(&world, looped.policy.as_ref()).length,
        None,
        "bonus reading must loop"
    );
    let penalty = algorithm(
        "improved-ql",
        &[
            ("heuristic_use", "penalty"),
            ("weight", "1"),
            ("alpha", "0.2"),
        ],
    );
    let fine = train(&world, &penalty, episodes, 5, HW, &mut NoObserver);
    assert_eq!(
        greedy_path(&world, fine.policy.as_ref()).length,
        Some(world.optimal_length())
    );
}

#[test]
fn paper_reduction_disconnects_a_u_trap_safe_reduction_does_not() {
    // The goal is above a cup; the shortest path first leaves the cup downward (away from the goal).
    let cup = "...G...\n.#####.\n.#...#.\n.#...#.\n.......\n";
    let world = mdp(
        cup,
        Cell::new(3, 3),
        Cell::new(3, 0),
        CollisionMode::Stay,
        300,
    );
    // Down, three across, four up, three back: 11.
    assert_eq!(world.optimal_length(), 11.0);
    let base = [("heuristic_use", "penalty"), ("alpha", "0.3")];
    let paper = algorithm("improved-ql", &[base[0], base[1], ("reduction", "paper")]);
    let mut reached_late = 0;
    struct Count<'a>(&'a mut usize, usize);
    impl qpath_algorithms::Observer for Count<'_> {
        fn on_episode(
            &mut self,
            e: usize,
            s: &qpath_algorithms::EpisodeStats,
            _: &[usize],
            _: &[u32],
            _: &dyn qpath_algorithms::Policy,
        ) {
            if e >= self.1 && s.reached_goal {
                *self.0 += 1;
            }
        }
    }
    let pruned = train(
        &world,
        &paper,
        2000,
        9,
        HW,
        &mut Count(&mut reached_late, 1000),
    );
    assert_eq!(greedy_path(&world, pruned.policy.as_ref()).length, None);
    assert_eq!(reached_late, 0, "once pruned, no episode reaches the goal");
    let safe = algorithm("improved-ql", &[base[0], base[1], ("reduction", "safe")]);
    let kept = train(&world, &safe, 2000, 9, HW, &mut NoObserver);
    assert_eq!(greedy_path(&world, kept.policy.as_ref()).length, Some(11.0));
}

#[test]
fn greedy_euclidean_descent_is_trapped_on_the_workshop() {
    let path = format!("{}/../../experiments/maps/workshop.map", manifest_dir());
    let grid = qpath_environments::load_map(path.as_ref()).unwrap();
    let (start, goal) = (Cell::new(23, 22), Cell::new(9, 3));
    let mut here = start;
    loop {
        let best = grid
            .neighbours(here, Connectivity::Four)
            .map(|(c, _)| c)
            .min_by(|a, b| a.euclidean(goal).total_cmp(&b.euclidean(goal)))
            .unwrap();
        if best.euclidean(goal) >= here.euclidean(goal) {
            break;
        }
        here = best;
    }
    assert_ne!(
        here, goal,
        "greedy descent must get stuck in the concave bay"
    );
    assert_eq!(here, Cell::new(15, 19));
    let optimal = plan(&grid, start, goal, Connectivity::Four, Planner::Bfs).unwrap();
    assert_eq!(optimal.length, 43.0);
}

#[test]
fn potential_shaping_keeps_the_optimal_path_but_learns_it_slowly() {
    // A map where the shortest path first moves away from the goal as the crow flies. Shaping
    // with Φ = −w·D (Euclidean) leaves the optimum unchanged (Ng et al. 1999), and shaped-ql
    // gets there, but only after about 11 600 episodes where plain Q-learning needs 20. An
    // independent Python loop agrees: 14 of 20 seeds optimal after 6000 episodes, with w = 0.1
    // and with w = 1e-9 alike (positive shaping on every step removes the random tie-breaking
    // that drives Q-learning's early exploration), against 19 of 20 without shaping.
    let map = "...#..\n.#....\n..#...\n...#..\n......\n......\n";
    let world = mdp(
        map,
        Cell::new(1, 2),
        Cell::new(3, 1),
        CollisionMode::Stay,
        400,
    );
    assert_eq!(world.optimal_length(), 7.0);
    let params = [("alpha", "0.5"), ("epsilon", "0.5")];
    let shaped = train(
        &world,
        &algorithm("shaped-ql", &params),
        30000,
        11,
        HW,
        &mut NoObserver,
    );
    assert_eq!(
        greedy_path(&world, shaped.policy.as_ref()).length,
        Some(7.0)
    );
    let early = train(
        &world,
        &algorithm("shaped-ql", &params),
        6000,
        11,
        HW,
        &mut NoObserver,
    );
    assert_eq!(greedy_path(&world, early.policy.as_ref()).length, Some(9.0));
    let plain = train(
        &world,
        &algorithm("q-learning", &params),
        6000,
        11,
        HW,
        &mut NoObserver,
    );
    assert_eq!(greedy_path(&world, plain.policy.as_ref()).length, Some(7.0));
}

fn random_world() -> impl Strategy<Value = (Grid, Cell, Cell)> {
    (
        proptest::collection::vec(proptest::bool::weighted(0.2), 36),
        0usize..36,
        0usize..36,
    )
        .prop_filter_map(
            "endpoints must be free, distinct and joined",
            |(blocked, s, g)| {
                let grid = Grid::from_blocked(6, 6, blocked);
                let (start, goal) = (grid.cell(s), grid.cell(g));
                let joined = start != goal
                    && plan(&grid, start, goal, Connectivity::Four, Planner::Bfs).is_some();
                joined.then_some((grid, start, goal))
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    // Off-policy learners converge to Q* whatever the behaviour, as long as it keeps trying every
    // action: ε = 1 makes that certain. With a greedier ε the claim is about exploration, not
    // about the learners, and it fails often: a separate Python loop on maps this test found gave
    // Q-learning 37/40 optimal seeds at ε = 0.2 and Dyna-Q 11/20 (17/20 without planning, since
    // planning makes the greedy half of ε-greedy follow the known route more reliably).
    #[test]
    fn convergent_learners_find_the_optimal_path((grid, start, goal) in random_world()) {
        let config = MdpConfig { connectivity: Connectivity::Four, collision: CollisionMode::Stay, step_cap: 400 };
        let world = Mdp::new(grid, start, goal, config).unwrap();
        for name in ["q-learning", "dyna-q", "shaped-ql"] {
            let algo = algorithm(name, &[("alpha", "0.5"), ("epsilon", "1")]);
            let trained = train(&world, &algo, 2000, 11, HW, &mut NoObserver);
            let length = greedy_path(&world, trained.policy.as_ref()).length;
            prop_assert_eq!(length, Some(world.optimal_length()), "{} from {} to {}", name, start, goal);
        }
    }
}

/// The package folder, read when the test runs (cargo sets it), not baked in at compile time,
/// so a build shared between checkouts never reads another checkout's files.
fn manifest_dir() -> String {
    std::env::var("CARGO_MANIFEST_DIR").expect("run through cargo")
}

/// Seeds (of 10 per map) whose greedy path after 2000 episodes at the paper's α, ε, γ is within
/// 10% of optimal, per map: generated `family` maps `size`×`size`, `map_seeds`, far endpoints.
fn rnh_successes(
    family: qpath_environments::Family,
    size: usize,
    map_seeds: std::ops::Range<u64>,
    params: &[(&str, &str)],
) -> Vec<usize> {
    let learner = algorithm("rnh-ql", params);
    map_seeds
        .map(|map_seed| {
            let grid = qpath_environments::generate(family, size, size, map_seed).unwrap();
            let (start, goal) = qpath_environments::far_endpoints(&grid).unwrap();
            let config = MdpConfig {
                connectivity: Connectivity::Four,
                collision: CollisionMode::Stay,
                step_cap: 1000,
            };
            let world = Mdp::new(grid, start, goal, config).unwrap();
            (0..10)
                .filter(|&seed| {
                    let run = train(&world, &learner, 2000, seed, HW, &mut NoObserver);
                    greedy_path(&world, run.policy.as_ref())
                        .length
                        .is_some_and(|l| l <= 1.1 * world.optimal_length())
                })
                .count()
        })
        .collect()
}

#[test]
fn rnh_ql_at_its_defaults_learns_open_maps_and_warehouses() {
    // On open 20×20 maps (10% obstacles) and the warehouse family, the greedy
    // path within 10% of optimal in at least 80% of seeds (over each family's maps), at the
    // learner's defaults. These are the maps the defaults were chosen on; the `rnh` spec checks
    // them on others. The exact counts pin the runs: one open map (seed 2) is learned in only 6
    // of 10 seeds at this α.
    use qpath_environments::Family;
    let open = rnh_successes(Family::Random { density: 0.1 }, 20, 0..5, &[]);
    assert!(open.iter().sum::<usize>() >= 40, "{open:?}");
    assert_eq!(open, [10, 10, 6, 10, 9]);
    let warehouses = rnh_successes(Family::Warehouse, 32, 0..3, &[]);
    assert!(warehouses.iter().sum::<usize>() >= 24, "{warehouses:?}");
    assert_eq!(warehouses, [10, 10, 10]);
    // The first reconstruction (spacing 2, σ = 1.5, Φ = −w·D/D_max of the Euclidean distance)
    // learns almost nothing on the same open maps: the linear potential rewards cycles and
    // the wide Gaussians blur the values of neighbouring cells.
    let first = [
        ("rbf_spacing", "2"),
        ("rbf_width", "1.5"),
        ("potential", "linear"),
        ("heuristic", "euclidean"),
    ];
    assert_eq!(
        rnh_successes(Family::Random { density: 0.1 }, 20, 0..5, &first),
        [2, 0, 0, 0, 0]
    );
}

/// The yardstick's Q table sum on the workshop (1 M steps, seed 7, collisions stay, cap 1000),
/// 4- and 8-connected: the values its first form gave (the number of moves read at run time), so
/// compiling it per number of moves changed none of its work.
#[test]
fn the_bare_loop_learns_what_it_always_learnt() {
    let path = format!("{}/../../experiments/maps/workshop.map", manifest_dir());
    let grid = qpath_environments::load_map(path.as_ref()).unwrap();
    for (connectivity, sum) in [
        (Connectivity::Four, -77.28180438994902f64),
        (Connectivity::Eight, -134.03230614595563),
    ] {
        let config = MdpConfig {
            connectivity,
            collision: CollisionMode::Stay,
            step_cap: 1000,
        };
        let workshop = Mdp::new(grid.clone(), Cell::new(23, 22), Cell::new(9, 3), config).unwrap();
        let learnt = qpath_algorithms::yardstick::bare_q_learning(&workshop, 1_000_000, 7);
        assert_eq!(
            learnt.to_bits(),
            sum.to_bits(),
            "{connectivity:?}: {learnt}"
        );
    }
}

/// The trap workshop of `fig1` (collisions stay, cap 1000).
fn trap_workshop() -> Mdp {
    let path = format!("{}/../../experiments/maps/workshop.map", manifest_dir());
    let grid = qpath_environments::load_map(path.as_ref()).unwrap();
    let config = MdpConfig {
        connectivity: Connectivity::Four,
        collision: CollisionMode::Stay,
        step_cap: 1000,
    };
    Mdp::new(grid, Cell::new(23, 22), Cell::new(9, 3), config).unwrap()
}

/// Every episode's stats, and how many reached the goal from `from` on, with their steps.
#[derive(Default)]
struct Episodes {
    stats: Vec<EpisodeStats>,
    from: usize,
    goals_from: usize,
    steps_from: usize,
}

impl Observer for Episodes {
    fn wants_visits(&self) -> bool {
        false
    }
    fn on_episode(
        &mut self,
        episode: usize,
        stats: &EpisodeStats,
        _: &[usize],
        _: &[u32],
        _: &dyn Policy,
    ) {
        self.stats.push(*stats);
        if episode >= self.from && stats.reached_goal {
            self.goals_from += 1;
            self.steps_from += stats.steps;
        }
    }
}

#[test]
fn bonus_and_action_bias_ignore_the_weight_until_the_first_arrival() {
    // Until a run first reaches the goal its only reward is a wall bump's −1, whose heuristic
    // term is 0 (there = here). action-bias's Q is plain Q-learning's, with no w in it, and it
    // ranks moves by w·progress, the same order for every w > 0; bonus's free-move values are w
    // times a quantity free of w. So every w makes the same choices from the same draws.
    let world = trap_workshop();
    for reading in ["bonus", "action-bias"] {
        let run = |w: &str| {
            let learner = algorithm(
                "improved-ql",
                &[
                    ("heuristic_use", reading),
                    ("reduction", "off"),
                    ("weight", w),
                ],
            );
            let mut seen = Episodes::default();
            let trained = train(&world, &learner, 300, 7, HW, &mut seen);
            (seen.stats, trained)
        };
        let (small, small_q) = run("0.001");
        assert!(
            small.iter().all(|e| !e.reached_goal),
            "{reading}: no arrival"
        );
        for w in ["1", "7.5"] {
            let (stats, q) = run(w);
            assert_eq!(stats, small, "{reading} at w = {w}: the same episodes");
            for state in 0..world.n_states() {
                for action in 0..world.n_actions() {
                    let (a, b) = (small_q.policy.q(state, action), q.policy.q(state, action));
                    match reading {
                        "action-bias" => assert_eq!(a.to_bits(), b.to_bits(), "Q holds no w"),
                        _ if world.target(state, action).is_some() && a != 0.0 => {
                            let ratio = b / a;
                            let expected = w.parse::<f64>().unwrap() / 0.001;
                            assert!(
                                (ratio / expected - 1.0).abs() < 1e-9,
                                "bonus's free-move values scale with w: {ratio} vs {expected}"
                            );
                        }
                        _ => {}
                    }
                }
            }
        }
    }
    // The control: the penalty reading's runs do depend on w.
    let penalty = |w: &str| {
        let learner = algorithm(
            "improved-ql",
            &[
                ("heuristic_use", "penalty"),
                ("reduction", "off"),
                ("weight", w),
            ],
        );
        let mut seen = Episodes::default();
        train(&world, &learner, 300, 7, HW, &mut seen);
        seen.stats
    };
    assert_ne!(penalty("0.001"), penalty("1"));
}

#[test]
fn rnh_ql_learning_walks_arrive_where_the_frozen_greedy_path_loops() {
    // fig1's seed 0 of RNH-QL. Its ε reaches 0 at episode 2000, so every later training episode
    // is greedy, and every one of them reaches the goal: the learner updates after every step,
    // so a walk that enters a loop lowers the values it just used and gets out. The greedy check
    // follows the same values frozen, and there the loop is a loop.
    let world = trap_workshop();
    let learner = algorithm("rnh-ql", &[]);
    let mut seen = Episodes {
        from: 2000,
        ..Episodes::default()
    };
    let trained = train(
        &world,
        &learner,
        5000,
        330_789_969_124_908_578,
        HW,
        &mut seen,
    );
    assert_eq!(seen.goals_from, 3000, "every greedy training walk arrives");
    let mean_steps = seen.steps_from as f64 / seen.goals_from as f64;
    assert!(
        mean_steps > 2.0 * world.optimal_length(),
        "the walks arrive by unlearning, far from the shortest path: {mean_steps}"
    );
    let frozen = greedy_path(&world, trained.policy.as_ref());
    assert_eq!(
        frozen.length, None,
        "the frozen greedy policy does not arrive"
    );
    let last = *frozen.states.last().unwrap();
    assert!(
        frozen.states[..frozen.states.len() - 1].contains(&last),
        "it stops on a revisited cell: a loop, not a wall"
    );
}
