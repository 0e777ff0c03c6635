//! The exact Hessian of one interior vertex's energy by the chain rule
//! through seven scalar products of its two edges' frames, with no dual
//! numbers over the stencil's 8 variables.
//!
//! The bending and twist of a vertex depend on the frames (t, m₁, m₂) of
//! edges i−1 and i only through q = (t⁰·t¹, m₁⁰·t¹, m₂⁰·t¹, t⁰·m₁¹, t⁰·m₂¹,
//! m₁⁰·m₁¹, m₁⁰·m₂¹) (see [`super::stencil::strains_d2`]): ω⁰ = 2(q₁, q₂)/(1 + q₀)
//! and m = atan2(S, C) with (C, S) from [`bend::turn`]. So, with γ and Γ the
//! energy's gradient and Hessian in q (closed forms over 7 scalars below) and
//! G the 7×8 Jacobian of q,
//!
//!   H = Gᵀ Γ G + Σₖ γₖ ∇²qₖ,
//!
//! and Σₖ γₖ ∇²qₖ needs only each edge's own 4-variable frame derivatives
//! (computed once per edge, shared by the two vertices that use it): the
//! edge-i−1 block is Σ (Σₖ γₖ bₖ)·∇²aₖ for qₖ = aₖ·bₖ, likewise for edge i,
//! and the mixed block Σₖ γₖ ∇bₖᵀ∇aₖ. This is a few times fewer operations
//! than 8-variable second-order duals of the energy (docs/rod-speed.md);
//! those remain the test oracle ([`super::stencil::vertex_energy_d2`]).

use crate::energy::stencil::StencilConsts;
use crate::energy::{bend, stretch, twist};
use crate::frame;
use crate::hyperdual::{EdgeJet, D2, R3};

/// Number of frame products.
const Q: usize = 7;

/// Energy, gradient and packed lower Hessian over the stencil's 8 local
/// variables (e⁰, θ⁰, e¹, θ¹). The kernel reads the Hessian (its energy and
/// gradient come from the f64 pass); the tests read all three.
#[derive(Clone, Copy, Debug)]
#[cfg_attr(not(test), allow(dead_code))]
pub(crate) struct VertexDerivatives {
    pub energy: f64,
    pub grad: [f64; 8],
    pub hess: [f64; 36],
}

/// Packed index of (i, j), i ≥ j.
#[inline(always)]
const fn pk(i: usize, j: usize) -> usize {
    i * (i + 1) / 2 + j
}

/// Γ += w (eₖ eₗᵀ + eₗ eₖᵀ) for k ≠ l, or w eₖ eₖᵀ for k = l.
#[inline(always)]
fn sym(m: &mut [[f64; Q]; Q], k: usize, l: usize, w: f64) {
    m[k][l] += w;
    if k != l {
        m[l][k] += w;
    }
}

/// The energy of one vertex (bending, twisting, and the stencil's stretching
/// as in [`super::stencil::finish`]) with its exact gradient and Hessian over
/// the 8 local variables. `unwrap` takes the twist's angle atan2(S, C) in
/// [−π, π] to the twist m (its 2π multiple from the reference twist's
/// unwrapping).
#[inline(always)]
pub(crate) fn vertex_derivatives(
    f0: &EdgeJet,
    f1: &EdgeJet,
    unwrap: impl Fn(f64) -> f64,
    c: &StencilConsts,
) -> VertexDerivatives {
    assemble::<KEEP_ALL>(f0, f1, unwrap, c)
}

/// Which term [`assemble`] leaves out: none in the kernel; the others show
/// that the comparison with the dual oracle sees a dropped term.
const KEEP_ALL: u8 = 0;
#[cfg(test)]
const DROP_PRODUCT_CURVATURE: u8 = 1;
#[cfg(test)]
const DROP_MIXED_BLOCK: u8 = 2;
#[cfg(test)]
const DROP_HALF_TURN_COUPLING: u8 = 3;

#[inline(always)]
#[allow(clippy::needless_range_loop)] // index loops read like the formulas
fn assemble<const DROP: u8>(
    f0: &EdgeJet,
    f1: &EdgeJet,
    unwrap: impl Fn(f64) -> f64,
    c: &StencilConsts,
) -> VertexDerivatives {
    let EdgeJet {
        len: len0,
        t: t0,
        m1: m10,
        m2: m20,
    } = f0;
    let EdgeJet {
        len: len1,
        t: t1,
        m1: m11,
        m2: m21,
    } = f1;
    // qₖ = aₖ·bₖ, aₖ of edge i−1, bₖ of edge i.
    let pairs: [(&R3<D2<4, 10>>, &R3<D2<4, 10>>); Q] = [
        (t0, t1),
        (m10, t1),
        (m20, t1),
        (t0, m11),
        (t0, m21),
        (m10, m11),
        (m10, m21),
    ];
    let mut q = [0.0; Q];
    let mut g = [[0.0; 8]; Q];
    for (k, (a, b)) in pairs.iter().enumerate() {
        for d in 0..3 {
            q[k] += a[d].v * b[d].v;
            for i in 0..4 {
                g[k][i] += b[d].v * a[d].g[i];
                g[k][4 + i] += a[d].v * b[d].g[i];
            }
        }
    }
    let (mut energy, gam, big) = energy_in_products::<DROP>(&q, unwrap, c);

    let mut grad = [0.0; 8];
    for k in 0..Q {
        for i in 0..8 {
            grad[i] += gam[k] * g[k][i];
        }
    }
    // Gᵀ Γ G = Σₖ Gₖ Yₖᵀ with Yₖ = Σₗ Γₖₗ Gₗ.
    let mut y = [[0.0; 8]; Q];
    for k in 0..Q {
        for l in 0..Q {
            let w = big[k][l];
            for i in 0..8 {
                y[k][i] += w * g[l][i];
            }
        }
    }
    let mut h = [0.0; 36];
    for k in 0..Q {
        let mut n = 0;
        for i in 0..8 {
            for j in 0..=i {
                h[n] += g[k][i] * y[k][j];
                n += 1;
            }
        }
    }
    // Σₖ γₖ ∇²qₖ. Edge i−1's block: each of its vectors weighted by the
    // edge-i vectors it meets in q; edge i's likewise.
    let val = |v: &R3<D2<4, 10>>| [v[0].v, v[1].v, v[2].v];
    let (vt0, vm10, vm20) = (val(t0), val(m10), val(m20));
    let (vt1, vm11, vm21) = (val(t1), val(m11), val(m21));
    let comb = |w: [(f64, &[f64; 3]); 3]| -> [f64; 3] {
        std::array::from_fn(|d| w[0].0 * w[0].1[d] + w[1].0 * w[1].1[d] + w[2].0 * w[2].1[d])
    };
    let z = [0.0; 3];
    let gam1 = if DROP == 1 { [0.0; Q] } else { gam };
    let gam = gam1;
    let w_t0 = comb([(gam[0], &vt1), (gam[3], &vm11), (gam[4], &vm21)]);
    let w_m10 = comb([(gam[1], &vt1), (gam[5], &vm11), (gam[6], &vm21)]);
    let w_m20 = comb([(gam[2], &vt1), (0.0, &z), (0.0, &z)]);
    let w_t1 = comb([(gam[0], &vt0), (gam[1], &vm10), (gam[2], &vm20)]);
    let w_m11 = comb([(gam[3], &vt0), (gam[5], &vm10), (0.0, &z)]);
    let w_m21 = comb([(gam[4], &vt0), (gam[6], &vm10), (0.0, &z)]);
    for d in 0..3 {
        for n in 0..10 {
            h[n] += w_t0[d] * t0[d].h[n] + w_m10[d] * m10[d].h[n] + w_m20[d] * m20[d].h[n];
        }
        let mut n = 0;
        for i in 0..4 {
            for j in 0..=i {
                h[pk(4 + i, 4 + j)] +=
                    w_t1[d] * t1[d].h[n] + w_m11[d] * m11[d].h[n] + w_m21[d] * m21[d].h[n];
                n += 1;
            }
        }
    }
    // The mixed block: Σₖ γₖ Σ_d ∇bₖ[d] ∇aₖ[d]ᵀ, grouped by the edge-(i−1) vector.
    for d in 0..if DROP == 2 { 0 } else { 3 } {
        let u: [[f64; 4]; 3] = std::array::from_fn(|v| {
            std::array::from_fn(|i| match v {
                0 => gam[0] * t1[d].g[i] + gam[3] * m11[d].g[i] + gam[4] * m21[d].g[i],
                1 => gam[1] * t1[d].g[i] + gam[5] * m11[d].g[i] + gam[6] * m21[d].g[i],
                _ => gam[2] * t1[d].g[i],
            })
        });
        let a = [&t0[d].g, &m10[d].g, &m20[d].g];
        for i in 0..4 {
            for j in 0..4 {
                h[pk(4 + i, j)] += u[0][i] * a[0][j] + u[1][i] * a[1][j] + u[2][i] * a[2][j];
            }
        }
    }
    // Stretching: a function of each edge's own length.
    let ea = c.stiffness.stretch;
    if ea > 0.0 {
        let mut edge = |len: &D2<4, 10>, k: usize, off: usize| {
            let (e, de) = stretch::edge(len.v, c.rest_len[k], ea);
            let dde = stretch::edge_second(c.rest_len[k], ea);
            energy += e;
            let mut n = 0;
            for i in 0..4 {
                grad[off + i] += de * len.g[i];
                for j in 0..=i {
                    h[pk(off + i, off + j)] += de * len.h[n] + dde * len.g[i] * len.g[j];
                    n += 1;
                }
            }
        };
        edge(len1, 1, 4);
        if c.stretch_first {
            edge(len0, 0, 0);
        }
    }
    VertexDerivatives {
        energy,
        grad,
        hess: h,
    }
}

/// Bending and twisting as a function of the seven products q, with its
/// gradient γ and Hessian Γ: the strains (ω⁰₁, ω⁰₂) = 2(q₁, q₂)/(1 + q₀) and
/// m = atan2(S, C) (+ its 2π multiple) have closed-form derivatives in q,
/// chained with the energy's in the strains ([`bend::strain_derivatives`],
/// [`twist::strain_derivatives`]).
#[inline(always)]
fn energy_in_products<const DROP: u8>(
    q: &[f64; Q],
    unwrap: impl Fn(f64) -> f64,
    c: &StencilConsts,
) -> (f64, [f64; Q], [[f64; Q]; Q]) {
    let [cs, b0, b1, b2, b3, p, r] = *q;
    let i1 = 1.0 / (1.0 + cs);
    let (i2, i3) = (i1 * i1, i1 * i1 * i1);
    let w0 = [2.0 * b0 * i1, 2.0 * b1 * i1];
    let (cm, sm) = bend::turn(cs, i1, &[b0, b1, b2, b3], p, r);
    let m = unwrap(frame::atan2(sm, cm));
    let st = c.stiffness;
    let (mut e, mut es, mut ess) =
        bend::strain_derivatives(w0, m, c.rest_curvature, c.inv_lbar, st.b11, st.b22);
    if st.beta != 0.0 {
        let (et, d, dd) = twist::strain_derivatives(m, c.rest_twist, c.inv_lbar, st.beta);
        e += et;
        es[2] += d;
        ess[2][2] += dd;
    }
    // Gradients in q of ω⁰₁, ω⁰₂, C and S.
    let mut da = [0.0; Q];
    da[0] = -2.0 * b0 * i2;
    da[1] = 2.0 * i1;
    let mut db = [0.0; Q];
    db[0] = -2.0 * b1 * i2;
    db[2] = 2.0 * i1;
    let dc = [p + b1 * b3 * i2, -b2, -b3 * i1, -b0, -b1 * i1, cs, 0.0];
    let ds = [-r + b1 * b2 * i2, b3, -b2 * i1, -b1 * i1, b0, 0.0, -cs];
    // atan2(S, C): first and second partials.
    let rho2 = cm * cm + sm * sm;
    let rho4 = rho2 * rho2;
    let (m_s, m_c) = (cm / rho2, -sm / rho2);
    // (Their part cancels in x where C² + S² ≡ 1, to round-off: kept, as it is cheap.)
    let (m_ss, m_cc, m_sc) = (
        -2.0 * cm * sm / rho4,
        2.0 * cm * sm / rho4,
        (sm * sm - cm * cm) / rho4,
    );
    let em = es[2];
    let (ks, kc) = (em * m_s, em * m_c);
    let gam: [f64; Q] =
        std::array::from_fn(|k| es[0] * da[k] + es[1] * db[k] + ks * ds[k] + kc * dc[k]);
    // Γ: the strains' own second derivatives in q, weighted by the energy's
    // first derivatives in them ...
    let mut big = [[0.0; Q]; Q];
    big[0][0] = 4.0 * i3 * (es[0] * b0 + es[1] * b1) - 2.0 * i3 * b1 * (ks * b2 + kc * b3);
    sym(&mut big, 0, 1, -2.0 * i2 * es[0]);
    sym(&mut big, 0, 2, -2.0 * i2 * es[1] + i2 * (ks * b2 + kc * b3));
    sym(&mut big, 0, 3, i2 * b1 * ks);
    sym(&mut big, 0, 4, i2 * b1 * kc);
    sym(&mut big, 0, 5, kc);
    sym(&mut big, 0, 6, -ks);
    sym(&mut big, 1, 3, -kc);
    sym(&mut big, 1, 4, ks);
    sym(&mut big, 2, 3, -i1 * ks);
    sym(&mut big, 2, 4, -i1 * kc);
    // ... plus Vᵀ K V over V = (∇ω⁰₁, ∇ω⁰₂, ∇S, ∇C), K the energy's second
    // derivatives in (ω⁰₁, ω⁰₂, m) with ∇m = m_S ∇S + m_C ∇C, and m's own
    // second derivatives in (S, C).
    if DROP == 3 {
        // the coupling of curvature and twist through the vertex frame's half turn
        (ess[0][2], ess[1][2], ess[2][0], ess[2][1]) = (0.0, 0.0, 0.0, 0.0);
    }
    let e2m = ess[2][2];
    let kmat = [
        [ess[0][0], ess[0][1], ess[0][2] * m_s, ess[0][2] * m_c],
        [ess[0][1], ess[1][1], ess[1][2] * m_s, ess[1][2] * m_c],
        [
            ess[0][2] * m_s,
            ess[1][2] * m_s,
            e2m * m_s * m_s + em * m_ss,
            e2m * m_s * m_c + em * m_sc,
        ],
        [
            ess[0][2] * m_c,
            ess[1][2] * m_c,
            e2m * m_s * m_c + em * m_sc,
            e2m * m_c * m_c + em * m_cc,
        ],
    ];
    let v = [&da, &db, &ds, &dc];
    let kv: [[f64; Q]; 4] = std::array::from_fn(|a| {
        std::array::from_fn(|k| (0..4).map(|b| kmat[a][b] * v[b][k]).sum())
    });
    for k in 0..Q {
        for l in 0..=k {
            let s: f64 = (0..4).map(|a| v[a][k] * kv[a][l]).sum();
            big[k][l] += s;
            if l != k {
                big[l][k] += s;
            }
        }
    }
    (e, gam, big)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::stencil::{edge_dual, vertex_energy_d2, EdgeDual};
    use crate::frame::V3;
    use crate::Stiffness;

    fn rand01(s: &mut u64) -> f64 {
        *s ^= *s << 13;
        *s ^= *s >> 7;
        *s ^= *s << 17;
        (*s >> 11) as f64 / (1u64 << 53) as f64
    }

    /// At random twisted, bent configurations far from the frames' sources,
    /// with and without twist stiffness, stretch and rest curvature, and with
    /// the reference twist unwrapped by 2π multiples, the chain rule gives the
    /// 8-variable dual's energy, gradient and Hessian to round-off.
    #[test]
    fn chain_rule_equals_the_stencil_dual_to_round_off() {
        let mut s = 0x9e37_79b9_7f4a_7c15_u64;
        let mut worst: f64 = 0.0;
        for case in 0..400 {
            let mut r = |a: f64, b: f64| a + (b - a) * rand01(&mut s);
            let rv = |r: &mut dyn FnMut(f64, f64) -> f64| {
                V3::new(r(-1.0, 1.0), r(-1.0, 1.0), r(-1.0, 1.0))
            };
            let st: Vec<V3> = (0..2).map(|_| rv(&mut r).normalize()).collect();
            let sd: Vec<V3> = st
                .iter()
                .map(|t| {
                    let d = rv(&mut r);
                    (d - t * t.dot(&d)).normalize()
                })
                .collect();
            // edges turned up to ~100° from their sources, tangents < 150° apart
            let (e0, e1) = loop {
                let e0 = (st[0] + rv(&mut r) * 0.9) * r(0.5, 1.5);
                let e1 = (st[1] + rv(&mut r) * 0.9) * r(0.5, 1.5);
                let (u0, u1) = (e0.normalize(), e1.normalize());
                if u0.dot(&u1) > -0.85 && st[0].dot(&u0) > -0.2 && st[1].dot(&u1) > -0.2 {
                    break (e0, e1);
                }
            };
            let (th0, th1) = (r(-3.0, 3.0), r(-3.0, 3.0));
            let rest = [r(-0.5, 0.5), r(-0.5, 0.5), r(-0.5, 0.5), r(-0.5, 0.5)];
            let shift = std::f64::consts::TAU * (case % 3) as f64 - std::f64::consts::TAU;
            let c = StencilConsts {
                rest_len: [r(0.5, 1.5), r(0.5, 1.5)],
                rest_curvature: &rest,
                rest_twist: r(-0.5, 0.5),
                inv_lbar: r(0.3, 1.0),
                twist_shift: shift,
                stretch_first: case % 2 == 0,
                stiffness: Stiffness {
                    b11: r(1.0, 300.0),
                    b22: r(0.5, 2.0),
                    beta: if case % 4 == 1 { 0.0 } else { r(0.1, 2.0) },
                    stretch: if case % 5 == 2 { 0.0 } else { r(1.0, 50.0) },
                },
            };
            let f0 = edge_dual([e0.x, e0.y, e0.z], th0, &st[0], &sd[0]);
            let f1 = edge_dual([e1.x, e1.y, e1.z], th1, &st[1], &sd[1]);
            let j0 = EdgeJet::new([e0.x, e0.y, e0.z], th0, &st[0], &sd[0]);
            let j1 = EdgeJet::new([e1.x, e1.y, e1.z], th1, &st[1], &sd[1]);
            same_jet(&j0, &f0);
            same_jet(&j1, &f1);
            let want = vertex_energy_d2(&f0, &f1, &c);
            let target = want_target(&f0, &f1, &c);
            let got = vertex_derivatives(&j0, &j1, near(target), &c);
            let hs = want.h.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let gs = want.g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(
                (got.energy - want.v).abs() <= 1e-12 * want.v.abs().max(1e-300),
                "case {case}: energy {} vs {}",
                got.energy,
                want.v
            );
            for k in 0..8 {
                let e = (got.grad[k] - want.g[k]).abs() / gs;
                assert!(e < 1e-11, "case {case}: gradient {k}: {e:e}");
            }
            for k in 0..36 {
                let e = (got.hess[k] - want.h[k]).abs() / hs;
                worst = worst.max(e);
                assert!(e < 1e-11, "case {case}: Hessian entry {k}: {e:e}");
            }
        }
        eprintln!("worst relative Hessian difference {worst:.1e}");
    }

    fn near(target: f64) -> impl Fn(f64) -> f64 {
        move |raw| frame::unwrap_near(raw, target)
    }

    /// The jet's closed-form turn by θ gives the 4-variable dual frame.
    fn same_jet(j: &EdgeJet, f: &EdgeDual<D2<4, 10>>) {
        let (len, [t, _, m1, m2], _) = f;
        let close = |a: &D2<4, 10>, b: &D2<4, 10>| {
            (a.v - b.v).abs() < 1e-14
                && (0..4).all(|i| (a.g[i] - b.g[i]).abs() < 1e-13)
                && (0..10).all(|i| (a.h[i] - b.h[i]).abs() < 1e-12)
        };
        assert!(close(&j.len, len));
        for d in 0..3 {
            assert!(close(&j.t[d], &t[d]) && close(&j.m1[d], &m1[d]) && close(&j.m2[d], &m2[d]));
        }
    }

    /// The unwrapping target [`vertex_derivatives`] expects, from the frames'
    /// values the way the rod's pass computes it.
    fn want_target(f0: &EdgeDual<D2<4, 10>>, f1: &EdgeDual<D2<4, 10>>, c: &StencilConsts) -> f64 {
        let v = |a: &R3<D2<4, 10>>| V3::new(a[0].v, a[1].v, a[2].v);
        let (t0, t1) = (v(&f0.1[0]), v(&f1.1[0]));
        let u = frame::transport_with(&t0.cross(&t1), t0.dot(&t1), &v(&f0.1[1]));
        f1.2.v - f0.2.v + frame::signed_angle(&u, &v(&f1.1[1]), &t1) + c.twist_shift
    }

    /// The comparison sees a dropped term: the products' own second
    /// derivatives (Σ γₖ ∇²qₖ), the mixed edge–edge block, or the bending's
    /// coupling of curvature and twist (the half turn) left out each move the
    /// Hessian far beyond round-off.
    #[test]
    fn the_comparison_catches_a_dropped_term() {
        let st = [
            V3::new(0.3, -0.8, 0.5).normalize(),
            V3::new(-0.2, 0.1, 1.0).normalize(),
        ];
        let sd: Vec<V3> = [V3::new(1.0, 0.4, 0.2), V3::new(0.5, -1.0, 0.3)]
            .iter()
            .zip(&st)
            .map(|(d, t)| (d - t * t.dot(d)).normalize())
            .collect();
        let rest = [0.1, -0.2, 0.05, 0.3];
        let c = crate::energy::stencil::strong_axis_test_consts(&rest);
        let f0 = edge_dual([0.9, 0.35, -0.4], 0.7, &st[0], &sd[0]);
        let f1 = edge_dual([0.9, 0.8, -0.2], 1.6, &st[1], &sd[1]);
        let want = vertex_energy_d2(&f0, &f1, &c);
        let target = want_target(&f0, &f1, &c);
        let j0 = EdgeJet::new([0.9, 0.35, -0.4], 0.7, &st[0], &sd[0]);
        let j1 = EdgeJet::new([0.9, 0.8, -0.2], 1.6, &st[1], &sd[1]);
        let (f0, f1) = (j0, j1);
        let hs = want.h.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let diff = |h: &[f64; 36]| {
            (0..36)
                .map(|k| (h[k] - want.h[k]).abs())
                .fold(0.0, f64::max)
                / hs
        };
        let right = assemble::<KEEP_ALL>(&f0, &f1, near(target), &c);
        let dropped = [
            diff(&assemble::<DROP_PRODUCT_CURVATURE>(&f0, &f1, near(target), &c).hess),
            diff(&assemble::<DROP_MIXED_BLOCK>(&f0, &f1, near(target), &c).hess),
            diff(&assemble::<DROP_HALF_TURN_COUPLING>(&f0, &f1, near(target), &c).hess),
        ];
        eprintln!("right {:.1e}, dropped {dropped:?}", diff(&right.hess));
        assert!(diff(&right.hess) < 1e-12);
        for (k, d) in dropped.iter().enumerate() {
            assert!(*d > 1e-3, "dropped term {} went unnoticed: {d:e}", k + 1);
        }
    }
}
