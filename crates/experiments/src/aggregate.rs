//! Aggregates across the maps of a set, after Agarwal et al. (2021, the rliable toolkit): the
//! interquartile mean of a normalised score over every (map, seed) run, performance profiles,
//! and the probability of improvement between learners, each with a stratified bootstrap CI
//! (seeds resampled within each map, the learners of a seed together, so the runs stay paired).
//!
//! The score of a run is optimal length / greedy path length after training, 0 when the greedy
//! path does not reach the goal: 1 is optimal, and it is comparable across maps of any size.

use rand::{RngExt, SeedableRng};
use rayon::prelude::*;

use crate::analysis::SpecOutcome;
use crate::stats::{RESAMPLES, quantile};

/// The seed of the stratified bootstrap, fixed so that CIs are reproducible.
const BOOTSTRAP_SEED: u64 = 0x5eed_a99e;

/// The thresholds τ of the performance profiles.
pub const THRESHOLDS: [f64; 21] = [
    0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8,
    0.85, 0.9, 0.95, 1.0,
];

/// A statistic with its 95% CI.
pub type Estimate = (f64, f64, f64);

/// One learner over a group of maps.
#[derive(Debug, Clone, PartialEq)]
pub struct ScoreAggregate {
    /// The group: a family, or `all maps`.
    pub group: String,
    /// Learner index in the spec.
    pub learner: usize,
    /// Learner label.
    pub label: String,
    /// Maps in the group.
    pub maps: usize,
    /// Runs pooled (maps × seeds).
    pub runs: usize,
    /// IQM of the score.
    pub iqm: Estimate,
    /// Mean of the score.
    pub mean: Estimate,
    /// Share of runs with score > τ, per τ of [`THRESHOLDS`].
    pub profile: Vec<Estimate>,
    /// IQM of the score within each budget of
    /// [`efficiency_budgets`](crate::analysis::efficiency_budgets), of env steps and then of value
    /// updates ([`Spend::part`](crate::analysis::Spend::part)): the sample-efficiency curves.
    pub efficiency: Vec<Estimate>,
}

/// P(X scores higher than Y) over a group of maps: per map the chance that a run of X beats a
/// run of Y (ties half), averaged over the maps.
#[derive(Debug, Clone, PartialEq)]
pub struct Improvement {
    /// The group.
    pub group: String,
    /// Learner X, an index in the spec.
    pub x: usize,
    /// Learner Y.
    pub y: usize,
    /// The probability and its CI.
    pub p: Estimate,
}

/// A set's aggregates: per group and learner, and per group and ordered pair of learners.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SetAggregates {
    /// Scores, groups in first-seen order then `all maps`, learners in spec order.
    pub scores: Vec<ScoreAggregate>,
    /// Every ordered pair of distinct learners, per group.
    pub improvements: Vec<Improvement>,
}

/// One map of a group: `scores[learner][seed]` and `efficiency[learner][seed][budget]`.
#[derive(Debug, Clone, Copy)]
pub struct MapRuns<'a> {
    /// Final scores.
    pub scores: &'a [Vec<f64>],
    /// Scores within each budget.
    pub efficiency: &'a [Vec<Vec<f64>>],
}

/// The maps of a group.
type Group<'a> = Vec<MapRuns<'a>>;

/// One column of scores over a group, `[map][seed]`, as ranks among its distinct values: a
/// resample's sorted values are then the levels, each repeated as often as the resample drew
/// it, and the IQM needs a count per level instead of a sort.
struct Ranked {
    /// The distinct values, ascending in `f64::total_cmp` order (which `stats::iqm` sorts by).
    levels: Vec<f64>,
    /// `rank[map][seed]`: the run's value is `levels[rank]`.
    rank: Vec<Vec<u32>>,
}

impl Ranked {
    fn new(column: impl Fn(&MapRuns<'_>, usize) -> f64, group: &Group<'_>) -> Self {
        let values: Vec<Vec<f64>> = group
            .iter()
            .map(|map| (0..map.scores[0].len()).map(|s| column(map, s)).collect())
            .collect();
        let mut levels: Vec<f64> = values.iter().flatten().copied().collect();
        levels.sort_by(f64::total_cmp);
        levels.dedup_by(|a, b| a.total_cmp(b).is_eq());
        let rank = values
            .iter()
            .map(|seeds| {
                seeds
                    .iter()
                    .map(|v| levels.partition_point(|l| l.total_cmp(v).is_lt()) as u32)
                    .collect()
            })
            .collect();
        Self { levels, rank }
    }

    /// How often `picks` drew each level, into `counts`; returns how many runs it drew.
    fn count(&self, picks: &[Vec<usize>], counts: &mut Vec<u32>) -> usize {
        counts.clear();
        counts.resize(self.levels.len(), 0);
        for (rank, seeds) in self.rank.iter().zip(picks) {
            for &s in seeds {
                counts[rank[s] as usize] += 1;
            }
        }
        picks.iter().map(Vec::len).sum()
    }

    /// [`stats::iqm`](crate::stats::iqm) of the `n` drawn runs: the same middle, summed in the
    /// same ascending order, so the same bits.
    fn iqm(&self, counts: &[u32], n: usize) -> f64 {
        let cut = n / 4;
        let middle = n - 2 * cut;
        let sum = self
            .levels
            .iter()
            .zip(counts)
            .flat_map(|(&v, &c)| std::iter::repeat_n(v, c as usize))
            .skip(cut)
            .take(middle)
            .sum::<f64>();
        sum / middle.max(1) as f64
    }
}

/// One map's final scores compared run by run for every ordered pair of learners, in halves of a
/// win (2 greater, 1 equal, 0 less): a resample's probability of improvement then adds table
/// entries instead of gathering and comparing its drawn scores (in the quick run's families set,
/// that was 0.46 s of the bootstrap's 1.17 s of CPU).
struct Wins {
    learners: usize,
    seeds: usize,
    /// `halves[((l · learners + m) · seeds + s) · seeds + t]`: run `s` of `l` against run `t`
    /// of `m`.
    halves: Vec<u8>,
}

impl Wins {
    fn new(map: &MapRuns<'_>, learners: usize) -> Self {
        let seeds = map.scores[0].len();
        let mut halves = Vec::with_capacity(learners * learners * seeds * seeds);
        for l in 0..learners {
            for m in 0..learners {
                for s in 0..seeds {
                    halves.extend((0..seeds).map(|t| {
                        match map.scores[l][s].total_cmp(&map.scores[m][t]) {
                            std::cmp::Ordering::Greater => 2,
                            std::cmp::Ordering::Equal => 1,
                            std::cmp::Ordering::Less => 0,
                        }
                    }));
                }
            }
        }
        Self {
            learners,
            seeds,
            halves,
        }
    }

    /// [`probability_greater`](crate::stats::probability_greater) of `l`'s and `m`'s runs of the
    /// seeds `picks`, bit for bit: its sum of ones and halves is exact, so it is this count of
    /// halves over two.
    fn probability(&self, l: usize, m: usize, picks: &[usize]) -> f64 {
        let n = self.seeds;
        let table = &self.halves[(l * self.learners + m) * n * n..][..n * n];
        let mut halves = 0u32;
        for &s in picks {
            let row = &table[s * n..][..n];
            halves += picks.iter().map(|&t| u32::from(row[t])).sum::<u32>();
        }
        f64::from(halves) * 0.5 / (picks.len() * picks.len()).max(1) as f64
    }
}

/// A group's scores ranked per learner: the final scores, then each budget's; and each map's
/// [`Wins`].
struct RankedGroup {
    finals: Vec<Ranked>,
    budgets: Vec<Vec<Ranked>>,
    wins: Vec<Wins>,
}

impl RankedGroup {
    fn new(group: &Group<'_>, learners: usize, budgets: usize) -> Self {
        Self {
            wins: group.iter().map(|map| Wins::new(map, learners)).collect(),
            finals: (0..learners)
                .map(|l| Ranked::new(|map, s| map.scores[l][s], group))
                .collect(),
            budgets: (0..learners)
                .map(|l| {
                    (0..budgets)
                        .map(|k| Ranked::new(|map, s| map.efficiency[l][s][k], group))
                        .collect()
                })
                .collect(),
        }
    }
}

/// The statistics of one group for one resample (`picks[map]` = the seeds drawn on that map).
/// `counts` is reused for every learner, so a resample allocates only its output.
fn statistics(
    group: &Group<'_>,
    ranked: &RankedGroup,
    picks: &[Vec<usize>],
    learners: usize,
) -> Vec<Vec<f64>> {
    let mut counts = Vec::new();
    (0..learners)
        .map(|l| {
            let finals = &ranked.finals[l];
            let n = finals.count(picks, &mut counts);
            // The mean sums the runs in the order drawn.
            let mean = group
                .iter()
                .zip(picks)
                .flat_map(|(map, seeds)| seeds.iter().map(move |&s| map.scores[l][s]))
                .sum::<f64>()
                / n as f64;
            let mut out = vec![finals.iqm(&counts, n), mean];
            out.extend(THRESHOLDS.iter().map(|&t| {
                let above: u32 = finals
                    .levels
                    .iter()
                    .zip(&counts)
                    .filter(|&(&v, _)| v > t)
                    .map(|(_, &c)| c)
                    .sum();
                f64::from(above) / n as f64
            }));
            // Then P(l beats m) for every other learner m.
            for m in (0..learners).filter(|&m| m != l) {
                let p = ranked
                    .wins
                    .iter()
                    .zip(picks)
                    .map(|(wins, seeds)| wins.probability(l, m, seeds))
                    .sum::<f64>()
                    / group.len() as f64;
                out.push(p);
            }
            // Then the IQM within each budget.
            for budget in &ranked.budgets[l] {
                let n = budget.count(picks, &mut counts);
                out.push(budget.iqm(&counts, n));
            }
            out
        })
        .collect()
}

/// Aggregates of the groups `(name, maps)` where every map holds `[learner][seed]` scores.
pub fn aggregate(groups: &[(String, Group<'_>)], labels: &[String]) -> SetAggregates {
    let learners = labels.len();
    let mut result = SetAggregates::default();
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(BOOTSTRAP_SEED);
    for (name, group) in groups {
        let budgets = group.first().map_or(0, |m| m.efficiency[0][0].len());
        let all: Vec<Vec<usize>> = group
            .iter()
            .map(|m| (0..m.scores[0].len()).collect())
            .collect();
        let ranked = RankedGroup::new(group, learners, budgets);
        let point = statistics(group, &ranked, &all, learners);
        // Drawn in order from the one generator, then computed in parallel: the same resamples
        // and statistics as one at a time.
        let resamples: Vec<Vec<Vec<usize>>> = (0..RESAMPLES)
            .map(|_| {
                group
                    .iter()
                    .map(|m| {
                        let n = m.scores[0].len();
                        (0..n).map(|_| rng.random_range(0..n)).collect()
                    })
                    .collect()
            })
            .collect();
        let draws: Vec<Vec<Vec<f64>>> = resamples
            .par_iter()
            .map(|picks| statistics(group, &ranked, picks, learners))
            .collect();
        let estimate = |l: usize, k: usize| -> Estimate {
            let mut values: Vec<f64> = draws.iter().map(|d| d[l][k]).collect();
            values.sort_by(f64::total_cmp);
            (
                point[l][k],
                quantile(&values, 0.025),
                quantile(&values, 0.975),
            )
        };
        for (l, label) in labels.iter().enumerate() {
            result.scores.push(ScoreAggregate {
                group: name.clone(),
                learner: l,
                label: label.clone(),
                maps: group.len(),
                runs: group.iter().map(|m| m.scores[l].len()).sum(),
                iqm: estimate(l, 0),
                mean: estimate(l, 1),
                profile: (0..THRESHOLDS.len()).map(|k| estimate(l, 2 + k)).collect(),
                efficiency: (0..budgets)
                    .map(|k| estimate(l, 2 + THRESHOLDS.len() + learners - 1 + k))
                    .collect(),
            });
            for (k, m) in (0..learners).filter(|&m| m != l).enumerate() {
                result.improvements.push(Improvement {
                    group: name.clone(),
                    x: l,
                    y: m,
                    p: estimate(l, 2 + THRESHOLDS.len() + k),
                });
            }
        }
    }
    result
}

/// The aggregates of a map set's members: one group per family (in first-seen order) and one
/// of all maps. `families[i]` is member `i`'s family.
pub fn set_aggregates(members: &[SpecOutcome], families: &[&str]) -> SetAggregates {
    let Some(first) = members.first() else {
        return SetAggregates::default();
    };
    let labels = first.spec.labels();
    let mut names: Vec<&str> = Vec::new();
    for family in families {
        if !names.contains(family) {
            names.push(family);
        }
    }
    let mut groups: Vec<(String, Group<'_>)> = names
        .iter()
        .map(|name| {
            let maps = members
                .iter()
                .zip(families)
                .filter(|(_, f)| *f == name)
                .map(|(m, _)| map_runs(m))
                .collect();
            (name.to_string(), maps)
        })
        .collect();
    if names.len() > 1 {
        let all = members.iter().map(map_runs).collect();
        groups.push(("all maps".to_string(), all));
    }
    aggregate(&groups, &labels)
}

fn map_runs(member: &SpecOutcome) -> MapRuns<'_> {
    MapRuns {
        scores: &member.analysis.scores,
        efficiency: &member.analysis.efficiency,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::{iqm, probability_greater};

    #[test]
    fn iqm_and_improvement_of_known_samples() {
        assert_eq!(iqm(&[0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 10.0]), 1.0);
        assert_eq!(iqm(&[2.0, 4.0]), 3.0);
        assert_eq!(probability_greater(&[1.0, 0.0], &[0.5, 0.5]), 0.5);
        assert_eq!(probability_greater(&[1.0], &[1.0]), 0.5);
    }

    #[test]
    fn aggregates_pool_maps_and_pair_the_learners() {
        // Two maps, two learners, two seeds: A is optimal everywhere, B fails on map 2.
        let map1 = vec![vec![1.0, 1.0], vec![1.0, 0.5]];
        let map2 = vec![vec![1.0, 1.0], vec![0.0, 0.0]];
        // Two budgets: B scores nothing within the first anywhere.
        let curves = |scores: &[Vec<f64>], first: f64| -> Vec<Vec<Vec<f64>>> {
            scores
                .iter()
                .enumerate()
                .map(|(l, seeds)| {
                    seeds
                        .iter()
                        .map(|&s| vec![if l == 1 { 0.0 } else { first }, s])
                        .collect()
                })
                .collect()
        };
        let (curve1, curve2) = (curves(&map1, 0.5), curves(&map2, 1.0));
        let group: Group<'_> = vec![
            MapRuns {
                scores: &map1,
                efficiency: &curve1,
            },
            MapRuns {
                scores: &map2,
                efficiency: &curve2,
            },
        ];
        let labels = ["A".to_string(), "B".to_string()];
        let result = aggregate(&[("g".to_string(), group)], &labels);
        let (a, b) = (&result.scores[0], &result.scores[1]);
        assert_eq!((a.maps, a.runs), (2, 4));
        assert_eq!(a.iqm, (1.0, 1.0, 1.0));
        // B's runs: 1, 0.5, 0, 0 -> middle half 0, 0.5 -> 0.25; mean 0.375.
        assert_eq!(b.iqm.0, 0.25);
        assert_eq!(b.mean.0, 0.375);
        // Profiles: share of runs above τ = 0 and τ = 0.5 (strictly above).
        assert_eq!((b.profile[0].0, b.profile[10].0), (0.5, 0.25));
        assert_eq!(a.profile[20].0, 0.0);
        // P(A > B): map 1: (1 vs 1 tie, 1 vs 0.5 win) twice -> 0.75; map 2: 1 -> mean 0.875.
        let p = &result.improvements;
        assert_eq!((p[0].x, p[0].y), (0, 1));
        assert_eq!(p[0].p.0, 0.875);
        assert_eq!(p[1].p.0, 0.125);
        assert!(p[0].p.1 <= 0.875 && 0.875 <= p[0].p.2);
        // Within the first budget A scores 0.5, 0.5, 1, 1 -> IQM of the middle two 0.75; B 0.
        assert_eq!(a.efficiency[0].0, 0.75);
        assert_eq!(b.efficiency[0].0, 0.0);
        // Within the last budget the curves end at the final scores' IQM.
        assert_eq!((a.efficiency[1].0, b.efficiency[1].0), (a.iqm.0, b.iqm.0));
    }

    proptest::proptest! {
        /// The IQM from counts per level is `stats::iqm` of the drawn runs, bit for bit, with
        /// ties, signed zeros and values that need their exact order to sum the same.
        #[test]
        fn ranked_iqm_is_the_sorted_iqm(
            values in proptest::collection::vec(
                proptest::collection::vec(
                    proptest::prop_oneof![
                        proptest::sample::select(vec![0.0, -0.0, 1.0, 0.5, 0.1, 1.0 / 3.0]),
                        0.0..1.0f64,
                    ],
                    1..8,
                ),
                1..6,
            ),
            seed in 0u64..1000,
        ) {
            let scores: Vec<Vec<Vec<f64>>> = values.iter().map(|seeds| vec![seeds.clone()]).collect();
            let efficiency: Vec<Vec<Vec<Vec<f64>>>> = values
                .iter()
                .map(|seeds| vec![seeds.iter().map(|&v| vec![v]).collect()])
                .collect();
            let group: Group<'_> = scores
                .iter()
                .zip(&efficiency)
                .map(|(scores, efficiency)| MapRuns { scores, efficiency })
                .collect();
            let ranked = Ranked::new(|map, s| map.scores[0][s], &group);
            let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(seed);
            let picks: Vec<Vec<usize>> = values
                .iter()
                .map(|seeds| (0..seeds.len()).map(|_| rng.random_range(0..seeds.len())).collect())
                .collect();
            let drawn: Vec<f64> = values
                .iter()
                .zip(&picks)
                .flat_map(|(seeds, picks)| picks.iter().map(|&s| seeds[s]))
                .collect();
            let mut counts = Vec::new();
            let n = ranked.count(&picks, &mut counts);
            proptest::prop_assert_eq!(n, drawn.len());
            proptest::prop_assert_eq!(ranked.iqm(&counts, n).to_bits(), iqm(&drawn).to_bits());
            let point = statistics(&group, &RankedGroup::new(&group, 1, 1), &picks, 1);
            proptest::prop_assert_eq!(point[0][0].to_bits(), iqm(&drawn).to_bits());
            let above = drawn.iter().filter(|&&v| v > 0.5).count() as f64 / n as f64;
            proptest::prop_assert_eq!(point[0][2 + 10], above);
            proptest::prop_assert_eq!(point[0].last().unwrap().to_bits(), iqm(&drawn).to_bits());
        }

        /// The probability of improvement from the table of halves is `probability_greater` of
        /// the drawn runs, bit for bit, for every ordered pair (ties and signed zeros included).
        #[test]
        fn wins_are_the_probability_of_the_drawn_runs(
            scores in proptest::strategy::Strategy::prop_flat_map(1..6usize, |seeds| proptest::collection::vec(
                proptest::collection::vec(
                    proptest::prop_oneof![
                        proptest::sample::select(vec![0.0, -0.0, 1.0, 0.5]),
                        0.0..1.0f64,
                    ],
                    seeds,
                ),
                3,
            )),
            seed in 0u64..1000,
        ) {
            let efficiency: Vec<Vec<Vec<f64>>> = vec![vec![vec![]; scores[0].len()]; 3];
            let wins = Wins::new(&MapRuns { scores: &scores, efficiency: &efficiency }, 3);
            let seeds = scores[0].len();
            let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(seed);
            let picks: Vec<usize> = (0..seeds).map(|_| rng.random_range(0..seeds)).collect();
            for l in 0..3 {
                for m in 0..3 {
                    let drawn = |k: usize| -> Vec<f64> { picks.iter().map(|&s| scores[k][s]).collect() };
                    proptest::prop_assert_eq!(
                        wins.probability(l, m, &picks).to_bits(),
                        probability_greater(&drawn(l), &drawn(m)).to_bits()
                    );
                }
            }
        }
    }
}
