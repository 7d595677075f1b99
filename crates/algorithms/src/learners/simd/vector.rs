//! The operations the vector kernel is written in, over `W` lanes of 64-bit values: the few
//! that AVX2 and AVX-512 do differently (masks as vectors or as bits; gathers and scatters or
//! loads, shuffles and stores; vector popcount or a byte shuffle; a rotate or two shifts) and
//! the plain ones around them. The kernel (`kernel::run`) is written once against this
//! trait; `avx2` and `avx512` are its two instantiations.
//!
//! The trait is hand-written rather than taken from a portable-SIMD crate: the kernel's bits
//! rest on exactly these instructions (a gather of `u32` transitions widened to 64 bits, IFMA's
//! 52-bit products for the exact near-zero arithmetic, AVX-512's bit masks), which such crates
//! do not expose, and `std::simd` is not stable.
//!
//! Every method is `#[inline(always)]` and compiles to its instructions only once inlined into
//! a function that enables them: each instantiation's `run`, which carries the
//! `#[target_feature]`. A value of the implementing type is the proof that the CPU has them.

/// `W` lanes of 64-bit integers and doubles, their masks, and each lane's own tables.
///
/// # Safety
/// A value of the type exists only on a CPU with the instructions its methods use, so calling
/// them is sound wherever one is at hand.
pub(super) unsafe trait Vector<const W: usize>: Copy {
    /// `W` lanes of `u64`.
    type I: Copy;
    /// `W` lanes of `f64`.
    type F: Copy;
    /// A set of lanes.
    type M: Copy;
    /// Each lane's index into its own table, as the loads and stores take it.
    type Index: Copy;
    /// Each lane's own table (`f64`s or `u32`s), a separate allocation per lane.
    type Table: Copy;
    /// A rate or discount `c` to multiply by, as [`Vector::times`] forms the products.
    type Factor: Copy;

    /// The lanes of `values`, lane `i` from `values[i]`.
    fn load(self, values: [u64; W]) -> Self::I;
    fn load_f(self, values: [f64; W]) -> Self::F;
    /// The lanes whose `lanes[i]` holds.
    fn mask(self, lanes: [bool; W]) -> Self::M;
    /// Lane `i` at `[i]`.
    fn store(self, v: Self::I) -> [u64; W];
    fn store_f(self, v: Self::F) -> [f64; W];
    /// Bit `i` for lane `i`.
    fn bits(self, m: Self::M) -> u8;
    fn splat(self, x: i64) -> Self::I;
    fn splat_f(self, x: f64) -> Self::F;

    fn add(self, a: Self::I, b: Self::I) -> Self::I;
    fn and(self, a: Self::I, b: Self::I) -> Self::I;
    fn or(self, a: Self::I, b: Self::I) -> Self::I;
    fn xor(self, a: Self::I, b: Self::I) -> Self::I;
    /// Each lane shifted left by `K` bits.
    fn shl<const K: i32>(self, x: Self::I) -> Self::I;
    /// Each lane shifted right (logical) by `K` bits.
    fn shr<const K: i32>(self, x: Self::I) -> Self::I;
    /// Each lane of `x` shifted right (logical) by that lane of `by`.
    fn shr_lanes(self, x: Self::I, by: Self::I) -> Self::I;
    /// Each lane rotated left by `K` bits (`R` = 64 − `K`).
    fn rotate_left<const K: i32, const R: i32>(self, x: Self::I) -> Self::I;
    /// The product of each lane's low 32 bits, as 64 bits.
    fn mul_low32(self, a: Self::I, b: Self::I) -> Self::I;
    /// The number of set bits of each lane, a value below 16 (AVX2 counts by a byte shuffle).
    fn count_4bits(self, x: Self::I) -> Self::I;
    /// `x + 1` in the lanes of `m`, `x` elsewhere.
    fn increment(self, x: Self::I, m: Self::M) -> Self::I;
    fn eq(self, a: Self::I, b: Self::I) -> Self::M;
    /// `a > b`, as signed integers.
    fn gt(self, a: Self::I, b: Self::I) -> Self::M;
    /// The lanes of `x` with the single bit `bit` set.
    fn has_bit(self, x: Self::I, bit: i64) -> Self::M;
    /// `b` in the lanes of `m`, `a` elsewhere.
    fn select(self, m: Self::M, a: Self::I, b: Self::I) -> Self::I;
    /// Each lane's 4-bit set of actions: bit `a` where `masks[a]` holds the lane.
    fn action_bits(self, masks: [Self::M; 4]) -> Self::I;

    fn add_f(self, a: Self::F, b: Self::F) -> Self::F;
    fn sub_f(self, a: Self::F, b: Self::F) -> Self::F;
    fn mul_f(self, a: Self::F, b: Self::F) -> Self::F;
    fn max_f(self, a: Self::F, b: Self::F) -> Self::F;
    /// `x` with its sign flipped.
    fn neg_f(self, x: Self::F) -> Self::F;
    /// `a == b`, ordered (false for NaN).
    fn eq_f(self, a: Self::F, b: Self::F) -> Self::M;
    /// The lanes where `a` and `b` have the same bits.
    fn same_bits(self, a: Self::F, b: Self::F) -> Self::M;
    fn select_f(self, m: Self::M, a: Self::F, b: Self::F) -> Self::F;
    /// `x` in the lanes of `m`, +0 elsewhere.
    fn keep_f(self, m: Self::M, x: Self::F) -> Self::F;

    fn and_m(self, a: Self::M, b: Self::M) -> Self::M;
    fn or_m(self, a: Self::M, b: Self::M) -> Self::M;
    /// The lanes of `a` outside `b`.
    fn and_not_m(self, a: Self::M, b: Self::M) -> Self::M;
    fn not_m(self, m: Self::M) -> Self::M;
    /// Every lane.
    fn all(self) -> Self::M;

    /// `x` as the loads and stores take an index.
    fn index(self, x: Self::I) -> Self::Index;
    /// Each lane's table from its own pointer; `base` is lane 0's Q table, which tables reached
    /// by offset are measured from (every lane's own allocation all the same).
    fn table<T>(self, base: *mut f64, tables: [*const T; W]) -> Self::Table;
    /// Each lane's table of `first` outside `m`, of `second` in it.
    fn pick(self, m: Self::M, first: Self::Table, second: Self::Table) -> Self::Table;
    /// Each lane's `f64` at its index.
    ///
    /// # Safety
    /// Each lane's index is below its table's length.
    unsafe fn get(self, table: Self::Table, at: Self::Index) -> Self::F;
    /// Sets each lane's `f64` at its index; lanes write their own tables, so no two writes
    /// meet.
    ///
    /// # Safety
    /// As [`Vector::get`], and `table` was made ([`Vector::table`]) from pointers that may write:
    /// each lane's own Q table from `as_mut_ptr`, with no other reference to it used meanwhile.
    unsafe fn set(self, table: Self::Table, at: Self::Index, values: Self::F);
    /// Each lane's row of 4 `f64`s at its state, action by action.
    ///
    /// # Safety
    /// Each lane's `4 · state + 4` is at most its table's length.
    unsafe fn rows(self, table: Self::Table, states: Self::I) -> [Self::F; 4];
    /// Each lane's `u32` at its index, widened.
    ///
    /// # Safety
    /// As [`Vector::get`], for a table of `u32`s.
    unsafe fn u32s(self, table: Self::Table, at: Self::Index) -> Self::I;
    /// `table[x]` in each lane.
    ///
    /// # Safety
    /// Each lane of `x` is below 64.
    unsafe fn lookup(self, table: &'static [u64; 64], x: Self::I) -> Self::I;

    /// `c` as a factor; `emulating` asks for the exact integer products near zero where the
    /// instantiation has them ([`subnormal`](crate::subnormal)).
    fn factor(self, c: f64, emulating: bool) -> Self::Factor;
    /// `x · c` in every lane, the hardware's bits.
    fn times(self, c: Self::Factor, x: Self::F) -> Self::F;
}
