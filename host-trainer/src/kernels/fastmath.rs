//! `exp` and `ln` for `f32` written as plain arithmetic, so that loops calling them vectorise.
//!
//! A loop that calls the C library's `expf`/`logf` makes one scalar call per element, which
//! was about 4 % of a MAMBPO env step (the world model's log-variance clamp calls both for
//! every output). These versions are branch-free (selects only), so inside a [`crate::wide_fn!`]
//! loop they compile to 16-lane AVX-512 code. They are accurate to a few units in the last place
//! (tested against f64 over their ranges below), not correctly rounded, and the same code gives
//! the same bits in the baseline and the wide build.

const LN2_HI: f32 = 0.693_359_4; // 0.693359375 = 355/512: n·LN2_HI is exact for |n| < 2^15
const LN2_LO: f32 = -2.121_944_4e-4; // ln 2 − LN2_HI
/// 1.5·2^23: adding and subtracting it rounds an `f32` below 2^22 in magnitude to an integer.
const ROUND_MAGIC: f32 = 12_582_912.0;

/// `e^x` for `x ≤ 88` (relative error below 3e-7). Below −87.3 the result is held at about
/// 1.2e-38 (the smallest normal `f32` range) instead of going subnormal or zero; NaN gives NaN.
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    // Not `max`: it would turn NaN into the bound.
    let x = if x < -87.3 { -87.3 } else { x };
    let n = (x * std::f32::consts::LOG2_E + ROUND_MAGIC) - ROUND_MAGIC;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    // Taylor series of e^r to r^7 on |r| ≤ ln2/2: truncation below 3e-9.
    let p = 1.0 / 5040.0;
    let p = p * r + 1.0 / 720.0;
    let p = p * r + 1.0 / 120.0;
    let p = p * r + 1.0 / 24.0;
    let p = p * r + 1.0 / 6.0;
    let p = p * r + 0.5;
    let p = p * r + 1.0;
    let p = p * r + 1.0;
    // 2^n from its exponent bits; NaN casts to 0, and p is NaN then anyway.
    let scale = f32::from_bits(((n as i32 + 127) as u32) << 23);
    p * scale
}

/// `ln y` for normal positive `y` (absolute error below 2e-7 for y in [0.5, 2], relative
/// below 2e-7 elsewhere); NaN gives NaN.
#[inline(always)]
pub fn ln(y: f32) -> f32 {
    let bits = y.to_bits();
    let e = ((bits >> 23) & 0xff) as i32 - 127;
    // The mantissa as m in [1, 2), then moved to [√½, √2) so that s below is at most 0.1716.
    let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
    let big = m > std::f32::consts::SQRT_2;
    let m = if big { 0.5 * m } else { m };
    let e = (if big { e + 1 } else { e }) as f32;
    // ln m = 2·atanh(s) = 2(s + s³/3 + s⁵/5 + s⁷/7 + s⁹/9 + …), s = (m − 1)/(m + 1).
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let q = 1.0 / 9.0;
    let q = q * s2 + 1.0 / 7.0;
    let q = q * s2 + 1.0 / 5.0;
    let q = q * s2 + 1.0 / 3.0;
    let ln_m = 2.0 * s + 2.0 * s * (s2 * q);
    let out = e * LN2_HI + (ln_m + e * LN2_LO);
    if y.is_nan() {
        y
    } else {
        out
    }
}

/// `tanh u` (relative error below 1e-6, absolute below 2e-7); NaN gives NaN. Below
/// |u| = 0.25 the Taylor series to u¹⁵ (truncation below 1e-11 relative), above it
/// `(1 − e)/(1 + e)` with `e = e^{−2|u|}`, which no longer cancels badly there.
#[inline(always)]
pub fn tanh(u: f32) -> f32 {
    let au = u.abs();
    let e = exp(-2.0 * au);
    let far = (1.0 - e) / (1.0 + e);
    let u2 = u * u;
    let q = -929_569.0 / 638_512_875.0;
    let q = q * u2 + 21_844.0 / 6_081_075.0;
    let q = q * u2 - 1_382.0 / 155_925.0;
    let q = q * u2 + 62.0 / 2_835.0;
    let q = q * u2 - 17.0 / 315.0;
    let q = q * u2 + 2.0 / 15.0;
    let q = q * u2 - 1.0 / 3.0;
    let near = au + au * (u2 * q);
    let t = if au < 0.25 { near } else { far };
    t.copysign(u)
}

/// `softplus x = ln(1 + e^x)` as `max(x, 0) + ln(1 + e^{−|x|})` (absolute error below 3e-7);
/// NaN gives NaN.
#[inline(always)]
pub fn softplus(x: f32) -> f32 {
    let pos = if x > 0.0 { x } else { 0.0 };
    let s = pos + ln(1.0 + exp(-x.abs()));
    if x.is_nan() {
        x
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(lo: f64, hi: f64, n: usize) -> impl Iterator<Item = f32> {
        (0..=n).map(move |i| (lo + (hi - lo) * i as f64 / n as f64) as f32)
    }

    #[test]
    fn exp_matches_f64_over_its_range() {
        let mut worst = 0.0f64;
        for x in grid(-87.0, 88.0, 200_000).chain(grid(-1.0, 1.0, 100_000)) {
            let want = f64::from(x).exp();
            let got = f64::from(exp(x));
            worst = worst.max(((got - want) / want).abs());
        }
        assert!(worst < 3e-7, "worst relative error {worst}");
        assert_eq!(exp(0.0), 1.0);
        // Held at the smallest normals far below, never subnormal, zero or NaN.
        for x in [-87.3f32, -100.0, -1e30, f32::NEG_INFINITY] {
            let v = exp(x);
            assert!(v.is_normal() && v < 1.3e-38, "exp({x}) = {v}");
        }
        assert!(exp(f32::NAN).is_nan());
    }

    #[test]
    fn ln_matches_f64_over_its_range() {
        let (mut worst_abs, mut worst_rel) = (0.0f64, 0.0f64);
        for y in grid(0.5, 2.0, 200_000) {
            let got = f64::from(ln(y));
            worst_abs = worst_abs.max((got - f64::from(y).ln()).abs());
        }
        for y in grid(2.0, 1e6, 200_000).chain(grid(1e-30, 0.5, 100_000)) {
            let want = f64::from(y).ln();
            let got = f64::from(ln(y));
            worst_rel = worst_rel.max(((got - want) / want).abs());
        }
        assert!(
            worst_abs < 2e-7,
            "worst absolute error on [0.5, 2]: {worst_abs}"
        );
        assert!(
            worst_rel < 2e-7,
            "worst relative error elsewhere: {worst_rel}"
        );
        assert_eq!(ln(1.0), 0.0);
        assert!(ln(f32::NAN).is_nan());
    }

    #[test]
    fn tanh_matches_f64_over_its_range() {
        let (mut worst_abs, mut worst_rel) = (0.0f64, 0.0f64);
        for u in grid(-20.0, 20.0, 400_000).chain(grid(-0.3, 0.3, 100_000)) {
            let want = f64::from(u).tanh();
            let got = f64::from(tanh(u));
            worst_abs = worst_abs.max((got - want).abs());
            if want != 0.0 {
                worst_rel = worst_rel.max(((got - want) / want).abs());
            }
        }
        assert!(worst_abs < 2e-7, "worst absolute error {worst_abs}");
        assert!(worst_rel < 1e-6, "worst relative error {worst_rel}");
        assert_eq!(tanh(0.0), 0.0);
        assert_eq!(tanh(1e-30), 1e-30);
        assert_eq!(tanh(100.0), 1.0);
        assert_eq!(tanh(-1e30), -1.0);
        assert!(tanh(f32::NAN).is_nan());
    }

    #[test]
    fn softplus_matches_f64_over_its_range() {
        let mut worst = 0.0f64;
        for x in grid(-90.0, 90.0, 400_000).chain(grid(-2.0, 2.0, 100_000)) {
            let x64 = f64::from(x);
            let want = x64.max(0.0) + (-x64.abs()).exp().ln_1p();
            worst = worst.max((f64::from(softplus(x)) - want).abs() / want.max(1.0));
        }
        assert!(worst < 3e-7, "worst error {worst}");
        assert!(softplus(f32::NAN).is_nan());
        assert_eq!(softplus(f32::INFINITY), f32::INFINITY);
    }
}
