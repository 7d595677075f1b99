//! Seed derivation: the one rule by which every run and every traffic draw gets its seed.

use qpath_environments::splitmix64;

/// The seed of run `seed_index`: SplitMix64 of the master seed and the index. The same for every
/// algorithm, so runs with the same index are paired (common random numbers across methods), and
/// drive `seed_index` among the movers meets the traffic of the same seed.
pub fn run_seed(master_seed: u64, seed_index: usize) -> u64 {
    splitmix64(master_seed ^ splitmix64(seed_index as u64))
}
