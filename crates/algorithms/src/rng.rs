//! The portable seeded generator and the bit tricks that let one draw serve a whole step.

use rand::{Rng as _, SeedableRng};

/// The generator behind every result: Xoshiro256++ is specified bit for bit, so a seed gives
/// the same run on any machine (unlike `StdRng`, whose algorithm may change between releases).
pub(crate) type Rng = rand::rngs::Xoshiro256PlusPlus;

/// A generator from a 64-bit seed.
pub(crate) fn seeded(seed: u64) -> Rng {
    Rng::seed_from_u64(seed)
}

/// One raw draw.
#[inline]
pub(crate) fn draw(rng: &mut Rng) -> u64 {
    rng.next_u64()
}

/// A uniform number in [0, 1) from the top 53 bits of a draw.
#[inline]
pub(crate) fn unit(bits: u64) -> f64 {
    (bits >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A uniform index in 0..n from the low 11 bits of the same draw, which `unit` does not read.
/// Exact for n a power of two up to 2048; otherwise biased by under 2⁻¹¹·n.
#[inline]
pub(crate) fn pick(bits: u64, n: usize) -> usize {
    ((bits & 0x7FF) as usize * n) >> 11
}
