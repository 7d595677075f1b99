//! The portable seeded generator and the bit tricks that let one draw serve a whole step.
//!
//! Public so that a learner written elsewhere (the Python package exposes it) can draw its
//! exploration from the same numbers as the built-in ones: ε-greedy takes one [`Rng::next_u64`]
//! per step, explores when [`unit`] of it is below ε, and takes the [`pick`]-th candidate of the
//! same bits (every allowed action when exploring, the maximisers when not, ascending).

/// The generator behind every result: xoshiro256++ (Blackman and Vigna) is specified bit for
/// bit, so a seed gives the same run on any machine (unlike `StdRng`, whose algorithm may change
/// between releases). Written out here rather than taken from `rand`, whose generator keeps its
/// four words private: the vector lanes kernels (`learners::avx512`, `learners::avx2`) step
/// eight or four of them in one register set, so they read and write them. A test checks every draw against `rand`'s.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rng {
    pub(crate) words: [u64; 4],
}

impl Rng {
    /// The next 64 bits.
    #[inline(always)]
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.words;
        let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }
}

/// A generator from a 64-bit seed: the words are four SplitMix64 outputs, as in `rand`'s
/// `seed_from_u64` (never all zero, as SplitMix64's increment is odd).
pub fn seeded(seed: u64) -> Rng {
    const PHI: u64 = 0x9e37_79b9_7f4a_7c15;
    let (mut state, mut words) = (seed, [0; 4]);
    for word in &mut words {
        state = state.wrapping_add(PHI);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        *word = z ^ (z >> 31);
    }
    Rng { words }
}

/// One raw draw.
#[inline]
pub(crate) fn draw(rng: &mut Rng) -> u64 {
    rng.next_u64()
}

/// A uniform number in [0, 1) from the top 53 bits of a draw.
#[inline]
pub fn unit(bits: u64) -> f64 {
    (bits >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A uniform index in 0..n from the low 11 bits of the same draw, which `unit` does not read.
/// Exact for n a power of two up to 2048; otherwise biased by under 2⁻¹¹·n.
#[inline]
pub fn pick(bits: u64, n: usize) -> usize {
    ((bits & 0x7FF) as usize * n) >> 11
}

#[cfg(test)]
mod tests {
    use rand::{Rng as _, SeedableRng};

    #[test]
    fn draws_are_rands_xoshiro256plusplus() {
        for seed in [0, 1, 42, u64::MAX, 0x9e37_79b9_7f4a_7c15] {
            let mut ours = super::seeded(seed);
            let mut theirs = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(seed);
            for draw in 0..10_000 {
                assert_eq!(
                    ours.next_u64(),
                    theirs.next_u64(),
                    "seed {seed}, draw {draw}"
                );
            }
        }
    }
}
