#!/usr/bin/env python3
"""Faithful Python port of crates/algorithms/src/subnormal.rs (add, mul and helpers), checked
bit for bit against the machine's IEEE-754 double `+` and `*` (round to nearest, ties to even).

Rust semantics mirrored:
  * u64 arithmetic: wrapping_sub masks to 64 bits; plain `-`/`+` on u64 are asserted not to
    overflow (debug builds would panic, release would wrap: either way a bug).
  * `f as u64`: saturating, NaN -> 0, negative -> 0, truncation toward zero.
  * u128: Python ints, asserted < 2**128; shift amounts asserted < 128.
  * f64::copysign / abs / to_bits / from_bits through struct.
"""
import math
import random
import struct
import sys
from collections import Counter
from multiprocessing import Pool

M64 = (1 << 64) - 1
U128 = 1 << 128


def b(x):
    return struct.unpack("<Q", struct.pack("<d", x))[0]


def f(u):
    assert 0 <= u <= M64, u
    return struct.unpack("<d", struct.pack("<Q", u))[0]


def as_u64(x):  # Rust `x as u64`
    if math.isnan(x) or x <= 0.0:
        return 0
    if x >= 18446744073709551616.0:
        return M64
    return int(x)  # truncates toward zero


def u64_sub(a, c):  # plain `-` on u64: must not underflow
    assert a >= c, ("u64 underflow", a, c)
    return a - c


def u64_add(a, c):
    assert a + c <= M64, ("u64 overflow", a, c)
    return a + c


SIGN = 1 << 63
NOSIGN = M64 ^ SIGN
MANTISSA = (1 << 52) - 1
ADD_LIMIT = (1023 - 969) << 52
NORMAL = 1 << 52
MUL_LIMIT = (1023 - 1000) << 52
FACTOR_LO, FACTOR_HI = 1023 - 60, 1023 + 52  # Range: lo..hi (hi excluded)
NEAR_ZERO = (1023 - 960) << 52
TWO_52 = float(1 << 52)
UNITS = 1074 << 52

STATS = Counter()


def small_nonzero(bits, limit):
    return ((bits - 1) & M64) < limit - 1


def small_normal(bits):
    return ((bits - NORMAL) & M64) < ADD_LIMIT - NORMAL


def near_zero(x):
    return small_nonzero(b(x) & NOSIGN, NEAR_ZERO)


def add(x, y):
    a, c = b(x) & NOSIGN, b(y) & NOSIGN
    if small_normal(a) and small_normal(c):
        return add_small(x, y)
    return x + y


def mul(x, c):
    if small_nonzero(b(x) & NOSIGN, MUL_LIMIT):
        return mul_small(x, c)
    return x * c


def add_small(x, y):
    STATS["add_small"] += 1
    signed = lambda v: math.copysign(in_units(b(v) & NOSIGN), v)
    s = signed(x) + signed(y)
    return from_units(abs(s), b(s) & SIGN)


def mul_small(x, c):
    factor = b(c) & NOSIGN
    exponent = factor >> 52
    if not (FACTOR_LO <= exponent < FACTOR_HI):
        STATS["mul_small_hw"] += 1
        return x * c
    STATS["mul_small"] += 1
    product = in_units(b(x) & NOSIGN) * f(factor)
    sign = (b(x) ^ b(c)) & SIGN
    below = product - 0.5
    if product < TWO_52 and (below + TWO_52) - TWO_52 == below and factor & MANTISSA != 0:
        return half_unit_product(x, factor, as_u64(below), sign, below)
    return from_units(product, sign)


def half_unit_product(x, factor, whole, sign, below=None):
    mantissa = (factor & MANTISSA) | (1 << 52)
    exact = units(b(x) & NOSIGN) * mantissa
    assert exact < U128
    shift = u64_sub(1075, factor >> 52)
    assert 1 <= shift <= 112
    t = 2 * whole + 1
    assert t <= M64
    assert shift - 1 < 128
    half = t << (shift - 1)
    assert half < U128, ("u128 overflow of half", hex(b(x)), hex(factor))
    STATS["max_half_bits"] = max(STATS["max_half_bits"], half.bit_length())
    up = exact > half or (exact == half and whole & 1 == 1)
    # classification only (not part of the port)
    STATS["half_path"] += 1
    if below == -0.5:
        STATS["half_path_whole0_from_-0.5"] += 1
    STATS["half_path_" + ("above" if exact > half else "below" if exact < half else "exact_tie")] += 1
    if whole + int(up) == 1 << 52:
        STATS["half_path_to_smallest_normal"] += 1
    return f(u64_add(whole, int(up)) | sign)


def in_units(bits):
    if bits < NORMAL:
        return float(bits)  # `bits as f64`: exact here (bits < 2**52)
    r = u64_add(bits, UNITS)
    assert (r >> 52) < 2047
    return f(r)


def from_units(count, sign):
    if count < TWO_52:
        bits = u64_sub(b(count + TWO_52), b(TWO_52))
    else:
        bits = u64_sub(b(count), UNITS)
    if bits == NORMAL:
        STATS["from_units_smallest_normal"] += 1
    return f(bits | sign)


def units(bits):
    exponent = bits >> 52
    mantissa = bits & MANTISSA
    if exponent == 0:
        return mantissa
    r = (mantissa | (1 << 52)) << (exponent - 1)
    assert r < U128
    return r


# ----------------------------------------------------------------------------------------------
FAIL = []


def check_add(x, y, kind):
    STATS["add:" + kind] += 1
    got, want = add(x, y), x + y
    if b(got) != b(want) and not (math.isnan(got) and math.isnan(want)):
        FAIL.append(("add", kind, hex(b(x)), hex(b(y)), hex(b(got)), hex(b(want))))


def check_mul(x, c, kind):
    STATS["mul:" + kind] += 1
    got, want = mul(x, c), x * c
    if b(got) != b(want) and not (math.isnan(got) and math.isnan(want)):
        FAIL.append(("mul", kind, hex(b(x)), hex(b(c)), hex(b(got)), hex(b(want))))


def rand_small(rng, top_exp=130):
    """A magnitude's bits concentrated near zero: exponent field 0..top_exp, random mantissa,
    or few units, or near a binade edge."""
    r = rng.random()
    if r < 0.15:
        return rng.randrange(0, 1 << rng.randrange(1, 53))  # subnormal, log-uniform count
    e = rng.randrange(0, top_exp)
    m = rng.getrandbits(52)
    if r < 0.3:
        m = rng.choice([0, 1, 2, MANTISSA, MANTISSA - 1, rng.getrandbits(8)])
    return (e << 52) | m


def signed(rng, bits):
    return f(bits | (SIGN if rng.random() < 0.5 else 0))


THRESH = []
for t in [0, NORMAL, ADD_LIMIT, MUL_LIMIT, NEAR_ZERO, 1, 2, MANTISSA, NORMAL * 2,
          ADD_LIMIT + (4 << 52), MUL_LIMIT + (4 << 52), (1023 - 900) << 52, 0x7FF0000000000000]:
    for d in (-2, -1, 0, 1, 2):
        if 0 <= t + d <= 0x7FF0000000000000:
            THRESH.append(t + d)
THRESH.append(0x7FF8000000000000)  # NaN

RATES = [0.5, 0.9, 0.99, 0.1, 0.3, 0.75, 0.25, 1.0, 0.01, 1e-18, 2.0 ** -60,
         math.nextafter(2.0 ** -60, 0), math.nextafter(2.0 ** -60, 1), 3.0, 2.0 ** 51,
         2.0 ** 52, math.nextafter(2.0 ** 52, 0), 0.7, 1.5, 0.375, 0.999, 0.95, 1 / 3, 0.2,
         0.0, -0.0, math.inf, 5e-324, 2.2250738585072014e-308, 1e-30]


def job(args):
    which, seed, n = args
    rng = random.Random(seed)
    FAIL.clear()
    STATS.clear()
    if which == "add_random":
        for _ in range(n):
            check_add(signed(rng, rand_small(rng, 62)), signed(rng, rand_small(rng, 62)), "random<=2^-960")
    elif which == "add_wide":
        for _ in range(n):
            check_add(signed(rng, rand_small(rng, 130)), signed(rng, rand_small(rng, 130)), "random<=2^-900")
    elif which == "add_cancel":
        for _ in range(n):
            a = rng.randrange(1, ADD_LIMIT + (4 << 52))
            if rng.random() < 0.3:  # at a binade edge
                a = (rng.randrange(1, 60) << 52) + rng.randrange(-3, 4)
            d = rng.randrange(-64, 65)
            c = max(a + d, 0)
            x = signed(rng, a)
            y = -math.copysign(f(c), x) if rng.random() < 0.9 else math.copysign(f(c), x)
            check_add(x, y, "cancel")
    elif which == "add_thresh":
        for t in THRESH:
            for s in THRESH:
                for sx in (0, SIGN):
                    for sy in (0, SIGN):
                        check_add(f(t | sx), f(s | sy), "threshold x threshold")
        for _ in range(n):
            t = rng.choice(THRESH) | (SIGN if rng.random() < 0.5 else 0)
            x, y = f(t), signed(rng, rand_small(rng, 130))
            if rng.random() < 0.5:
                x, y = y, x
            check_add(x, y, "threshold x random")
    elif which == "add_to_normal":
        # sums whose exact value is just below / at / above 2^52 units (the smallest normal)
        for _ in range(n):
            a = rng.randrange(NORMAL, NORMAL * 3)
            target = NORMAL + rng.randrange(-5, 6)
            # y such that |x| + |y| or |x| - |y| ~ target units
            xu = units(a)
            if rng.random() < 0.5:
                yu = xu - target
                if yu <= 0:
                    continue
                x, y = f(a), -f(yu_bits(yu, rng))
            else:
                yu = target - xu if target > xu else xu + target
                if yu <= 0:
                    continue
                x, y = f(a), f(yu_bits(yu, rng)) * (1 if target > xu else -1)
            if rng.random() < 0.5:
                x, y = -x, -y
            check_add(x, y, "sum near smallest normal")
    elif which == "mul_random":
        for _ in range(n):
            x = signed(rng, rand_small(rng, 130))
            r = rng.random()
            if r < 0.4:
                c = rng.choice(RATES)
            elif r < 0.8:
                c = rng.random()
            elif r < 0.9:
                c = f(rng.randrange(FACTOR_LO << 52, FACTOR_HI << 52))
            else:
                c = f(rng.getrandbits(63))
            if rng.random() < 0.3:
                c = -c
            check_mul(x, c, "random x, rate")
    elif which == "mul_thresh":
        for t in THRESH:
            for c in RATES:
                for sx in (0, SIGN):
                    for cc in (c, -c):
                        check_mul(f(t | sx), cc, "threshold x rate")
        for _ in range(n):
            check_mul(f(rng.choice(THRESH) | (SIGN if rng.random() < 0.5 else 0)),
                      rng.random() if rng.random() < 0.5 else f(rng.getrandbits(63)), "threshold x random c")
    elif which == "mul_few":
        # 1..10^6 units times every listed rate, both signs, plus random rates
        lo, hi = n
        for count in range(lo, hi):
            for c in RATES:
                check_mul(f(count), c, "few units x listed rate")
            check_mul(-f(count), rng.choice(RATES), "few units x listed rate")
            check_mul(f(count | (SIGN if count & 1 else 0)), rng.random(), "few units x random c")
    elif which == "mul_half":
        # products that round to a half unit: constructed near w + 0.5
        for _ in range(n):
            r = rng.random()
            if r < 0.25:
                c = rng.choice(RATES[:14] + [rng.random()])
            elif r < 0.5:
                c = f(rng.randrange(FACTOR_LO << 52, (1023 + 1) << 52))  # 2^-60 .. 2
            elif r < 0.75:  # small factors: many units, P within c/2 of a half, hidden by rounding
                c = f(rng.randrange(FACTOR_LO << 52, (1023 - 20) << 52))
            else:  # few mantissa bits: exact ties
                c = (2 * rng.randrange(1, 64) + 1) * 2.0 ** rng.randrange(-66, 45)
                if not (2.0 ** -60 <= c < 2.0 ** 52):
                    continue
            # target half: anywhere below 2^52 units, log-uniform, incl. just below 2^52
            k = rng.randrange(0, 53)
            w = rng.randrange(0, 1 << k) if rng.random() < 0.8 else (1 << 52) - rng.randrange(1, 50)
            h = w + 0.5
            xu = int(round(h / c)) if h / c < 2.0 ** 80 else 0
            for d in (-2, -1, 0, 1, 2):
                X = xu + d
                if X <= 0 or X >= (1 << 74):
                    continue
                xb = units_to_bits(X)
                if xb is None:
                    continue
                x = f(xb)
                if rng.random() < 0.5:
                    x = -x
                check_mul(x, c if rng.random() < 0.7 else -c, "constructed near half unit")
    elif which == "mul_tiny_product":
        # products < 2^-54 units: `below` rounds to -0.5 and `below as u64` saturates to 0
        for _ in range(n):
            c = f(rng.randrange(FACTOR_LO << 52, (1023 - 50) << 52))
            X = rng.randrange(1, 1 << rng.randrange(1, 12))
            check_mul(f(X | (SIGN if rng.random() < 0.5 else 0)), c, "tiny product")
    elif which == "mul_near_2_52":
        # products just below / at / above 2^52 units
        for _ in range(n):
            r = rng.random()
            c = rng.random() if r < 0.5 else f(rng.randrange(FACTOR_LO << 52, FACTOR_HI << 52))
            target = 2.0 ** 52 + rng.uniform(-3, 3)
            X0 = int(target / c)
            for d in (-1, 0, 1, 2):
                X = X0 + d
                if X <= 0 or X >= (1 << 74):
                    continue
                xb = units_to_bits(X)
                if xb is None:
                    continue
                check_mul(f(xb | (SIGN if rng.random() < 0.5 else 0)), c, "product near 2^52 units")
    elif which == "learners":
        # the rewritten learner expressions against the plain ones they replaced (b691d82)
        def val():
            r = rng.random()
            if r < 0.1:
                return rng.choice([0.0, -0.0, -1.0, 1.0, 10.0, -0.5])
            return signed(rng, rand_small(rng, 140))
        rates = [0.5, 0.9, 0.99, 0.1, 0.3, 0.05, 0.01, 0.2]
        for _ in range(n):
            q, target, next_value = val(), val(), val()
            alpha, gamma = rng.choice(rates + [rng.random()]), rng.choice(rates + [rng.random()])
            reward = rng.choice([0.0, -0.0, -1.0, 1.0, 100.0, -0.01, val()])
            eps = rng.choice([0.0, 0.1, 0.05, 0.2, 1.0, rng.random()])
            # QTable::update
            plain = q + alpha * (target - q)
            new = (add(q, mul(add(target, -q), alpha)) if near_zero(target) else q + alpha * (target - q))
            cmp_expr("QTable::update", plain, new, (q, target, alpha))
            # td_target (non-terminal)
            plain = reward + gamma * next_value
            new = add(reward, mul(next_value, gamma)) if near_zero(next_value) else reward + gamma * next_value
            cmp_expr("td_target", plain, new, (reward, gamma, next_value))
            # Lane::step discount
            cmp_expr("discount", q * gamma, mul(q, gamma), (q, gamma))
            # DoubleQ::select
            cmp_expr("DoubleQ::select", q + target, add(q, target), (q, target))
            # ExpectedSarsa::learn: Rust 1.95 `Sum` for f64 is fold(-0.0, +)
            row = [val() for _ in range(rng.choice([4, 8]))]
            if rng.random() < 0.05:
                row = [rng.choice([0.0, -0.0]) for _ in row]
            best = -math.inf
            for v in row:
                best = v if v > best else best
            s_plain = -0.0
            for v in row:
                s_plain = s_plain + v
            mean_plain = s_plain / float(len(row))
            exp_plain = eps * mean_plain + (1.0 - eps) * best
            s_new = -0.0
            for v in row:
                s_new = add(s_new, v)
            mean_new = mul(s_new, 1.0 / float(len(row)))
            exp_new = add(mul(mean_new, eps), mul(best, 1.0 - eps))
            cmp_expr("ExpectedSarsa expected", exp_plain, exp_new, tuple(row) + (eps,))
    return FAIL[:50], len(FAIL), dict(STATS)


def cmp_expr(kind, plain, new, inputs):
    STATS["learner:" + kind] += 1
    if b(plain) != b(new):
        FAIL.append(("learner", kind, [hex(b(v)) for v in inputs], hex(b(new)), hex(b(plain))))


def units_to_bits(X):
    """Bits of the double that is exactly X units, or None if X is not representable."""
    if X < (1 << 52):
        return X
    e = X.bit_length() - 53  # X = m * 2^e with m 53 bits
    if X & ((1 << e) - 1):
        return None
    return ((e + 1) << 52) | ((X >> e) & MANTISSA)


def yu_bits(yu, rng):
    r = units_to_bits(yu)
    if r is None:  # round to a representable count (still a valid test input)
        e = yu.bit_length() - 53
        r = units_to_bits((yu >> e) << e)
    return r


def main():
    scale = float(sys.argv[1]) if len(sys.argv) > 1 else 1.0
    N = lambda k: int(k * scale)
    jobs = []
    for i in range(4):
        jobs += [("add_random", 100 + i, N(600_000)), ("add_wide", 200 + i, N(400_000)),
                 ("add_cancel", 300 + i, N(400_000)), ("mul_random", 400 + i, N(500_000)),
                 ("mul_half", 500 + i, N(300_000)), ("add_to_normal", 900 + i, N(100_000)),
                 ("mul_near_2_52", 1000 + i, N(100_000)), ("mul_tiny_product", 1100 + i, N(50_000))]
    jobs += [("learners", 1200 + i, N(150_000)) for i in range(4)]
    jobs += [("add_thresh", 600, N(400_000)), ("mul_thresh", 700, N(400_000))]
    step = 125_000
    for lo in range(1, 1_000_001, step):
        jobs.append(("mul_few", 800 + lo, (lo, min(lo + step, 1_000_001))))
    total = Counter()
    fails = []
    nfail = 0
    with Pool(2) as pool:
        for fl, nf, st in pool.imap_unordered(job, jobs):
            fails += fl
            nfail += nf
            for k, v in st.items():
                if k == "max_half_bits":
                    total[k] = max(total[k], v)
                else:
                    total[k] += v
    for k in sorted(total):
        print(f"{k:45s} {total[k]:>12,}")
    print("cases:", sum(v for k, v in total.items() if k.startswith(("add:", "mul:"))))
    print("MISMATCHES:", nfail)
    for x in fails[:50]:
        print(x)


if __name__ == "__main__":
    main()
