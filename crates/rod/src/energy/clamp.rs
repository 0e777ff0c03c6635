//! A clamp at an end vertex, second order: the end vertex is held (by the
//! caller, e.g. variable bounds), the end edge and its angle are free, and
//! this term couples the end edge's material frame to a fixed clamp frame
//! (tangent d, material directors c₁, c₂ = d × c₁).
//!
//! Why this form. A discrete rod's interior vertex i carries the bending and
//! twisting of its Voronoi cell [sᵢ − h/2, sᵢ + h/2] (E = (1/l̄ᵢ)·ωᵀBω in the
//! vertex frame between its two edges' frames, + β m²/l̄ᵢ, with
//! l̄ᵢ = |ēⁱ⁻¹| + |ēⁱ|, twice the cell's length). The interior vertices cover [h/2, L − h/2]; the half cells
//! [0, h/2] and [L − h/2, L] are left. At a clamp the tangent at s = 0 is d,
//! and edge 0's tangent is the chord's, the tangent at s ≈ h/2: the turn from
//! d to t⁰ (and the twist from the clamp frame to edge 0's) happens over that
//! half cell. It is the vertex term with a ghost edge of zero length in place
//! of edge −1: l̄ = 0 + |ē⁰|, so E = (1/|ē⁰|) ωᵀBω (ω in the frame half-way
//! between the clamp's and the edge's, see [`crate::energy::bend`])
//! plus β m²/|ē⁰|, with κb = 2 d × t⁰/(1 + d·t⁰) and m the twist from the clamp
//! frame to edge 0's through the parallel transport from d to t⁰. (Fixing the
//! whole end edge instead puts the clamp's tangent at s = h/2: first order.)
//! At the last vertex the clamp follows the last edge (the clamp frame is the
//! "next edge").
//!
//! Energy, gradient and Hessian come from one evaluation of the stencil's
//! generic vertex energy over the end edge's four variables (e, θ), in f64,
//! first- or second-order dual numbers as the caller needs: the same formula
//! as the interior vertices, so the two cannot drift apart.

use crate::energy::stencil::{edge_dual, vertex_energy, EdgeDual, StencilConsts};
use crate::frame::{self, V3};
use crate::hyperdual::Real;
use crate::Stiffness;

/// Which end of a rod a clamp holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClampEnd {
    /// Vertex 0, edge 0.
    Start,
    /// Vertex n, edge n − 1.
    End,
}

/// A clamp frame at one end of one rod.
#[derive(Clone, Debug, PartialEq)]
pub struct Clamp {
    pub rod: usize,
    pub end: ClampEnd,
    /// Unit clamp tangent d (pointing along the rod, vertex 0 → n).
    pub tangent: V3,
    /// Unit reference director ⟂ d.
    pub director: V3,
    /// The clamp's material angle φ: c₁ = cos φ r + sin φ (d × r). Whole turns
    /// are kept (the edge's θ carries the same ones).
    pub angle: f64,
}

/// The clamp's frame as a constant "edge" of the stencil (length unused).
fn clamp_frame<T: Real>(c: &Clamp) -> EdgeDual<T> {
    let v = |a: &V3| [T::cst(a.x), T::cst(a.y), T::cst(a.z)];
    let d2 = c.tangent.cross(&c.director);
    let (s, co) = c.angle.sin_cos();
    let m1 = c.director * co + d2 * s;
    let m2 = d2 * co - c.director * s;
    (
        T::cst(0.0),
        [v(&c.tangent), v(&c.director), v(&m1), v(&m2)],
        T::cst(c.angle),
    )
}

/// The clamp's (bending, twisting) energy as `T` over the end edge's (e, θ):
/// `e` the end edge vector, `theta` its angle, (`st`, `sd1`) its source,
/// `rest_len` its rest length. Errors (as 1 + d·t) where the edge folds back on
/// the clamp.
pub(crate) fn energy<T: Real>(
    c: &Clamp,
    e: [f64; 3],
    theta: f64,
    st: &V3,
    sd1: &V3,
    rest_len: f64,
    stiffness: Stiffness,
) -> Result<(T, T), f64> {
    // The edge's unit tangent as material_frame computes it.
    let inv = 1.0 / (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
    let opc = 1.0 + c.tangent.dot(&V3::new(e[0] * inv, e[1] * inv, e[2] * inv));
    if opc.is_nan() || opc <= frame::FOLD_TOLERANCE {
        return Err(opc);
    }
    let edge = edge_dual::<T>(e, theta, st, sd1, 0);
    let clamp = clamp_frame::<T>(c);
    let consts = |s: Stiffness| StencilConsts {
        rest_len: [rest_len, rest_len],
        rest_curvature: &[0.0; 4],
        rest_twist: 0.0,
        // The ghost edge has zero length: l̄ = |ē|.
        inv_lbar: 1.0 / rest_len,
        twist_shift: 0.0,
        stretch_first: false,
        stiffness: Stiffness { stretch: 0.0, ..s },
    };
    let only = |b: f64, beta: f64| {
        let s = Stiffness {
            b11: stiffness.b11 * b,
            b22: stiffness.b22 * b,
            beta: stiffness.beta * beta,
            stretch: 0.0,
        };
        let k = consts(s);
        match c.end {
            ClampEnd::Start => vertex_energy(&clamp, &edge, &k),
            ClampEnd::End => vertex_energy(&edge, &clamp, &k),
        }
    };
    let bend = only(1.0, 0.0);
    let twist = if stiffness.beta != 0.0 {
        only(0.0, 1.0)
    } else {
        T::cst(0.0)
    };
    Ok((bend, twist))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hyperdual::{D1, D2};

    /// A straight clamp continuing a straight edge with the same material frame
    /// stores nothing; a turn of φ stores ≈ B φ²/|ē| (the half-cell curvature).
    #[test]
    fn normalisation_matches_the_half_voronoi_cell() {
        let s = Stiffness {
            b11: 3.0,
            b22: 3.0,
            beta: 2.0,
            stretch: 0.0,
        };
        let t = V3::new(1.0, 0.0, 0.0);
        let r = V3::new(0.0, 1.0, 0.0);
        let c = Clamp {
            rod: 0,
            end: ClampEnd::Start,
            tangent: t,
            director: r,
            angle: 0.0,
        };
        let (b, tw) = energy::<D2<4, 10>>(&c, [0.5, 0.0, 0.0], 0.0, &t, &r, 0.5, s).unwrap();
        assert!(b.v.abs() < 1e-15 && tw.v.abs() < 1e-15);
        // Turn the edge by φ about z (isotropic B): E = B (2 tan(φ/2))² / |ē|.
        let phi: f64 = 0.1;
        let e = [0.5 * phi.cos(), 0.5 * phi.sin(), 0.0];
        let (b, _) = energy::<D2<4, 10>>(&c, e, 0.0, &t, &r, 0.5, s).unwrap();
        let kb = 2.0 * (0.5 * phi).tan();
        assert!((b.v - 3.0 * kb * kb / 0.5).abs() < 1e-12);
        // Twist the edge by ψ about its (unchanged) tangent: E = β ψ²/|ē|.
        let (_, tw) = energy::<D2<4, 10>>(&c, [0.5, 0.0, 0.0], 0.3, &t, &r, 0.5, s).unwrap();
        assert!((tw.v - 2.0 * 0.09 / 0.5).abs() < 1e-12);
    }

    /// The energy in f64 and its gradient in first-order duals are the
    /// second-order evaluation's, bit for bit, at a turned and twisted edge.
    #[test]
    fn f64_and_first_order_evaluations_match_the_second_order_one() {
        let s = Stiffness {
            b11: 3.0,
            b22: 0.7,
            beta: 2.0,
            stretch: 0.0,
        };
        let t = V3::new(0.8, 0.0, 0.6);
        let r = V3::new(0.0, 1.0, 0.0);
        for end in [ClampEnd::Start, ClampEnd::End] {
            let c = Clamp {
                rod: 0,
                end,
                tangent: t,
                director: r,
                angle: 0.4,
            };
            let e = [0.31, -0.12, 0.27];
            let (b2, t2) = energy::<D2<4, 10>>(&c, e, 0.9, &t, &r, 0.45, s).unwrap();
            let (b1, t1) = energy::<D1<4>>(&c, e, 0.9, &t, &r, 0.45, s).unwrap();
            let (b0, t0) = energy::<f64>(&c, e, 0.9, &t, &r, 0.45, s).unwrap();
            assert!(b2.v > 1e-3 && t2.v > 1e-3); // a non-trivial configuration
            for (one, two) in [(b1, b2), (t1, t2)] {
                assert_eq!(one.v.to_bits(), two.v.to_bits());
                assert_eq!(one.g.map(f64::to_bits), two.g.map(f64::to_bits));
            }
            assert_eq!(
                (b0.to_bits(), t0.to_bits()),
                (b2.v.to_bits(), t2.v.to_bits())
            );
        }
    }
}
