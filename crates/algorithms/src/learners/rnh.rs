//! `rnh-ql`: the paper's ref. [9] (Zhang, Duan, Wang, Cogn. Neurodyn. 11:245–258, 2017),
//! reconstructed from its abstract — an RBF network as the value function, reward shaping that
//! gives feedback in intermediate states, and a greedy exploitation strategy.
//!
//! Choices (the paper's body is not public): Gaussian RBFs on a square lattice over the cell
//! position, `spacing` cells apart with standard deviation `width`, cut at 3σ and normalised to
//! sum 1 per cell; one weight vector per action, Q(s,a) = Σₖ φₖ(s)·wₖₐ; the semi-gradient
//! Q-learning update wₖₐ += α·δ·φₖ(s); potential-based shaping (so it cannot change the optimal
//! policy), Φ = w·γ^(D−1) or Φ = −w·D/D_max ([`Potential`]) of a distance D; ε decaying
//! linearly to 0 (set in `params`), which is the "greedy exploitation" of the abstract.
//!
//! The defaults (spacing 1, σ = 0.4, Φ = γ^(D−1) of the free-space distance) come from the
//! sweep in `experiments/rnh.toml`: the network learns only when it is close to a table (a
//! cell's own centre carries 85% of its activation, its four neighbours 3.7% each; at σ = 0.3
//! the 3σ cut leaves only the own centre). Wider Gaussians pass a wall bump's −1 on to the
//! neighbouring cells' values, and with Φ = −w·D every cycle earns −(1 − γᴸ)·Φ > 0.

use qpath_environments::{Mdp, Outcome};

use super::guided::heuristic_terms;
use super::{Agent, Policy, epsilon_greedy, largest, td_target};
use crate::params::{Common, HeuristicUse, Potential, RnhConfig};
use crate::rng::Rng;

pub(crate) struct RnhQl {
    common: Common,
    epsilon: f64,
    n_actions: usize,
    /// Sparse features, CSR: the features of state s are `offsets[s]..offsets[s + 1]`.
    offsets: Vec<u32>,
    centres: Vec<u32>,
    activations: Vec<f64>,
    /// `n_centres × n_actions` weights.
    weights: Vec<f64>,
    shaping: Vec<f64>,
    /// The row [`Agent::select`] last worked out, until the next update changes the weights:
    /// the runner learns from the state it selected in, so the update's Q(s, a) is read from
    /// it rather than summed again (the same sum, so the same bits; on a 32×32 warehouse
    /// 50–53 → 44–46 ns per env step at σ = 0.4, 84–87 → 72–74 at σ = 0.75).
    selected: Option<Selected>,
}

struct Selected {
    state: usize,
    row: [f64; 8],
}

impl RnhQl {
    pub(crate) fn new(mdp: &Mdp, common: Common, config: RnhConfig) -> Self {
        let grid = mdp.grid();
        let lattice = |extent: usize| -> Vec<f64> {
            let mut points = Vec::new();
            let mut p = 0.0;
            while p < extent as f64 - 1.0 + 1e-9 {
                points.push(p);
                p += config.spacing;
            }
            if points
                .last()
                .is_none_or(|&last| last < extent as f64 - 1.0 - 1e-9)
            {
                points.push(extent as f64 - 1.0);
            }
            points
        };
        let (xs, ys) = (lattice(grid.width()), lattice(grid.height()));
        let cutoff = 3.0 * config.width;
        let mut offsets = vec![0u32];
        let (mut centres, mut activations) = (Vec::new(), Vec::new());
        // The lattice points within the cutoff of `c` along one axis, and a little more: the
        // exact test below decides, so a window that is a superset changes nothing. Without it
        // setting up a 512×512 map compares every cell with every centre (7·10¹⁰ distances).
        let window = |points: &[f64], c: f64| {
            points.partition_point(|&p| p < c - cutoff - 1e-9)
                ..points.partition_point(|&p| p <= c + cutoff + 1e-9)
        };
        for state in 0..mdp.n_states() {
            let cell = grid.cell(state);
            let first = activations.len();
            let (near_x, near_y) = (window(&xs, cell.x as f64), window(&ys, cell.y as f64));
            for (j, &cy) in ys.iter().enumerate().take(near_y.end).skip(near_y.start) {
                for (i, &cx) in xs.iter().enumerate().take(near_x.end).skip(near_x.start) {
                    let d = (cell.x as f64 - cx).hypot(cell.y as f64 - cy);
                    if d <= cutoff {
                        centres.push((j * xs.len() + i) as u32);
                        activations.push((-d * d / (2.0 * config.width * config.width)).exp());
                    }
                }
            }
            let total: f64 = activations[first..].iter().sum();
            activations[first..].iter_mut().for_each(|a| *a /= total);
            offsets.push(activations.len() as u32);
        }
        let distances = config.heuristic.distances(mdp);
        // `heuristic_terms` shapes with Φ = −w·d; d is chosen so that Φ has the asked form.
        let d: Vec<f64> = match config.potential {
            Potential::Linear => {
                let d_max = distances.iter().copied().fold(1.0, f64::max);
                distances.iter().map(|d| d / d_max).collect()
            }
            Potential::Discounted => distances
                .iter()
                .map(|d| -common.gamma.powf(d - 1.0))
                .collect(),
        };
        Self {
            common,
            epsilon: common.epsilon.at(0),
            n_actions: mdp.n_actions(),
            offsets,
            centres,
            activations,
            weights: vec![common.q_init; xs.len() * ys.len() * mdp.n_actions()],
            shaping: heuristic_terms(
                mdp,
                &d,
                HeuristicUse::Potential,
                config.shaping_weight,
                common.gamma,
            ),
            selected: None,
        }
    }

    fn features(&self, state: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let range = self.offsets[state] as usize..self.offsets[state + 1] as usize;
        self.centres[range.clone()]
            .iter()
            .zip(&self.activations[range])
            .map(|(&c, &a)| (c as usize, a))
    }

    /// Q(s, ·) for every action in one pass over the features (a centre's `N` weights are
    /// adjacent, so each feature is one multiply and one add of `N` lanes); each sum runs in
    /// feature order, as [`Policy::q`]'s does, so the values are the same bit for bit. `N` is a
    /// constant so the lanes are vector registers (RNH-QL on a 32×32 warehouse at σ = 0.75,
    /// 21 features per cell: 132–145 → 84–87 ns per env step; at σ = 0.4, 5 features: 60–63 → 50–53).
    #[inline(always)]
    fn q_row<const N: usize>(&self, state: usize) -> [f64; N] {
        let weights = self.weights.as_chunks::<N>().0;
        // −0.0, the start of `f64::sum`: the same first addition as `Policy::q`.
        let mut row = [-0.0; N];
        for (c, phi) in self.features(state) {
            for (q, w) in row.iter_mut().zip(&weights[c]) {
                *q += phi * w;
            }
        }
        row
    }

    #[inline(always)]
    fn select_n<const N: usize>(&mut self, state: usize, rng: &mut Rng) -> usize {
        let row = self.q_row::<N>(state);
        let mut selected = Selected {
            state,
            row: [0.0; 8],
        };
        selected.row[..N].copy_from_slice(&row);
        self.selected = Some(selected);
        epsilon_greedy::<N>(self.epsilon, rng, |a| row[a], |_| true)
    }

    #[inline(always)]
    fn learn_n<const EMULATE: bool, const N: usize>(
        &mut self,
        state: usize,
        action: usize,
        outcome: &Outcome,
    ) {
        let shaping = self.shaping[state * N + action];
        let next_value = largest(&self.q_row::<N>(outcome.next));
        let target = td_target::<EMULATE>(outcome, self.common.gamma, next_value) + shaping;
        let q = match self.selected.take() {
            Some(selected) if selected.state == state => selected.row[action],
            _ => self.q(state, action),
        };
        let step = self.common.alpha * (target - q);
        let range = self.offsets[state] as usize..self.offsets[state + 1] as usize;
        let weights = self.weights.as_chunks_mut::<N>().0;
        for (&c, &phi) in self.centres[range.clone()]
            .iter()
            .zip(&self.activations[range])
        {
            weights[c as usize][action] += step * phi;
        }
    }
}

impl Policy for RnhQl {
    fn q(&self, state: usize, action: usize) -> f64 {
        self.features(state)
            .map(|(c, phi)| phi * self.weights[c * self.n_actions + action])
            .sum()
    }
}

impl Agent for RnhQl {
    fn common(&self) -> &Common {
        &self.common
    }
    fn begin_episode(&mut self, episode: usize) {
        self.epsilon = self.common.epsilon.at(episode);
    }
    fn select(&mut self, state: usize, rng: &mut Rng) -> usize {
        by_width!(self.n_actions, N => self.select_n::<N>(state, rng))
    }
    fn learn<const EMULATE: bool>(
        &mut self,
        state: usize,
        action: usize,
        outcome: Outcome,
        _: usize,
        _: &mut Rng,
    ) {
        by_width!(self.n_actions, N => self.learn_n::<EMULATE, N>(state, action, &outcome))
    }
}
