//! Parallel transport, time-parallel reference frames and the reference twist.
//!
//! Conventions (physics.md §2):
//! - Edge j runs from vertex j to vertex j+1; its tangent `t` points from
//!   vertex 0 towards vertex n.
//! - Each edge has a fixed *source* (t̂, d̂₁) for one solve. The reference
//!   director is d₁(x) = P(t̂ → t) d̂₁ and d₂ = t × d₁, so (t, d₁, d₂) is
//!   right-handed.
//! - θ is the material angle, right-handed about t:
//!   m₁ = cos θ d₁ + sin θ d₂ is the panel's **width direction**,
//!   m₂ = −sin θ d₁ + cos θ d₂ is the **panel normal** (out of plane).
//! - Reference twist at interior vertex i: the signed angle, right-handed
//!   about tⁱ, from P(tⁱ⁻¹ → tⁱ) d₁ⁱ⁻¹ to d₁ⁱ, unwrapped to lie within π of
//!   a stored reference value.
//!
//! Derivatives. Under a variation δe of an edge, the frame (t, d₁, d₂)
//! rotates rigidly: δd₁ = −(d₁·δe/|e|) t + ψ d₂, δd₂ = −(d₂·δe/|e|) t − ψ d₁,
//! where the rate about the tangent is ψ = g·δe with
//! g = −(t̂ × t) / ((1 + t̂·t) |e|). That ψ is the finite-transport term: it
//! vanishes at the source (t = t̂) and nowhere else. The material frame has
//! rate ψ + δθ about t.

use nalgebra::Vector3;

pub(crate) type V3 = Vector3<f64>;

/// Below this value of 1 + t̂·t a tangent counts as reversed against its source.
pub const REVERSED_TOLERANCE: f64 = 1e-8;
/// Below this value of 1 + tⁱ⁻¹·tⁱ two consecutive edges count as folded back.
pub const FOLD_TOLERANCE: f64 = 1e-12;
/// An edge shorter than this fraction of its rest length counts as zero-length.
pub const ZERO_LENGTH_FRACTION: f64 = 1e-12;

/// Parallel transport P(a → b) v between unit vectors a and b (a·b ≠ −1):
/// the rotation about a × b taking a to b, applied to v.
#[inline]
pub fn parallel_transport(a: &V3, b: &V3, v: &V3) -> V3 {
    let k = a.cross(b);
    let c = a.dot(b);
    transport_with(&k, c, v)
}

/// P(a → b) v given k = a × b and c = a·b.
#[inline]
pub(crate) fn transport_with(k: &V3, c: f64, v: &V3) -> V3 {
    v * c + k.cross(v) + k * (k.dot(v) / (1.0 + c))
}

/// Signed angle from `u` to `v`, right-handed about the unit `axis`
/// (both perpendicular to it), in [−π, π].
#[inline(always)]
pub fn signed_angle(u: &V3, v: &V3, axis: &V3) -> f64 {
    atan2(axis.dot(&u.cross(v)), u.dot(v))
}

/// atan(k/16), k = 0..=16 (correctly rounded).
const ATAN_SIXTEENTHS: [f64; 17] = [
    0.0,
    0.06241880999595735,
    0.12435499454676144,
    0.18534794999569476,
    0.24497866312686414,
    0.3028848683749714,
    0.35877067027057225,
    0.4124104415973873,
    0.4636476090008061,
    0.5123894603107377,
    0.5585993153435624,
    0.6022873461349642,
    0.6435011087932844,
    0.6823165548747481,
    0.7188299996216245,
    0.7531512809621944,
    std::f64::consts::FRAC_PI_4,
];

/// atan(z) for z ∈ [0, 1]: atan(c) + atan((z − c)/(1 + zc)) with c = k/16
/// nearest to z, so |w| ≤ 1/32 and the odd Taylor series to w⁹ is exact to
/// ~3e-18. libm's atan2 was the largest single cost of the energy; this is
/// ~25 % of the whole pass faster and within a few ulps of it.
#[inline(always)]
fn atan_unit(z: f64) -> f64 {
    let k = ((z * 16.0 + 0.5) as usize).min(16); // z ≥ 0, so this rounds
    let c = k as f64 * 0.0625;
    let w = (z - c) / (1.0 + z * c);
    let w2 = w * w;
    let p = (1.0 / 9.0) * w2 - 1.0 / 7.0;
    let p = p * w2 + 1.0 / 5.0;
    let p = p * w2 - 1.0 / 3.0;
    ATAN_SIXTEENTHS[k] + (w + w * w2 * p)
}

/// atan2(y, x) in [−π, π] for finite input (libm-compatible quadrants).
#[inline(always)]
pub fn atan2(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let a = if ay <= ax {
        if ax == 0.0 {
            0.0
        } else {
            atan_unit(ay / ax)
        }
    } else {
        FRAC_PI_2 - atan_unit(ax / ay)
    };
    let a = if x.is_sign_negative() { PI - a } else { a };
    a.copysign(y)
}

/// Adds the multiple of 2π to `angle` that brings it within π of `reference`.
#[inline]
pub fn unwrap_near(angle: f64, reference: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if (reference - angle).abs() <= PI {
        angle // the common case; skips the (slow) round
    } else {
        angle + TAU * ((reference - angle) * (1.0 / TAU)).round()
    }
}

/// Projects `d` onto the plane ⟂ unit `t` and normalises; `None` if `d` is
/// (nearly) parallel to `t` or not finite.
pub(crate) fn orthonormal_director(d: &V3, t: &V3) -> Option<V3> {
    let n = d.norm();
    if !(n.is_finite() && n > 0.0) {
        return None;
    }
    let p = d - t * t.dot(d);
    let pn = p.norm();
    if pn <= 1e-8 * n {
        return None;
    }
    Some(p / pn)
}

/// Everything the energy needs about one edge at the current x.
#[derive(Clone, Copy, Debug)]
pub(crate) struct EdgeFrame {
    pub len: f64,
    pub inv_len: f64,
    pub t: V3,
    pub d1: V3,
    pub d2: V3,
    pub m1: V3,
    pub m2: V3,
    /// Finite-transport gradient: the frame's rate about t is ψ = g·δe.
    pub g: V3,
}

/// Why an edge frame could not be formed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum EdgeFault {
    ZeroLength(f64),
    /// Carries 1 + t̂·t.
    Reversed(f64),
}

impl EdgeFrame {
    /// Frame of edge vector `e` with source (`st`, `sd1`) and angle `theta`.
    #[inline(always)]
    pub fn new(e: &V3, rest_len: f64, st: &V3, sd1: &V3, theta: f64) -> Result<Self, EdgeFault> {
        let (f, opc) = Self::unchecked(e, st, sd1, theta.sin_cos());
        check_length(f.len, rest_len)?;
        check_source_angle(opc)?;
        Ok(f)
    }

    /// The frame's formulas without the checks, from (sin θ, cos θ), with
    /// 1 + t̂·t for [`check_source_angle`] (the lane-parallel energy pass,
    /// [`crate::energy::chunk`], checks a chunk's edges at once).
    #[inline(always)]
    pub(crate) fn unchecked(e: &V3, st: &V3, sd1: &V3, (s, co): (f64, f64)) -> (Self, f64) {
        let len = (e.x * e.x + e.y * e.y + e.z * e.z).sqrt();
        let inv_len = 1.0 / len;
        let t = e * inv_len;
        let c = st.dot(&t);
        let opc = 1.0 + c;
        let k = st.cross(&t);
        let inv_opc = 1.0 / opc;
        let d1 = sd1 * c + k.cross(sd1) + k * (k.dot(sd1) * inv_opc);
        let d2 = t.cross(&d1);
        let f = Self {
            len,
            t,
            d1,
            d2,
            m1: d1 * co + d2 * s,
            m2: d2 * co - d1 * s,
            inv_len,
            g: k * (-inv_opc * inv_len),
        };
        (f, opc)
    }
}

/// An edge of length `len` against its rest length: zero-length (or NaN)?
#[inline(always)]
pub(crate) fn check_length(len: f64, rest_len: f64) -> Result<(), EdgeFault> {
    if len.is_nan() || len <= ZERO_LENGTH_FRACTION * rest_len {
        return Err(EdgeFault::ZeroLength(len));
    }
    Ok(())
}

/// A tangent against its source, from 1 + t̂·t: reversed (or NaN)?
#[inline(always)]
pub(crate) fn check_source_angle(opc: f64) -> Result<(), EdgeFault> {
    if opc.is_nan() || opc < REVERSED_TOLERANCE {
        return Err(EdgeFault::Reversed(opc));
    }
    Ok(())
}

/// Angle (degrees) between a tangent and its source, given 1 + t̂·t.
pub(crate) fn reversed_angle_deg(one_plus_cos: f64) -> f64 {
    (one_plus_cos - 1.0).clamp(-1.0, 1.0).acos().to_degrees()
}

/// Raw reference twist in [−π, π] between consecutive edge frames (the
/// caller has checked 1 + t⁰·t¹ > 0).
#[inline(always)]
pub(crate) fn raw_reference_twist(f0: &EdgeFrame, f1: &EdgeFrame) -> f64 {
    reference_twist_with(&f0.t, &f0.d1, &f1.t, &f1.d1, atan2)
}

/// The same from the tangents and reference directors, with the given atan2
/// (the lane-parallel pass's is branch-free).
#[inline(always)]
pub(crate) fn reference_twist_with(
    t0: &V3,
    d10: &V3,
    t1: &V3,
    d11: &V3,
    atan2: impl Fn(f64, f64) -> f64,
) -> f64 {
    let k = t0.cross(t1);
    let opc = 1.0 + t0.dot(t1);
    // (1 + c)·P(t⁰ → t¹) d₁⁰: the angle is scale-free, so skip the division.
    let u = d10 * ((opc - 1.0) * opc) + k.cross(d10) * opc + k * k.dot(d10);
    atan2(t1.dot(&u.cross(d11)), u.dot(d11))
}

/// Checks an atan2 against libm's: `samples` points of a deterministic scan of all
/// quadrants and magnitudes (within 4 ulp relative), and the edge cases (signed zeros,
/// axes, diagonals, the octant boundary, tiny ratios) to 2 ulp with libm's sign.
#[cfg(test)]
pub(crate) fn assert_atan2_matches_libm(atan2: fn(f64, f64) -> f64, samples: i32) {
    let mut worst: f64 = 0.0;
    let mut s = 0x2545_f491_4f6c_dd1d_u64;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    for i in 0..samples {
        let scale = 10f64.powi(i % 13 - 6);
        let (y, x) = (next() * scale, next());
        let (a, b) = (atan2(y, x), y.atan2(x));
        worst = worst.max((a - b).abs() / b.abs().max(1e-300));
    }
    assert!(worst < 4.0 * f64::EPSILON, "relative error {worst:e}");
    for (y, x) in [
        (0.0, 1.0),
        (0.0, -1.0),
        (-0.0, -1.0),
        (-0.0, 1.0),
        (1.0, 0.0),
        (-1.0, 0.0),
        (0.0, 0.0),
        (1.0, 1.0),
        (-1.0, -1.0),
        (0.66, 1.0),
        (1.0, 0.66),
        (1e-300, 1.0),
        (1.0, 1e-300),
        (3.0, -4.0),
    ] {
        let (a, b): (f64, f64) = (atan2(y, x), y.atan2(x));
        assert!(
            (a - b).abs() <= 2.0 * f64::EPSILON * b.abs(),
            "atan2({y}, {x}) = {a}, libm {b}"
        );
        assert_eq!(
            a.is_sign_negative(),
            b.is_sign_negative(),
            "sign of atan2({y}, {x})"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_atan2_matches_libm() {
        assert_atan2_matches_libm(atan2, 200_000);
    }

    #[test]
    fn transport_maps_a_to_b_and_preserves_angles() {
        let a = V3::new(1.0, 2.0, -0.5).normalize();
        let b = V3::new(-0.3, 0.4, 1.0).normalize();
        assert!((parallel_transport(&a, &b, &a) - b).norm() < 1e-15);
        let v = V3::new(0.2, -1.0, 0.7);
        let w = V3::new(-1.0, 0.1, 0.3);
        let (pv, pw) = (
            parallel_transport(&a, &b, &v),
            parallel_transport(&a, &b, &w),
        );
        assert!((pv.dot(&pw) - v.dot(&w)).abs() < 1e-14);
        assert!((pv.cross(&pw) - parallel_transport(&a, &b, &v.cross(&w))).norm() < 1e-14);
        // a × b is the rotation axis: fixed.
        let k = a.cross(&b);
        assert!((parallel_transport(&a, &b, &k) - k).norm() < 1e-15);
    }

    #[test]
    fn unwrap_stays_within_pi_of_the_reference() {
        use std::f64::consts::{PI, TAU};
        for r in [-20.0, -3.0, 0.0, 2.9, 7.0, 100.0] {
            for a in [-3.1, -1.0, 0.0, 0.5, 3.1] {
                let u = unwrap_near(a, r);
                assert!((u - r).abs() <= PI + 1e-12, "{a} near {r} gave {u}");
                let k = (u - a) / TAU;
                assert!((k - k.round()).abs() < 1e-12);
            }
        }
    }
}
