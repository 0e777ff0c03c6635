//! Bending energy with one material frame per vertex:
//! E = (1/l̄ᵢ) (ωᵢ − ω̄ᵢ)ᵀ diag(b11, b22) (ωᵢ − ω̄ᵢ), ωᵢ = (κb·M₂, −κb·M₁),
//! where (M₁, M₂) is the vertex frame: edge i−1's material frame brought to a
//! common tangent by parallel transport and turned half-way, by mᵢ/2, towards
//! edge i's (mᵢ the twist at the vertex).
//!
//! Why not Bergou's per-edge curvatures ½ Σⱼ (ωᵢʲ − ω̄)ᵀB(ωᵢʲ − ω̄): each edge's
//! frame is turned ±mᵢ/2 from the vertex's, so with B11/B22 = 256 the strong
//! axis picks up ~(mᵢ/2)²(κb·m₂)² B11 per vertex, an error that is second
//! order only asymptotically on twisted strips (docs/rod-accuracy.md).
//!
//! Transport about κb's axis leaves κb·v unchanged, so in edge i−1's terms
//! ωᵢ = R(mᵢ/2) ω⁰ with ω⁰ = (a, b) = (κb·m₂ⁱ⁻¹, −κb·m₁ⁱ⁻¹) and
//! R(φ) = [[cos φ, sin φ], [−sin φ, cos φ]]. The curvature is turned first and
//! then squared: the expansion ωᵀBω = S|ω⁰|² + D(cos m (a² − b²) + sin m·2ab)
//! (S, D the mean and half-difference of b11, b22) needs no half angle but
//! cancels ~b11/b22 = 256-fold where a strip bends about its weak axis.

use crate::frame::{EdgeFrame, V3};
use crate::hyperdual::Real;

/// Energy of one interior vertex and its partial derivatives.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BendVertex {
    pub energy: f64,
    /// dE/dκb with the frames held fixed.
    pub gkb: V3,
    /// dE/d(rotation of edge i−1's material frame about its tangent), m held fixed.
    pub c0: f64,
    /// dE/dm (the twist at the vertex), to be chained like the twist energy.
    pub dm: f64,
}

/// (cos m, sin m) of the twist at a vertex from the two material frames:
/// u = P(t⁰ → t¹) m₁⁰ (transport commutes with turning about the tangent),
/// cos m = u·m₁¹, sin m = −u·m₂¹, by Lagrange's identity (mⱼ ⟂ tⱼ) with
/// c = t⁰·t¹ and b = (m₁⁰·t¹, m₂⁰·t¹, m₁¹·t⁰, m₂¹·t⁰).
#[inline(always)]
pub(crate) fn turn<T: Real>(c: T, inv_opc: T, b: &[T; 4], m11: T, m12: T) -> (T, T) {
    let cm = c * m11 - b[0] * b[2] - b[1] * b[3] * inv_opc;
    let sm = -(c * m12 - b[0] * b[3] + b[1] * b[2] * inv_opc);
    (cm, sm)
}

/// The rest curvature of the vertex frame: the mean of the two halves of the
/// [`curvatures`] layout (they agree for a rest state taken from a shape).
#[inline(always)]
pub(crate) fn rest_of(rest: &[f64; 4]) -> [f64; 2] {
    [0.5 * (rest[0] + rest[2]), 0.5 * (rest[1] + rest[3])]
}

/// The vertex's material curvature R(m/2) ω⁰ from ω⁰ and (cos, sin) of m/2.
#[inline(always)]
fn rotate_half<T: Real>(w0: [T; 2], half: (T, T)) -> [T; 2] {
    let (c, s) = half;
    [c * w0[0] + s * w0[1], c * w0[1] - s * w0[0]]
}

/// Material curvatures in the layout of the rest curvature,
/// [ω(1), ω(2), ω(1), ω(2)] (one vertex frame, so both halves agree);
/// `m` the (unwrapped) twist at the vertex.
#[inline]
pub(crate) fn curvatures(kb: &V3, f0: &EdgeFrame, m: f64) -> [f64; 4] {
    let (s, c) = (0.5 * m).sin_cos();
    let w = rotate_half([kb.dot(&f0.m2), -kb.dot(&f0.m1)], (c, s));
    [w[0], w[1], w[0], w[1]]
}

/// The vertex energy for any [`Real`] (second derivatives of the stencil) from
/// edge i−1's material curvature `w0` = (κb·m₂ⁱ⁻¹, −κb·m₁ⁱ⁻¹) and the twist m
/// (unwrapped: a whole extra turn at one vertex flips the vertex frame, which
/// matters with a rest curvature).
#[inline(always)]
pub(crate) fn energy_generic<T: Real>(
    w0: [T; 2],
    m: T,
    rest: &[f64; 4],
    inv_lbar: f64,
    b11: f64,
    b22: f64,
) -> T {
    let (s, c) = m.scale(0.5).sin_cos();
    let w = rotate_half(w0, (c, s));
    let r = rest_of(rest);
    let d = [w[0] - T::cst(r[0]), w[1] - T::cst(r[1])];
    ((d[0] * d[0]).scale(b11) + (d[1] * d[1]).scale(b22)).scale(inv_lbar)
}

/// The vertex energy with its gradient and Hessian in the strains
/// (ω⁰₁, ω⁰₂, m), for the stencil's chain rule ([`super::stencil_chain`]).
/// With ω = R(m/2) ω⁰, A = dE/dω and D = d²E/dω²: ∂ω/∂ω⁰ = R,
/// ∂ω/∂m = ½ (ω₂, −ω₁), ∂²ω/∂m² = −¼ ω, ∂R/∂m = ½ [[−s, c], [−c, −s]].
#[inline(always)]
pub(crate) fn strain_derivatives(
    w0: [f64; 2],
    m: f64,
    rest: &[f64; 4],
    inv_lbar: f64,
    b11: f64,
    b22: f64,
) -> (f64, [f64; 3], [[f64; 3]; 3]) {
    let (s, c) = (0.5 * m).sin_cos();
    let w = rotate_half(w0, (c, s));
    let r = rest_of(rest);
    let d = [w[0] - r[0], w[1] - r[1]];
    let dd = [2.0 * b11 * inv_lbar, 2.0 * b22 * inv_lbar];
    let a = [dd[0] * d[0], dd[1] * d[1]];
    let energy = 0.5 * (a[0] * d[0] + a[1] * d[1]);
    let grad = [
        c * a[0] - s * a[1],
        s * a[0] + c * a[1],
        0.5 * (a[0] * w[1] - a[1] * w[0]),
    ];
    // Rᵀ D ∂ω/∂m + (∂R/∂m)ᵀ A.
    let v = [0.5 * dd[0] * w[1], -0.5 * dd[1] * w[0]];
    let h02 = c * v[0] - s * v[1] + 0.5 * (-s * a[0] - c * a[1]);
    let h12 = s * v[0] + c * v[1] + 0.5 * (c * a[0] - s * a[1]);
    let h00 = dd[0] * c * c + dd[1] * s * s;
    let h11 = dd[0] * s * s + dd[1] * c * c;
    let h01 = (dd[0] - dd[1]) * c * s;
    let h22 =
        0.25 * (dd[0] * w[1] * w[1] + dd[1] * w[0] * w[0]) - 0.25 * (a[0] * w[0] + a[1] * w[1]);
    (
        energy,
        grad,
        [[h00, h01, h02], [h01, h11, h12], [h02, h12, h22]],
    )
}

/// Energy and partials of one vertex from κb and edge i−1's material
/// directors (`m1`, `m2`): `half` = (sin, cos) of m/2 (m the twist), `rest` the
/// vertex frame's rest curvature ([`rest_of`]), `inv_lbar` = 1/l̄ᵢ, (b11, b22)
/// the bending stiffnesses.
#[inline(always)]
pub(crate) fn vertex(
    kb: &V3,
    m1: &V3,
    m2: &V3,
    half: (f64, f64),
    r: [f64; 2],
    inv_lbar: f64,
    (b11, b22): (f64, f64),
) -> BendVertex {
    let w0 = [kb.dot(m2), -kb.dot(m1)];
    let (s, c) = half;
    let w = rotate_half(w0, (c, s));
    let d = [w[0] - r[0], w[1] - r[1]];
    // dE/dω, then through R(m/2) to ω⁰ (Rᵀ) and to m (∂ω/∂m = ½ (ω₂, −ω₁)).
    let a = [2.0 * b11 * d[0] * inv_lbar, 2.0 * b22 * d[1] * inv_lbar];
    let g = [c * a[0] - s * a[1], s * a[0] + c * a[1]];
    BendVertex {
        energy: inv_lbar * (b11 * d[0] * d[0] + b22 * d[1] * d[1]),
        gkb: m2 * g[0] - m1 * g[1],
        // Rotating a material frame by δφ about t maps ω⁰ ↦ ω⁰ + δφ (ω⁰₂, −ω⁰₁).
        c0: g[0] * w0[1] - g[1] * w0[0],
        dm: 0.5 * (a[0] * w[1] - a[1] * w[0]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(t: V3, d1: V3, theta: f64) -> EdgeFrame {
        let d2 = t.cross(&d1);
        let (s, c) = theta.sin_cos();
        EdgeFrame {
            len: 1.0,
            inv_len: 1.0,
            t,
            d1,
            d2,
            m1: d1 * c + d2 * s,
            m2: d2 * c - d1 * s,
            g: V3::zeros(),
        }
    }

    /// The energy is (ω − ω̄)ᵀB(ω − ω̄) with ω turned by m/2; its partials match central differences in κb, in the rotation of
    /// edge i−1's frame and in m; and the per-edge frame (no half turn) and a
    /// half turn the wrong way give other energies, so the checks can fail.
    #[test]
    fn vertex_frame_energy_and_partials() {
        let t = V3::new(0.3, -0.5, 0.8).normalize();
        let d1 = V3::new(1.0, 0.2, 0.0);
        let d1 = (d1 - t * t.dot(&d1)).normalize();
        let kb = t.cross(&V3::new(0.1, 0.9, -0.4)) * 0.7;
        let (b11, b22, il) = (256.0, 1.0, 0.8);
        for rest in [[0.0; 4], [0.2, -0.1, 0.3, 0.05]] {
            let e = |kb: &V3, phi: f64, m: f64| {
                let f0 = frame(t, d1, 0.4 + phi);
                vertex(
                    kb,
                    &f0.m1,
                    &f0.m2,
                    (0.5 * m).sin_cos(),
                    rest_of(&rest),
                    il,
                    (b11, b22),
                )
                .energy
            };
            let m: f64 = 0.9;
            let f0 = frame(t, d1, 0.4);
            let v = vertex(
                &kb,
                &f0.m1,
                &f0.m2,
                (0.5 * m).sin_cos(),
                rest_of(&rest),
                il,
                (b11, b22),
            );
            // the definition, directly
            let w = curvatures(&kb, &f0, m);
            let r = rest_of(&rest);
            let direct = il * (b11 * (w[0] - r[0]).powi(2) + b22 * (w[1] - r[1]).powi(2));
            assert!((v.energy - direct).abs() < 1e-12 * direct);
            let h = 1e-6;
            let mut gkb = V3::zeros();
            for k in 0..3 {
                let mut dk = V3::zeros();
                dk[k] = h;
                gkb[k] = (e(&(kb + dk), 0.0, m) - e(&(kb - dk), 0.0, m)) / (2.0 * h);
            }
            let c0 = (e(&kb, h, m) - e(&kb, -h, m)) / (2.0 * h);
            let dm = (e(&kb, 0.0, m + h) - e(&kb, 0.0, m - h)) / (2.0 * h);
            let scale = v.energy;
            assert!((gkb - v.gkb).norm() < 1e-7 * scale, "{gkb} {}", v.gkb);
            assert!((c0 - v.c0).abs() < 1e-7 * scale);
            assert!((dm - v.dm).abs() < 1e-7 * scale);
            assert!(v.dm.abs() > 1e-3 * scale, "the turn matters here");
            // per-edge frame of edge i−1 (no turn), and the turn reversed
            let none = il * {
                let w0 = [kb.dot(&f0.m2) - r[0], -kb.dot(&f0.m1) - r[1]];
                b11 * w0[0] * w0[0] + b22 * w0[1] * w0[1]
            };
            let reversed = e(&kb, 0.0, -m);
            assert!((none - v.energy).abs() > 1e-2 * scale);
            assert!((reversed - v.energy).abs() > 1e-2 * scale);
        }
    }
}
