//! What a spec file will need before it runs: its peak memory and its work in env steps.
//!
//! The peak is the exact solve of the learners' objectives (the analysis solves each distinct
//! objective of a spec once, in parallel, so up to `threads` at once), on top of the maps and
//! their MDPs; training (Q tables × lanes × jobs at once) and the recording's snapshots come
//! before and beside it. The bytes per state-action pair of a solve and of a map are measured,
//! not derived: the peak resident memory of `qpath run` on generated 2500×2500 and 5000×5000
//! random maps (one and two objectives) against `qpath validate`'s, on a 2-core AMD EPYC
//! (family 26, model 2), at commit 76e9c38, 2026-12-24: about 50 bytes per pair for a solve
//! (the second objective of two added 52–55) and 12.9 for a map, rounded up (60 and 13) so
//! that the estimate stays above the peak, which varies by a few percent from run to run.
//! docs/performance.md gives the figures.

use qpath_algorithms::{Objective, Variant};

use super::Spec;

/// Resident bytes per state-action pair of one objective's exact solve (measured, rounded up).
const SOLVE_BYTES_PER_PAIR: u64 = 60;
/// Resident bytes per state-action pair of a loaded map and its MDP (measured, rounded up).
const MAP_BYTES_PER_PAIR: u64 = 13;
/// Lanes of a training job at most (the AVX-512 kernel's).
const MAX_LANES: u64 = 8;

/// A spec file's estimated needs; every figure in bytes but `env_steps`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Estimate {
    /// The largest of the stages below, on top of the maps: the estimate of the peak.
    pub peak_bytes: u64,
    /// The maps and their MDPs, held throughout.
    pub map_bytes: u64,
    /// The exact solves that may run at once.
    pub solve_bytes: u64,
    /// Distinct objectives solved at once, at most.
    pub objectives_at_once: usize,
    /// The Q tables (and the learners' per-pair extras) of the training jobs at once.
    pub training_bytes: u64,
    /// The recording's snapshots of seed 0 (max Q and visits per state, every `record_every`).
    pub recording_bytes: u64,
    /// Env steps of training at most (seeds × episodes × step cap, per learner and map).
    pub env_steps: u64,
}

/// Tables of 8 bytes per pair that a learner trains with: its Q table(s) and per-pair extras.
fn tables(variant: &Variant) -> u64 {
    match variant {
        Variant::QLearning | Variant::Sarsa | Variant::ExpectedSarsa | Variant::Haql { .. } => 1,
        // Two tables; a model of the transitions; heuristic terms per pair; features per cell.
        Variant::DoubleQ | Variant::DynaQ { .. } | Variant::Improved(_) | Variant::RnhQl(_) => 2,
    }
}

/// The estimate of running `specs` (one spec file: one spec, or every map of a set) on
/// `threads` worker threads.
pub fn estimate(specs: &[Spec], threads: usize) -> Estimate {
    let threads = threads.max(1) as u64;
    let pairs = |spec: &Spec| (spec.mdp.n_states() * spec.mdp.n_actions()) as u64;
    let map_bytes: u64 = specs.iter().map(|s| pairs(s) * MAP_BYTES_PER_PAIR).sum();
    // Per spec, its distinct objectives, each solved once; a set's specs are analysed up to
    // `threads` at a time, and a spec's objectives in parallel.
    let mut solves: Vec<(u64, usize)> = specs
        .iter()
        .map(|spec| {
            let mut distinct: Vec<Objective> = Vec::new();
            // External runs are not solved (their objective is not known here).
            for learner in spec.learners.iter().filter_map(super::Learner::algorithm) {
                let objective = Objective::of(learner);
                if !distinct.contains(&objective) {
                    distinct.push(objective);
                }
            }
            let at_once = distinct.len().min(threads as usize);
            (pairs(spec) * SOLVE_BYTES_PER_PAIR * at_once as u64, at_once)
        })
        .collect();
    solves.sort_by(|a, b| b.cmp(a));
    let at_once = &solves[..solves.len().min(threads as usize)];
    let solve_bytes: u64 = at_once.iter().map(|(bytes, _)| bytes).sum();
    let objectives_at_once = at_once.iter().map(|(_, n)| n).sum();
    // The largest jobs at once: `threads` of them, each of up to 8 lanes.
    let mut jobs: Vec<u64> = specs
        .iter()
        .flat_map(|spec| {
            spec.learners
                .iter()
                .filter_map(super::Learner::algorithm)
                .map(|algorithm| pairs(spec) * 8 * tables(&algorithm.variant))
        })
        .collect();
    jobs.sort_unstable_by(|a, b| b.cmp(a));
    let lanes = specs
        .iter()
        .map(|spec| spec.seeds.get() as u64)
        .max()
        .unwrap_or(1)
        .min(MAX_LANES);
    let training_bytes = jobs.iter().take(threads as usize).sum::<u64>() * lanes;
    let recording_bytes = specs
        .iter()
        .filter(|spec| spec.recording)
        .map(|spec| {
            let snapshots = (spec.episodes.get() / spec.record_every.get() + 1) as u64;
            spec.learners.len() as u64 * snapshots * spec.mdp.n_states() as u64 * 12
        })
        .sum();
    let env_steps = specs
        .iter()
        .map(|spec| {
            (spec.learners.len() * spec.seeds.get()) as u64
                * spec.episodes.get() as u64
                * spec.mdp.config().step_cap as u64
        })
        .fold(0u64, u64::saturating_add);
    Estimate {
        peak_bytes: map_bytes + recording_bytes + solve_bytes.max(training_bytes),
        map_bytes,
        solve_bytes,
        objectives_at_once,
        training_bytes,
        recording_bytes,
        env_steps,
    }
}

/// This machine's memory (`MemTotal` of `/proc/meminfo`), if it can be read.
pub fn machine_memory() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// `--max-memory`'s value: bytes, or a number with `K`, `M`, `G` or `T` (powers of 1024).
pub fn parse_bytes(text: &str) -> Result<u64, String> {
    let bad = || format!("expected a size such as 16G, 512M or a number of bytes, found {text:?}");
    let text = text.trim();
    let (number, unit) = match text.char_indices().find(|(_, c)| c.is_ascii_alphabetic()) {
        Some((i, _)) => text.split_at(i),
        None => (text, ""),
    };
    let scale: u64 = match unit.trim().to_ascii_uppercase().trim_end_matches('B') {
        "" => 1,
        "K" => 1 << 10,
        "M" => 1 << 20,
        "G" => 1 << 30,
        "T" => 1 << 40,
        _ => return Err(bad()),
    };
    let value: f64 = number.trim().parse().map_err(|_| bad())?;
    if !(value.is_finite() && value > 0.0) {
        return Err(bad());
    }
    Ok((value * scale as f64) as u64)
}

/// Bytes in GiB with one decimal, for messages.
pub fn gigabytes(bytes: u64) -> String {
    format!("{:.1} GiB", bytes as f64 / (1u64 << 30) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_units() {
        assert_eq!(parse_bytes("512M"), Ok(512 << 20));
        assert_eq!(parse_bytes("1.5G"), Ok(3 << 29));
        assert_eq!(parse_bytes("24 GB"), Ok(24 << 30));
        assert_eq!(parse_bytes("4096"), Ok(4096));
        assert!(parse_bytes("-1G").is_err());
        assert!(parse_bytes("lots").is_err());
        assert!(parse_bytes("3X").is_err());
    }
}
