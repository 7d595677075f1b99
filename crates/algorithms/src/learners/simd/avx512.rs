//! The kernel in eight lanes of AVX-512 registers. Masks are bits (`__mmask8`), rows come by
//! gather and updates go back by scatter, the candidates are counted by vector popcount, and
//! the products by α and γ can be exact near zero in integers ([`Factor`]).
//!
//! Four scalar lanes already retire ~5.4 instructions per cycle, near this core's limit, so
//! what remains is fewer instructions per env step: here one instruction does a step's piece
//! for eight runs. A product with a subnormal input or output takes the hardware's slow path
//! (~160 cycles for a vector multiply here, against 4), and in a run that never reaches the
//! goal Double Q's values are subnormal at most steps; so where the CPU has that slow path
//! (`subnormal::Arithmetic`), the products by α and γ are formed in integers for inputs that
//! small, as the scalar loop does ([`subnormal`](crate::subnormal)), with the hardware's result.

use std::arch::x86_64::*;

use super::kernel::{self, WideLane};
use super::vector::Vector;

/// Lanes in one kernel: one per 64-bit element of a 512-bit register.
pub(crate) const WIDTH: usize = 8;

/// Whether this CPU runs the kernel (AVX-512 F and DQ, VPOPCNTDQ for the ε-greedy's counts and
/// IFMA for [`Factor`]'s products).
pub(crate) fn available() -> bool {
    std::is_x86_feature_detected!("avx512f")
        && std::is_x86_feature_detected!("avx512dq")
        && std::is_x86_feature_detected!("avx512vpopcntdq")
        && std::is_x86_feature_detected!("avx512ifma")
}

/// Steps every lane of `lanes` until at least one ends its episode, with the exact integer
/// products near zero when `emulating`: [`kernel::run`] in eight lanes.
///
/// # Panics
/// If the CPU lacks the kernel's instructions ([`available`]), an MDP has other than 4
/// actions, or a table is not its lane's `n_states · 4` long.
pub(crate) fn step_until_an_episode_ends(
    alpha: f64,
    gamma: f64,
    emulating: bool,
    lanes: &mut [WideLane<'_>; WIDTH],
) -> u8 {
    assert!(available(), "the CPU has no AVX-512");
    // SAFETY: `available` checked the target features.
    unsafe { run(Avx512(()), alpha, gamma, emulating, lanes) }
}

/// The kernel compiled with its instructions enabled.
#[target_feature(enable = "avx512f,avx512dq,avx512vpopcntdq,avx512ifma")]
fn run(
    v: Avx512,
    alpha: f64,
    gamma: f64,
    emulating: bool,
    lanes: &mut [WideLane<'_>; WIDTH],
) -> u8 {
    kernel::run(v, alpha, gamma, emulating, lanes)
}

/// The proof that this CPU has the kernel's instructions: made only once [`available`] held.
#[derive(Clone, Copy)]
struct Avx512(());

/// Where the kernel reads and writes: one lane's table, per lane, as its distance in bytes from
/// a common base (lanes' tables are separate allocations; a gather or scatter adds the base
/// back). The address is the lane's own allocation, formed in integers inside the gather and
/// scatter instructions: no Rust pointer to another allocation is ever offset or dereferenced.
#[derive(Clone, Copy)]
struct Tables {
    base: *mut f64,
    offsets: __m512i,
}

// SAFETY: an `Avx512` exists only on a CPU with AVX-512 F, DQ, VPOPCNTDQ and IFMA
// (`step_until_an_episode_ends`), which is every instruction below; each `unsafe` block in this
// impl that only calls intrinsics relies on that alone.
unsafe impl Vector<WIDTH> for Avx512 {
    type I = __m512i;
    type F = __m512d;
    type M = __mmask8;
    type Index = __m512i;
    type Table = Tables;
    type Factor = Factor;

    #[inline(always)]
    fn load(self, values: [u64; WIDTH]) -> __m512i {
        // SAFETY: 64 bytes from an array of 64.
        unsafe { _mm512_loadu_epi64(values.as_ptr().cast()) }
    }
    #[inline(always)]
    fn load_f(self, values: [f64; WIDTH]) -> __m512d {
        // SAFETY: 64 bytes from an array of 64.
        unsafe { _mm512_loadu_pd(values.as_ptr()) }
    }
    #[inline(always)]
    fn mask(self, lanes: [bool; WIDTH]) -> __mmask8 {
        (0..WIDTH).fold(0, |mask, i| mask | u8::from(lanes[i]) << i)
    }
    #[inline(always)]
    fn store(self, v: __m512i) -> [u64; WIDTH] {
        let mut out = [0u64; WIDTH];
        // SAFETY: 64 bytes into an array of 64.
        unsafe { _mm512_storeu_epi64(out.as_mut_ptr().cast(), v) };
        out
    }
    #[inline(always)]
    fn store_f(self, v: __m512d) -> [f64; WIDTH] {
        let mut out = [0f64; WIDTH];
        // SAFETY: 64 bytes into an array of 64.
        unsafe { _mm512_storeu_pd(out.as_mut_ptr(), v) };
        out
    }
    #[inline(always)]
    fn bits(self, m: __mmask8) -> u8 {
        m
    }
    #[inline(always)]
    fn splat(self, x: i64) -> __m512i {
        unsafe { _mm512_set1_epi64(x) }
    }
    #[inline(always)]
    fn splat_f(self, x: f64) -> __m512d {
        unsafe { _mm512_set1_pd(x) }
    }

    #[inline(always)]
    fn add(self, a: __m512i, b: __m512i) -> __m512i {
        unsafe { _mm512_add_epi64(a, b) }
    }
    #[inline(always)]
    fn and(self, a: __m512i, b: __m512i) -> __m512i {
        unsafe { _mm512_and_si512(a, b) }
    }
    #[inline(always)]
    fn or(self, a: __m512i, b: __m512i) -> __m512i {
        unsafe { _mm512_or_si512(a, b) }
    }
    #[inline(always)]
    fn xor(self, a: __m512i, b: __m512i) -> __m512i {
        unsafe { _mm512_xor_si512(a, b) }
    }
    #[inline(always)]
    fn shl<const K: i32>(self, x: __m512i) -> __m512i {
        // By a count in a register: the immediate form's count is a `u32`, the trait's an `i32`
        // (AVX2's); a constant count compiles to the immediate form all the same.
        unsafe { _mm512_sll_epi64(x, _mm_cvtsi32_si128(K)) }
    }
    #[inline(always)]
    fn shr<const K: i32>(self, x: __m512i) -> __m512i {
        // As `shl`.
        unsafe { _mm512_srl_epi64(x, _mm_cvtsi32_si128(K)) }
    }
    #[inline(always)]
    fn shr_lanes(self, x: __m512i, by: __m512i) -> __m512i {
        unsafe { _mm512_srlv_epi64(x, by) }
    }
    #[inline(always)]
    fn rotate_left<const K: i32, const R: i32>(self, x: __m512i) -> __m512i {
        const { assert!(K + R == 64) };
        unsafe { _mm512_rol_epi64::<K>(x) }
    }
    #[inline(always)]
    fn mul_low32(self, a: __m512i, b: __m512i) -> __m512i {
        unsafe { _mm512_mul_epu32(a, b) }
    }
    #[inline(always)]
    fn count_4bits(self, x: __m512i) -> __m512i {
        unsafe { _mm512_popcnt_epi64(x) }
    }
    #[inline(always)]
    fn increment(self, x: __m512i, m: __mmask8) -> __m512i {
        unsafe { _mm512_mask_add_epi64(x, m, x, _mm512_set1_epi64(1)) }
    }
    #[inline(always)]
    fn eq(self, a: __m512i, b: __m512i) -> __mmask8 {
        unsafe { _mm512_cmpeq_epi64_mask(a, b) }
    }
    #[inline(always)]
    fn gt(self, a: __m512i, b: __m512i) -> __mmask8 {
        unsafe { _mm512_cmpgt_epi64_mask(a, b) }
    }
    #[inline(always)]
    fn has_bit(self, x: __m512i, bit: i64) -> __mmask8 {
        unsafe { _mm512_test_epi64_mask(x, _mm512_set1_epi64(bit)) }
    }
    #[inline(always)]
    fn select(self, m: __mmask8, a: __m512i, b: __m512i) -> __m512i {
        unsafe { _mm512_mask_blend_epi64(m, a, b) }
    }
    #[inline(always)]
    fn action_bits(self, masks: [__mmask8; 4]) -> __m512i {
        let mut bits = self.splat(0);
        for (a, m) in masks.into_iter().enumerate() {
            bits = unsafe { _mm512_mask_or_epi64(bits, m, bits, _mm512_set1_epi64(1 << a)) };
        }
        bits
    }

    #[inline(always)]
    fn add_f(self, a: __m512d, b: __m512d) -> __m512d {
        unsafe { _mm512_add_pd(a, b) }
    }
    #[inline(always)]
    fn sub_f(self, a: __m512d, b: __m512d) -> __m512d {
        unsafe { _mm512_sub_pd(a, b) }
    }
    #[inline(always)]
    fn mul_f(self, a: __m512d, b: __m512d) -> __m512d {
        unsafe { _mm512_mul_pd(a, b) }
    }
    #[inline(always)]
    fn max_f(self, a: __m512d, b: __m512d) -> __m512d {
        unsafe { _mm512_max_pd(a, b) }
    }
    #[inline(always)]
    fn neg_f(self, x: __m512d) -> __m512d {
        unsafe {
            _mm512_castsi512_pd(_mm512_xor_si512(
                _mm512_castpd_si512(x),
                _mm512_set1_epi64(i64::MIN),
            ))
        }
    }
    #[inline(always)]
    fn eq_f(self, a: __m512d, b: __m512d) -> __mmask8 {
        unsafe { _mm512_cmpeq_pd_mask(a, b) }
    }
    #[inline(always)]
    fn same_bits(self, a: __m512d, b: __m512d) -> __mmask8 {
        unsafe { _mm512_cmpeq_epi64_mask(_mm512_castpd_si512(a), _mm512_castpd_si512(b)) }
    }
    #[inline(always)]
    fn select_f(self, m: __mmask8, a: __m512d, b: __m512d) -> __m512d {
        unsafe { _mm512_mask_blend_pd(m, a, b) }
    }
    #[inline(always)]
    fn keep_f(self, m: __mmask8, x: __m512d) -> __m512d {
        unsafe { _mm512_maskz_mov_pd(m, x) }
    }

    #[inline(always)]
    fn and_m(self, a: __mmask8, b: __mmask8) -> __mmask8 {
        a & b
    }
    #[inline(always)]
    fn or_m(self, a: __mmask8, b: __mmask8) -> __mmask8 {
        a | b
    }
    #[inline(always)]
    fn and_not_m(self, a: __mmask8, b: __mmask8) -> __mmask8 {
        a & !b
    }
    #[inline(always)]
    fn not_m(self, m: __mmask8) -> __mmask8 {
        !m
    }
    #[inline(always)]
    fn all(self) -> __mmask8 {
        0xFF
    }

    #[inline(always)]
    fn index(self, x: __m512i) -> __m512i {
        x
    }
    #[inline(always)]
    fn table<T>(self, base: *mut f64, tables: [*const T; WIDTH]) -> Tables {
        let offsets = tables.map(|table| (table as u64).wrapping_sub(base as u64));
        Tables {
            base,
            offsets: self.load(offsets),
        }
    }
    #[inline(always)]
    fn pick(self, m: __mmask8, first: Tables, second: Tables) -> Tables {
        Tables {
            base: first.base,
            offsets: self.select(m, first.offsets, second.offsets),
        }
    }
    #[inline(always)]
    unsafe fn get(self, table: Tables, at: __m512i) -> __m512d {
        let at = self.add(table.offsets, self.shl::<3>(at));
        // SAFETY: the caller's.
        unsafe { _mm512_i64gather_pd::<1>(at, table.base) }
    }
    #[inline(always)]
    unsafe fn set(self, table: Tables, at: __m512i, values: __m512d) {
        let at = self.add(table.offsets, self.shl::<3>(at));
        // SAFETY: the caller's; each lane writes its own table, so no two writes meet.
        unsafe { _mm512_i64scatter_pd::<1>(table.base, at, values) }
    }
    #[inline(always)]
    unsafe fn rows(self, table: Tables, states: __m512i) -> [__m512d; 4] {
        let row = self.shl::<2>(states);
        // SAFETY: the caller's.
        kernel::each_action(|a| unsafe { self.get(table, self.add(row, self.splat(a as i64))) })
    }
    #[inline(always)]
    unsafe fn u32s(self, table: Tables, at: __m512i) -> __m512i {
        let at = self.add(table.offsets, self.shl::<2>(at));
        // SAFETY: the caller's.
        unsafe { _mm512_cvtepu32_epi64(_mm512_i64gather_epi32::<1>(at, table.base.cast())) }
    }
    #[inline(always)]
    unsafe fn lookup(self, table: &'static [u64; 64], x: __m512i) -> __m512i {
        // SAFETY: the caller's.
        unsafe { _mm512_i64gather_epi64::<8>(x, table.as_ptr().cast()) }
    }

    #[inline(always)]
    fn factor(self, c: f64, emulating: bool) -> Factor {
        // SAFETY: as for every method here.
        unsafe { Factor::new(c, emulating) }
    }
    #[inline(always)]
    fn times(self, c: Factor, x: __m512d) -> __m512d {
        // SAFETY: as for every method here.
        unsafe { c.times(x) }
    }
}

/// A constant rate or discount `c` as a factor: `x · c` for every lane, the hardware's result, but
/// for inputs below 2⁻¹⁰²¹ formed in integers, where the hardware's product takes its slow path.
/// There a double's bits count its units of 2⁻¹⁰⁷⁴; the product of that count by c's 53-bit
/// significand is formed from 52-bit halves (IFMA's 104-bit products), and scaled back to units
/// rounding to nearest, ties to even: IEEE's rounding, as the spacing of doubles below 2⁻¹⁰²¹
/// is one unit. For 2⁻⁶⁰ ≤ c < 1 (the scalar loop's `subnormal::fraction`) when the process
/// is emulating (`subnormal::Arithmetic`); other factors multiply in hardware throughout.
#[derive(Clone, Copy)]
struct Factor {
    c: __m512d,
    /// c's significand without its leading bit, when it is emulated.
    fraction: Option<u64>,
    /// c = (2⁵² + fraction) · 2⁻⁽⁵²⁺ᵏ⁾: k, from 1 to 60.
    shift: u64,
}

impl Factor {
    #[target_feature(enable = "avx512f")]
    fn new(c: f64, emulating: bool) -> Self {
        let bits = c.to_bits();
        let exponent = (bits >> 52) as i64 - 1023;
        let emulated = emulating && (2f64.powi(-60)..1.0).contains(&c);
        Self {
            c: _mm512_set1_pd(c),
            fraction: emulated.then_some(bits & MANTISSA),
            shift: (-exponent).clamp(1, 60) as u64,
        }
    }

    #[target_feature(enable = "avx512f,avx512dq,avx512ifma")]
    fn times(self, x: __m512d) -> __m512d {
        let bits = _mm512_castpd_si512(x);
        let magnitude = _mm512_andnot_si512(_mm512_set1_epi64(i64::MIN), bits);
        // Nonzero and below 2⁻¹⁰²¹: the bits are the count of units, from 1 to 2⁵³ − 1 (a zero
        // multiplies fast, and most values of a stalled Q-learning run are zeros).
        let small = _mm512_cmplt_epu64_mask(
            _mm512_sub_epi64(magnitude, _mm512_set1_epi64(1)),
            _mm512_set1_epi64((1 << 53) - 1),
        );
        let Some(fraction) = self.fraction.filter(|_| small != 0) else {
            return _mm512_mul_pd(x, self.c);
        };
        // The others in hardware, with the small inputs zeroed so no lane takes the slow path.
        // Zeroed in the integer domain: from a select the compiler multiplies first and selects
        // after, and the slow path is taken all the same (50 ns for a chain of these products
        // on subnormals, against 12 this way).
        let keep = _mm512_movm_epi64(!small);
        let safe = _mm512_castsi512_pd(_mm512_and_si512(bits, keep));
        let hardware = _mm512_mul_pd(safe, self.c);
        // units · (2⁵² + f) = 2⁵² · (units_hi · (2⁵² + f) + units_lo + hi) + lo, where
        // units = units_hi · 2⁵² + units_lo and units_lo · f = hi · 2⁵² + lo.
        let f = _mm512_set1_epi64(fraction as i64);
        let zero = _mm512_setzero_si512();
        let units_lo = _mm512_and_si512(magnitude, _mm512_set1_epi64(MANTISSA as i64));
        let lo = _mm512_madd52lo_epu64(zero, units_lo, f);
        let hi = _mm512_madd52hi_epu64(zero, units_lo, f);
        let above_2_52 = _mm512_cmpge_epu64_mask(magnitude, _mm512_set1_epi64(1 << 52));
        let significand = _mm512_set1_epi64((fraction | 1 << 52) as i64);
        let whole = _mm512_mask_add_epi64(
            _mm512_add_epi64(units_lo, hi),
            above_2_52,
            _mm512_add_epi64(units_lo, hi),
            significand,
        );
        // (whole + lo / 2⁵²) / 2ᵏ, to the nearest unit, ties to even.
        let shift = _mm_cvtsi64_si128(self.shift as i64);
        let quotient = _mm512_srl_epi64(whole, shift);
        let remainder = _mm512_and_si512(whole, _mm512_set1_epi64((1 << self.shift) - 1));
        let half = _mm512_set1_epi64(1 << (self.shift - 1));
        let odd = _mm512_test_epi64_mask(quotient, _mm512_set1_epi64(1));
        let tie = _mm512_cmpeq_epi64_mask(remainder, half);
        let round_up = _mm512_cmpgt_epu64_mask(remainder, half)
            | (tie & (_mm512_test_epi64_mask(lo, lo) | odd));
        let units = _mm512_mask_add_epi64(quotient, round_up, quotient, _mm512_set1_epi64(1));
        let sign = _mm512_and_si512(bits, _mm512_set1_epi64(i64::MIN));
        let emulated = _mm512_castsi512_pd(_mm512_or_si512(units, sign));
        _mm512_mask_blend_pd(small, hardware, emulated)
    }
}

/// A double's significand bits, below its exponent.
const MANTISSA: u64 = (1 << 52) - 1;

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// `Factor::times` on eight values, against the hardware's products one by one.
    fn check(c: f64, xs: [f64; WIDTH]) -> Result<(), TestCaseError> {
        if !available() {
            return Ok(());
        }
        // SAFETY: `available` checked the target features.
        let products = unsafe {
            let factor = Factor::new(c, true);
            Avx512(()).store_f(factor.times(_mm512_loadu_pd(xs.as_ptr())))
        };
        for (x, product) in xs.iter().zip(products) {
            prop_assert_eq!(product.to_bits(), (x * c).to_bits(), "{:e} × {:e}", x, c);
        }
        Ok(())
    }

    /// Doubles of every size near zero: subnormals, normals below 2⁻¹⁰²¹ and above, zeros.
    fn near_zero() -> impl Strategy<Value = f64> {
        prop_oneof![
            (0u64..1 << 53).prop_map(f64::from_bits),
            (0u64..1 << 53).prop_map(|b| -f64::from_bits(b)),
            (0u64..1 << 52).prop_map(|b| f64::from_bits(b | 2 << 52)),
            Just(0.0),
            Just(-0.0),
            (-1e3..1e3f64),
        ]
    }

    proptest! {
        #[test]
        fn products_are_the_hardwares(
            c in prop_oneof![
                Just(0.9), Just(0.5), Just(0.01), Just(0.25), Just(1.0),
                // Every shift from 1 to 60, with any significand.
                (1i32..=60, 0u64..1 << 52).prop_map(|(k, f)| f64::from_bits(f | ((1023 - k) as u64) << 52)),
            ],
            xs in proptest::array::uniform8(near_zero()),
        ) {
            check(c, xs)?;
        }
    }

    #[test]
    fn ties_round_to_even() {
        // 1, 3, 5 units × 0.5: halves, to 0, 2, 2 units; then the largest counts.
        let units = |n: u64| f64::from_bits(n);
        check(
            0.5,
            [
                units(1),
                units(3),
                units(5),
                units(7),
                units((1 << 53) - 1),
                units(1 << 52),
                -units(3),
                units(2),
            ],
        )
        .unwrap();
    }
}
