//! The kernel in four lanes of AVX2 registers, for CPUs without AVX-512. What AVX2 lacks is
//! done otherwise: masks are vectors of all-ones lanes, the rows come as four whole-row loads
//! and a 4×4 transpose (no gathers of rows: Zen 1's gathers are microcoded), the updates go back by four scalar
//! stores (no scatter), the count of candidates is a byte shuffle (no vector popcount), the
//! rotations are two shifts, and the products are the hardware's (no IFMA for the exact
//! near-zero form: with the emulated arithmetic the scalar lanes run instead).

use std::arch::x86_64::*;

use super::kernel::{self, WideLane};
use super::vector::Vector;

/// Lanes in one kernel: one per 64-bit element of a 256-bit register.
pub(crate) const WIDTH: usize = 4;

/// Whether this CPU runs the kernel.
pub(crate) fn available() -> bool {
    std::is_x86_feature_detected!("avx2")
}

/// Steps every lane of `lanes` until at least one ends its episode, in the hardware's
/// arithmetic: [`kernel::run`] in four lanes.
///
/// # Panics
/// If the CPU lacks AVX2, an MDP has other than 4 actions, or a table is not its lane's
/// `n_states · 4` long.
pub(crate) fn step_until_an_episode_ends(
    alpha: f64,
    gamma: f64,
    lanes: &mut [WideLane<'_>; WIDTH],
) -> u8 {
    assert!(available(), "the CPU has no AVX2");
    // SAFETY: `available` checked the target feature.
    unsafe { run(Avx2(()), alpha, gamma, lanes) }
}

/// The kernel compiled with AVX2 enabled.
#[target_feature(enable = "avx2")]
fn run(v: Avx2, alpha: f64, gamma: f64, lanes: &mut [WideLane<'_>; WIDTH]) -> u8 {
    kernel::run(v, alpha, gamma, false, lanes)
}

/// The proof that this CPU has AVX2: made only once [`available`] held.
#[derive(Clone, Copy)]
struct Avx2(());

// SAFETY: an `Avx2` exists only on a CPU with AVX2 (`step_until_an_episode_ends`), which is
// every instruction below; each `unsafe` block in this impl that only calls intrinsics relies on
// that alone.
unsafe impl Vector<WIDTH> for Avx2 {
    type I = __m256i;
    type F = __m256d;
    /// All ones in the lanes of the set.
    type M = __m256i;
    type Index = [u64; WIDTH];
    type Table = [*mut u8; WIDTH];
    type Factor = __m256d;

    #[inline(always)]
    fn load(self, values: [u64; WIDTH]) -> __m256i {
        // SAFETY: 32 bytes from an array of 32.
        unsafe { _mm256_loadu_si256(values.as_ptr().cast()) }
    }
    #[inline(always)]
    fn load_f(self, values: [f64; WIDTH]) -> __m256d {
        // SAFETY: 32 bytes from an array of 32.
        unsafe { _mm256_loadu_pd(values.as_ptr()) }
    }
    #[inline(always)]
    fn mask(self, lanes: [bool; WIDTH]) -> __m256i {
        // Opaque to the optimiser: seen as widened `bool`s, the masks were kept narrow and
        // widened again at every step (3 instructions a step more in the gate's loops).
        self.load(std::hint::black_box(
            lanes.map(|set| if set { u64::MAX } else { 0 }),
        ))
    }
    #[inline(always)]
    fn store(self, v: __m256i) -> [u64; WIDTH] {
        let mut out = [0u64; WIDTH];
        // SAFETY: 32 bytes into an array of 32.
        unsafe { _mm256_storeu_si256(out.as_mut_ptr().cast(), v) };
        out
    }
    #[inline(always)]
    fn store_f(self, v: __m256d) -> [f64; WIDTH] {
        let mut out = [0f64; WIDTH];
        // SAFETY: 32 bytes into an array of 32.
        unsafe { _mm256_storeu_pd(out.as_mut_ptr(), v) };
        out
    }
    #[inline(always)]
    fn bits(self, m: __m256i) -> u8 {
        unsafe { _mm256_movemask_pd(_mm256_castsi256_pd(m)) as u8 }
    }
    #[inline(always)]
    fn splat(self, x: i64) -> __m256i {
        unsafe { _mm256_set1_epi64x(x) }
    }
    #[inline(always)]
    fn splat_f(self, x: f64) -> __m256d {
        unsafe { _mm256_set1_pd(x) }
    }

    #[inline(always)]
    fn add(self, a: __m256i, b: __m256i) -> __m256i {
        unsafe { _mm256_add_epi64(a, b) }
    }
    #[inline(always)]
    fn and(self, a: __m256i, b: __m256i) -> __m256i {
        unsafe { _mm256_and_si256(a, b) }
    }
    #[inline(always)]
    fn or(self, a: __m256i, b: __m256i) -> __m256i {
        unsafe { _mm256_or_si256(a, b) }
    }
    #[inline(always)]
    fn xor(self, a: __m256i, b: __m256i) -> __m256i {
        unsafe { _mm256_xor_si256(a, b) }
    }
    #[inline(always)]
    fn shl<const K: i32>(self, x: __m256i) -> __m256i {
        unsafe { _mm256_slli_epi64::<K>(x) }
    }
    #[inline(always)]
    fn shr<const K: i32>(self, x: __m256i) -> __m256i {
        unsafe { _mm256_srli_epi64::<K>(x) }
    }
    #[inline(always)]
    fn shr_lanes(self, x: __m256i, by: __m256i) -> __m256i {
        unsafe { _mm256_srlv_epi64(x, by) }
    }
    #[inline(always)]
    fn rotate_left<const K: i32, const R: i32>(self, x: __m256i) -> __m256i {
        const { assert!(K + R == 64) };
        unsafe { _mm256_or_si256(_mm256_slli_epi64::<K>(x), _mm256_srli_epi64::<R>(x)) }
    }
    #[inline(always)]
    fn mul_low32(self, a: __m256i, b: __m256i) -> __m256i {
        unsafe { _mm256_mul_epu32(a, b) }
    }
    #[inline(always)]
    fn count_4bits(self, x: __m256i) -> __m256i {
        // A lane's upper bytes are zero and look up the count of 0.
        unsafe {
            let counts = _mm256_setr_epi8(
                0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4, 0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3,
                2, 3, 3, 4,
            );
            _mm256_shuffle_epi8(counts, x)
        }
    }
    #[inline(always)]
    fn increment(self, x: __m256i, m: __m256i) -> __m256i {
        // The mask's lanes are −1.
        unsafe { _mm256_sub_epi64(x, m) }
    }
    #[inline(always)]
    fn eq(self, a: __m256i, b: __m256i) -> __m256i {
        unsafe { _mm256_cmpeq_epi64(a, b) }
    }
    #[inline(always)]
    fn gt(self, a: __m256i, b: __m256i) -> __m256i {
        unsafe { _mm256_cmpgt_epi64(a, b) }
    }
    #[inline(always)]
    fn has_bit(self, x: __m256i, bit: i64) -> __m256i {
        let bit = self.splat(bit);
        self.eq(self.and(x, bit), bit)
    }
    #[inline(always)]
    fn select(self, m: __m256i, a: __m256i, b: __m256i) -> __m256i {
        unsafe { _mm256_blendv_epi8(a, b, m) }
    }
    #[inline(always)]
    fn action_bits(self, [m0, m1, m2, m3]: [__m256i; 4]) -> __m256i {
        // A mask lane is −1 or 0: so bit by bit from the top, doubling and subtracting the next
        // mask. Seven instructions, with no constant to hold in a register or reload.
        unsafe {
            let bits = _mm256_srli_epi64::<63>(m3);
            let bits = _mm256_sub_epi64(_mm256_add_epi64(bits, bits), m2);
            let bits = _mm256_sub_epi64(_mm256_add_epi64(bits, bits), m1);
            _mm256_sub_epi64(_mm256_add_epi64(bits, bits), m0)
        }
    }

    #[inline(always)]
    fn add_f(self, a: __m256d, b: __m256d) -> __m256d {
        unsafe { _mm256_add_pd(a, b) }
    }
    #[inline(always)]
    fn sub_f(self, a: __m256d, b: __m256d) -> __m256d {
        unsafe { _mm256_sub_pd(a, b) }
    }
    #[inline(always)]
    fn mul_f(self, a: __m256d, b: __m256d) -> __m256d {
        unsafe { _mm256_mul_pd(a, b) }
    }
    #[inline(always)]
    fn max_f(self, a: __m256d, b: __m256d) -> __m256d {
        unsafe { _mm256_max_pd(a, b) }
    }
    #[inline(always)]
    fn neg_f(self, x: __m256d) -> __m256d {
        unsafe { _mm256_xor_pd(x, _mm256_set1_pd(-0.0)) }
    }
    #[inline(always)]
    fn eq_f(self, a: __m256d, b: __m256d) -> __m256i {
        unsafe { _mm256_castpd_si256(_mm256_cmp_pd::<_CMP_EQ_OQ>(a, b)) }
    }
    #[inline(always)]
    fn same_bits(self, a: __m256d, b: __m256d) -> __m256i {
        unsafe { _mm256_cmpeq_epi64(_mm256_castpd_si256(a), _mm256_castpd_si256(b)) }
    }
    #[inline(always)]
    fn select_f(self, m: __m256i, a: __m256d, b: __m256d) -> __m256d {
        unsafe { _mm256_blendv_pd(a, b, _mm256_castsi256_pd(m)) }
    }
    #[inline(always)]
    fn keep_f(self, m: __m256i, x: __m256d) -> __m256d {
        unsafe { _mm256_and_pd(x, _mm256_castsi256_pd(m)) }
    }

    #[inline(always)]
    fn and_m(self, a: __m256i, b: __m256i) -> __m256i {
        self.and(a, b)
    }
    #[inline(always)]
    fn or_m(self, a: __m256i, b: __m256i) -> __m256i {
        self.or(a, b)
    }
    #[inline(always)]
    fn and_not_m(self, a: __m256i, b: __m256i) -> __m256i {
        unsafe { _mm256_andnot_si256(b, a) }
    }
    #[inline(always)]
    fn not_m(self, m: __m256i) -> __m256i {
        self.xor(m, self.all())
    }
    #[inline(always)]
    fn all(self) -> __m256i {
        self.splat(-1)
    }

    #[inline(always)]
    fn index(self, x: __m256i) -> [u64; WIDTH] {
        self.store(x)
    }
    #[inline(always)]
    fn table<T>(self, _: *mut f64, tables: [*const T; WIDTH]) -> [*mut u8; WIDTH] {
        tables.map(|table| table.cast_mut().cast())
    }
    #[inline(always)]
    fn pick(self, m: __m256i, first: Self::Table, second: Self::Table) -> Self::Table {
        let second_learns = self.bits(m);
        std::array::from_fn(|i| {
            if second_learns & (1 << i) != 0 {
                second[i]
            } else {
                first[i]
            }
        })
    }
    #[inline(always)]
    unsafe fn get(self, table: Self::Table, at: [u64; WIDTH]) -> __m256d {
        // SAFETY: the caller's.
        let value = |i: usize| unsafe { *table[i].cast::<f64>().add(at[i] as usize) };
        unsafe { _mm256_setr_pd(value(0), value(1), value(2), value(3)) }
    }
    #[inline(always)]
    unsafe fn set(self, table: Self::Table, at: [u64; WIDTH], values: __m256d) {
        for ((table, at), value) in table.into_iter().zip(at).zip(self.store_f(values)) {
            // SAFETY: the caller's.
            unsafe { *table.cast::<f64>().add(at as usize) = value };
        }
    }
    #[inline(always)]
    unsafe fn rows(self, table: Self::Table, states: __m256i) -> [__m256d; 4] {
        let states = self.store(states);
        // SAFETY: the caller's.
        let row = |i: usize| unsafe {
            _mm256_loadu_pd(table[i].cast::<f64>().add(4 * states[i] as usize))
        };
        let [r0, r1, r2, r3] = [row(0), row(1), row(2), row(3)];
        unsafe {
            let (t0, t1) = (_mm256_unpacklo_pd(r0, r1), _mm256_unpackhi_pd(r0, r1));
            let (t2, t3) = (_mm256_unpacklo_pd(r2, r3), _mm256_unpackhi_pd(r2, r3));
            [
                _mm256_permute2f128_pd::<0x20>(t0, t2),
                _mm256_permute2f128_pd::<0x20>(t1, t3),
                _mm256_permute2f128_pd::<0x31>(t0, t2),
                _mm256_permute2f128_pd::<0x31>(t1, t3),
            ]
        }
    }
    #[inline(always)]
    unsafe fn u32s(self, table: Self::Table, at: [u64; WIDTH]) -> __m256i {
        // SAFETY: the caller's. Unaligned: the allowed moves are a `u32` over four `bool`s.
        let value = |i: usize| {
            i64::from(unsafe { table[i].cast::<u32>().add(at[i] as usize).read_unaligned() })
        };
        unsafe { _mm256_setr_epi64x(value(0), value(1), value(2), value(3)) }
    }
    #[inline(always)]
    unsafe fn lookup(self, table: &'static [u64; 64], x: __m256i) -> __m256i {
        // SAFETY: the caller's.
        unsafe { _mm256_i64gather_epi64::<8>(table.as_ptr().cast(), x) }
    }

    #[inline(always)]
    fn factor(self, c: f64, _: bool) -> __m256d {
        self.splat_f(c)
    }
    #[inline(always)]
    fn times(self, c: __m256d, x: __m256d) -> __m256d {
        self.mul_f(x, c)
    }
}
