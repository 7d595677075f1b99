//! Criterion benches of every learner's training loop on the workshop, a bare hand-written
//! Q-learning loop as the yardstick, the planners, and D* Lite replanning against fresh A*.
//! Each bench also checks its answer.

// criterion's macros expand to undocumented functions.
#![allow(missing_docs)]
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use qpath_algorithms::{
    ALGORITHM_NAMES, Algorithm, DStarLite, NoObserver, Planner, plan, train_steps,
};
use qpath_environments::{Cell, CollisionMode, Connectivity, Mdp, MdpConfig, load_map};
use rand::{Rng, SeedableRng};

const STEPS: u64 = 200_000;

fn workshop() -> Mdp {
    let path = format!("{}/../../experiments/maps/workshop.map", manifest_dir());
    let grid = load_map(path.as_ref()).expect("workshop map");
    let config = MdpConfig {
        connectivity: Connectivity::Four,
        collision: CollisionMode::Stay,
        step_cap: 1000,
    };
    Mdp::new(grid, Cell::new(23, 22), Cell::new(9, 3), config).expect("workshop MDP")
}

/// The yardstick: Q-learning written out by hand, same MDP, same work per step (one draw,
/// ε-greedy with random ties, one update), nothing shared with the library's loop.
fn bare_q_learning(mdp: &Mdp, steps: u64) -> f64 {
    let n_actions = mdp.n_actions();
    let mut q = vec![0.0f64; mdp.n_states() * n_actions];
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(1);
    let (alpha, gamma, epsilon) = (0.01, 0.9, 0.1);
    let mut state = mdp.start();
    let mut in_episode = 0;
    for _ in 0..steps {
        let bits = rng.next_u64();
        let row = &q[state * n_actions..(state + 1) * n_actions];
        let action = if ((bits >> 11) as f64 / (1u64 << 53) as f64) < epsilon {
            (bits & 3) as usize
        } else {
            let best = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let (mut ties, mut n_ties) = ([0usize; 4], 0);
            for (a, &value) in row.iter().enumerate() {
                if value == best {
                    ties[n_ties] = a;
                    n_ties += 1;
                }
            }
            ties[((bits & 0x7FF) as usize * n_ties) >> 11]
        };
        let outcome = mdp.step(state, action);
        let next_best = q[outcome.next * n_actions..(outcome.next + 1) * n_actions]
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        let target = if outcome.terminal {
            outcome.reward
        } else {
            outcome.reward + gamma * next_best
        };
        let entry = &mut q[state * n_actions + action];
        *entry += alpha * (target - *entry);
        in_episode += 1;
        state = if outcome.terminal || in_episode == 1000 {
            in_episode = 0;
            mdp.start()
        } else {
            outcome.next
        };
    }
    q.iter().sum()
}

fn learners(c: &mut Criterion) {
    let mdp = workshop();
    let mut group = c.benchmark_group("train_200k_steps");
    group.throughput(Throughput::Elements(STEPS));
    group.sample_size(10);
    group.bench_function("bare-q-learning", |b| {
        b.iter(|| bare_q_learning(&mdp, STEPS))
    });
    for name in ALGORITHM_NAMES {
        let algorithm = Algorithm::from_params(name, &[]).expect("defaults are valid");
        group.bench_function(name, |b| {
            b.iter(|| {
                let trained = train_steps(&mdp, &algorithm, STEPS, 1, &mut NoObserver);
                assert_eq!(trained.env_steps, STEPS);
                trained
            })
        });
    }
    group.finish();
}

fn planners(c: &mut Criterion) {
    let mdp = workshop();
    let grid = mdp.grid();
    let mut group = c.benchmark_group("plan_workshop");
    for planner in Planner::ALL {
        group.bench_function(planner.name(), |b| {
            b.iter(|| {
                let path = plan(
                    grid,
                    Cell::new(23, 22),
                    Cell::new(9, 3),
                    Connectivity::Four,
                    planner,
                )
                .expect("reachable");
                assert_eq!(path.length, 43.0);
                path
            })
        });
    }
    group.finish();
}

/// Replanning after a cell of the path is blocked and freed again: D* Lite's incremental
/// repairs against two fresh A* searches on the changed maps.
fn replanning(c: &mut Criterion) {
    let mdp = workshop();
    let (start, goal) = (Cell::new(23, 22), Cell::new(9, 3));
    let path = plan(mdp.grid(), start, goal, Connectivity::Four, Planner::AStar)
        .expect("reachable")
        .cells;
    let on_path = path[path.len() / 2];
    let mut group = c.benchmark_group("replan_workshop");
    let mut dstar = DStarLite::new(mdp.grid().clone(), start, goal, Connectivity::Four);
    group.bench_function("dstar-lite block+unblock", |b| {
        b.iter(|| {
            dstar.set_blocked(&[(on_path, true)]);
            let detour = dstar.cost();
            dstar.set_blocked(&[(on_path, false)]);
            assert_eq!(dstar.cost(), Some(43.0));
            detour
        })
    });
    let mut blocked = mdp.grid().clone();
    blocked.set_blocked(on_path, true);
    group.bench_function("astar fresh x2", |b| {
        b.iter(|| {
            let detour = plan(&blocked, start, goal, Connectivity::Four, Planner::AStar);
            let back = plan(mdp.grid(), start, goal, Connectivity::Four, Planner::AStar);
            assert_eq!(back.map(|p| p.length), Some(43.0));
            detour.map(|p| p.length)
        })
    });
    group.finish();
}

criterion_group! {
    name = benches;
    // plotters is built without system fonts (ab_glyph), so criterion's own plots are off.
    config = Criterion::default().without_plots();
    targets = learners, planners, replanning
}
criterion_main!(benches);

/// The package folder, read when the test runs (cargo sets it), not baked in at compile time,
/// so a build shared between checkouts never reads another checkout's files.
fn manifest_dir() -> String {
    std::env::var("CARGO_MANIFEST_DIR").expect("run through cargo")
}
