//! Branch-free sin/cos, atan2 and rounding for the lane-parallel energy pass
//! ([`super::chunk`]): straight-line f64 arithmetic and bit operations, so that
//! a loop over a chunk's edges or vertices compiles to SIMD code (libm's calls
//! and the table of [`crate::frame::atan2`] would keep it scalar).
//!
//! No fused multiply-adds and no reassociation: the baseline (SSE2) and the AVX2
//! build of the pass give the same bits.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

/// 1.5·2⁵²: x + MAGIC − MAGIC rounds x to an integer (ties to even) for |x| < 2⁵¹,
/// and the low bits of x + MAGIC are that integer (two's complement).
const MAGIC: f64 = 6_755_399_441_055_744.0;

/// Above this |x| [`sin_cos_all`] uses libm (the three-part π/2 below keeps
/// the reduced argument exact to ~1e-22 only for |x/(π/2)| < 2²⁰).
const SINCOS_LIMIT: f64 = 1e5;

/// x rounded to the nearest integer (ties to even), for |x| < 2⁵¹.
#[inline(always)]
pub(crate) fn round(x: f64) -> f64 {
    (x + MAGIC) - MAGIC
}

/// (sin x, cos x) for |x| ≤ [`SINCOS_LIMIT`]: x = qπ/2 + r with |r| ≤ π/4
/// (Cody–Waite, π/2 in three 33-bit parts, so q·part is exact), then fdlibm's
/// kernel polynomials (__kernel_sin, __kernel_cos, < 1 ulp on |r| ≤ π/4) and the
/// quadrant from q's two low bits.
#[inline(always)]
pub(crate) fn sin_cos(x: f64) -> (f64, f64) {
    const PIO2_1: f64 = 1.570_796_326_734_125_6; // first 33 bits of π/2
    const PIO2_2: f64 = 6.077_100_506_303_966e-11; // next 33 bits
    const PIO2_3: f64 = 2.022_266_248_711_166_5e-21; // next 33 bits
    const S1: f64 = -1.666_666_666_666_663_2e-1;
    const S2: f64 = 8.333_333_333_322_49e-3;
    const S3: f64 = -1.984_126_982_985_795e-4;
    const S4: f64 = 2.755_731_370_707_006_8e-6;
    const S5: f64 = -2.505_076_025_340_686_3e-8;
    const S6: f64 = 1.589_690_995_211_55e-10;
    const C1: f64 = 4.166_666_666_666_66e-2;
    const C2: f64 = -1.388_888_888_887_411e-3;
    const C3: f64 = 2.480_158_728_947_673e-5;
    const C4: f64 = -2.755_731_435_139_066_3e-7;
    const C5: f64 = 2.087_572_321_298_175e-9;
    const C6: f64 = -1.135_964_755_778_819_5e-11;
    let qm = x * std::f64::consts::FRAC_2_PI + MAGIC;
    let n = qm.to_bits();
    let q = qm - MAGIC;
    let r = ((x - q * PIO2_1) - q * PIO2_2) - q * PIO2_3;
    let z = r * r;
    let sr = r + z * r * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    let cr =
        w + (((1.0 - w) - hz) + z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6))))));
    let swap = n & 1 == 1;
    let (s, c) = if swap { (cr, sr) } else { (sr, cr) };
    // sin is negated in quadrants 2, 3, cos in 1, 2.
    let s = f64::from_bits(s.to_bits() ^ ((n & 2) << 62));
    let c = f64::from_bits(c.to_bits() ^ ((n.wrapping_add(1) & 2) << 62));
    (s, c)
}

/// s[k], c[k] = sin, cos of x[k] for every k (libm's for the whole slice when
/// one |x| exceeds [`SINCOS_LIMIT`]).
#[inline(always)]
pub(crate) fn sin_cos_all(x: &[f64], s: &mut [f64], c: &mut [f64]) {
    let n = x.len().min(s.len()).min(c.len());
    let (x, s, c) = (&x[..n], &mut s[..n], &mut c[..n]);
    let mut big = false;
    for k in 0..n {
        (s[k], c[k]) = sin_cos(x[k]);
        big |= x[k].abs() > SINCOS_LIMIT;
    }
    if big {
        for k in 0..n {
            (s[k], c[k]) = x[k].sin_cos();
        }
    }
}

/// atan2(y, x) in [−π, π] for finite input, libm's quadrants (atan2(±0, x) is
/// ±0 or ±π). The ratio of the smaller to the larger of |x|, |y| is reduced to
/// [−0.2, 0.66] by atan(t) = π/4 + atan((t − 1)/(t + 1)) in the same single
/// division, then Cephes' rational approximation (atan.c, 2.6e-18 relative).
#[inline(always)]
pub(crate) fn atan2(y: f64, x: f64) -> f64 {
    const P0: f64 = -8.750_608_600_031_904e-1;
    const P1: f64 = -1.615_753_718_733_365e1;
    const P2: f64 = -7.500_855_792_314_705e1;
    const P3: f64 = -1.228_866_684_490_136_2e2;
    const P4: f64 = -6.485_021_904_942_025e1;
    const Q0: f64 = 2.485_846_490_142_306_3e1;
    const Q1: f64 = 1.650_270_098_316_988_6e2;
    const Q2: f64 = 4.328_810_604_912_903e2;
    const Q3: f64 = 4.853_903_996_359_137e2;
    const Q4: f64 = 1.945_506_571_482_614e2;
    /// π/2 − its double.
    const MOREBITS: f64 = 6.123_233_995_736_766e-17;
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay > ax;
    let (lo, hi) = if swap { (ax, ay) } else { (ay, ax) };
    let mid = lo > 0.66 * hi;
    let num = if mid { lo - hi } else { lo };
    // hi = 0 only if both are zero; then num = 0 and the angle is 0.
    let den = if mid {
        lo + hi
    } else if hi > 0.0 {
        hi
    } else {
        1.0
    };
    let t = num / den;
    let z = t * t;
    let p = (((P0 * z + P1) * z + P2) * z + P3) * z + P4;
    let q = ((((z + Q0) * z + Q1) * z + Q2) * z + Q3) * z + Q4;
    let a = t + t * (z * p / q);
    let a = if mid {
        FRAC_PI_4 + (a + 0.5 * MOREBITS)
    } else {
        a
    };
    let a = if swap { FRAC_PI_2 - a + MOREBITS } else { a };
    let a = if x.is_sign_negative() { PI - a } else { a };
    a.copysign(y)
}

/// [`crate::frame::unwrap_near`] without a branch: `angle` plus the multiple of
/// 2π that brings it within π of `reference`.
#[inline(always)]
pub(crate) fn unwrap_near(angle: f64, reference: f64) -> f64 {
    use std::f64::consts::TAU;
    let d = reference - angle;
    if d.abs() <= PI {
        angle
    } else {
        angle + TAU * round(d * (1.0 / TAU))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rng(seed: u64) -> impl FnMut() -> f64 {
        let mut s = seed;
        move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        }
    }

    /// Within 2ε relative (about 1 ulp) of libm over |x| ≤ 1e5, exact at 0, and the slice form falls
    /// back to libm beyond the limit.
    #[test]
    fn sin_cos_matches_libm() {
        let mut next = rng(0x9e37_79b9_7f4a_7c15);
        let mut worst: f64 = 0.0;
        for i in 0..400_000i32 {
            let scale = 10f64.powi(i % 11 - 5);
            let x = next() * scale;
            let (s, c) = sin_cos(x);
            let (ls, lc) = x.sin_cos();
            // error relative to each value (both are within ~1 ulp)
            for (a, b) in [(s, ls), (c, lc)] {
                let ulp = f64::EPSILON * b.abs().max(f64::MIN_POSITIVE);
                worst = worst.max((a - b).abs() / ulp);
            }
        }
        assert!(worst <= 2.0, "sin/cos off by {worst} ε");
        // Multiples of π/2 (the reduction's cancellation) to absolute round-off.
        for k in -2000..2000 {
            let x = k as f64 * FRAC_PI_2;
            let (s, c) = sin_cos(x);
            let (ls, lc) = x.sin_cos();
            assert!(
                (s - ls).abs() < 1e-16 * (1.0 + x.abs())
                    && (c - lc).abs() < 1e-16 * (1.0 + x.abs())
            );
        }
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        let x = [0.3, 2e5, -7.0];
        let (mut s, mut c) = ([0.0; 3], [0.0; 3]);
        sin_cos_all(&x, &mut s, &mut c);
        for k in 0..3 {
            assert_eq!((s[k], c[k]), x[k].sin_cos());
        }
    }

    #[test]
    fn atan2_matches_libm() {
        crate::frame::assert_atan2_matches_libm(atan2, 400_000);
    }

    #[test]
    fn unwrap_and_round_agree_with_the_branching_forms() {
        let mut next = rng(7);
        for _ in 0..100_000 {
            let (a, r) = (next() * 4.0, next() * 300.0);
            assert_eq!(unwrap_near(a, r), crate::frame::unwrap_near(a, r));
            let x = next() * 1e6;
            assert_eq!(round(x), x.round());
        }
    }
}
