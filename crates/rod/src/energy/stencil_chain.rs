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
//! Each edge's material frame turns rigidly with its variables: ∂ⱼv = Ωⱼ × v
//! for v = t, m₁, m₂, with Ω = A·(δe, δθ) a 3×4 matrix per edge ([`EdgeRot`]).
//! So the rows of G are ±Aᵀ(aₖ × bₖ) for qₖ = aₖ·bₖ, Gᵀ Γ G = ±Aᵀ (C Γ Cᵀ) A
//! with a 3×3 middle, the mixed part of Σₖ γₖ ∇²qₖ is A¹ᵀ N A⁰ with N 3×3, and
//! the edge blocks Σ_v w_v·∇²v come from ∂ᵢ∂ⱼv = ∂ᵢΩⱼ × v + Ωⱼ × (Ωᵢ × v): A and
//! ∂ₑA (through the transport's ∂g/∂e) are computed once per edge and shared by
//! the two vertices that use it. No dual numbers run in the kernel; the
//! 8-variable second-order duals of the energy remain the test oracle
//! ([`super::stencil::vertex_energy_d2`]).

use crate::energy::stencil::StencilConsts;
use crate::energy::{bend, stretch, twist};
use crate::frame::{self, EdgeFault, EdgeFrame, V3};

/// Number of frame products.
const Q: usize = 7;

/// One edge's f64 frame ([`EdgeFrame`], with its checks) and what the chain
/// rule needs of its derivatives over the edge's (e, θ): the angular velocity
/// Ω = A·(δe, δθ) = t × δe/|e| + (g·δe + δθ) t (`a[c][j]`, g the
/// finite-transport gradient −(t̂ × t)/((1 + t̂·t)|e|), see [`crate::frame`]),
/// and `dg[i][j]` = ∂gⱼ/∂eᵢ.
#[derive(Clone, Copy, Debug)]
pub(crate) struct EdgeRot {
    pub f: EdgeFrame,
    pub a: [[f64; 4]; 3],
    pub dg: [[f64; 3]; 3],
}

impl EdgeRot {
    /// The edge vector `e` with source (`st`, `sd1`) and angle `theta`.
    #[inline(always)]
    pub fn new(e: &V3, rest_len: f64, st: &V3, sd1: &V3, theta: f64) -> Result<Self, EdgeFault> {
        let f = EdgeFrame::new(e, rest_len, st, sd1, theta)?;
        let (t, g, il) = (&f.t, &f.g, f.inv_len);
        let rho = il / (1.0 + st.dot(t));
        let mut a = [[0.0; 4]; 3];
        for r in 0..3 {
            for j in 0..3 {
                a[r][j] = t[r] * g[j];
            }
            a[r][3] = t[r];
        }
        // + [t]ₓ/|e|
        a[0][1] -= t[2] * il;
        a[0][2] += t[1] * il;
        a[1][0] += t[2] * il;
        a[1][2] -= t[0] * il;
        a[2][0] -= t[1] * il;
        a[2][1] += t[0] * il;
        // g = −(t̂ × t) ρ, ρ = 1/((1 + t̂·t)|e|): with ∂ᵢt = (êᵢ − t tᵢ)/|e| and
        // ∂ᵢρ = −ρ²(t̂ᵢ + tᵢ), ∂ᵢg = −ρ/|e| t̂ × êᵢ − (tᵢ/|e| + ρ(t̂ᵢ + tᵢ)) g.
        let mut dg = [[0.0; 3]; 3];
        for i in 0..3 {
            let w = il * t[i] + rho * (st[i] + t[i]);
            for j in 0..3 {
                dg[i][j] = -w * g[j];
            }
        }
        let w = rho * il;
        dg[0][1] -= w * st[2];
        dg[0][2] += w * st[1];
        dg[1][0] += w * st[2];
        dg[1][2] -= w * st[0];
        dg[2][0] -= w * st[1];
        dg[2][1] += w * st[0];
        Ok(Self { f, a, dg })
    }
}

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
#[cfg(test)]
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
    f0: &EdgeRot,
    f1: &EdgeRot,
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

/// (M A)[d][j] = Σ_b M[d][b] A[b][j].
#[inline(always)]
fn mul_ma(m: &[[f64; 3]; 3], a: &[[f64; 4]; 3]) -> [[f64; 4]; 3] {
    std::array::from_fn(|d| {
        std::array::from_fn(|j| m[d][0] * a[0][j] + m[d][1] * a[1][j] + m[d][2] * a[2][j])
    })
}

/// s = Σ v × w_v and P = Σ w_v vᵀ − (Σ w_v·v) I of an edge's frame vectors v
/// paired with weights w_v (see [`edge_block`]).
#[inline(always)]
fn turn_weights(vw: [(&V3, &V3); 3]) -> (V3, [[f64; 3]; 3]) {
    let mut s = V3::zeros();
    let mut p = [[0.0; 3]; 3];
    let mut wv = 0.0;
    for (v, w) in vw {
        s += v.cross(w);
        wv += w.dot(v);
        for a in 0..3 {
            for b in 0..3 {
                p[a][b] += w[a] * v[b];
            }
        }
    }
    for (a, row) in p.iter_mut().enumerate() {
        row[a] -= wv;
    }
    (s, p)
}

/// Σ_v w_v·∇²v over one edge's (e, θ), packed lower 4×4, from [`turn_weights`]: ∂ᵢ∂ⱼv = ∂ᵢΩⱼ × v + Ωⱼ × (Ωᵢ × v) gives
/// ∂ᵢΩⱼ·s + Ωᵢᵀ P Ωⱼ with s = Σ v × w_v and P = Σ w_v vᵀ − (Σ w_v·v) I, and
/// ∂ᵢΩⱼ·s = (s × ∂ᵢt)ⱼ/|e| − (s × t)ⱼ tᵢ/|e|² + (s·∂ᵢt) gⱼ + (s·t) ∂ᵢgⱼ (zero
/// for i = θ: A depends on e alone).
#[inline(always)]
fn edge_block(r: &EdgeRot, (s, p): &(V3, [[f64; 3]; 3])) -> [f64; 10] {
    let pa = mul_ma(p, &r.a);
    let a = &r.a;
    let mut h = [0.0; 10];
    for i in 0..4 {
        for j in 0..=i {
            h[pk(i, j)] = a[0][i] * pa[0][j] + a[1][i] * pa[1][j] + a[2][i] * pa[2][j];
        }
    }
    let (t, g, il) = (&r.f.t, &r.f.g, r.f.inv_len);
    let u = s.cross(t);
    let sig = s.dot(t);
    let il2 = il * il;
    // (s × êᵢ)ⱼ for i > j; zero on the diagonal
    let y = [[0.0, 0.0, 0.0], [-s[2], 0.0, 0.0], [s[1], -s[0], 0.0]];
    for i in 0..3 {
        let q = il * (s[i] - sig * t[i]);
        for j in 0..=i {
            h[pk(i, j)] += il2 * (y[i][j] - 2.0 * t[i] * u[j]) + q * g[j] + sig * r.dg[i][j];
        }
    }
    h
}

#[inline(always)]
#[allow(clippy::needless_range_loop)] // index loops read like the formulas
fn assemble<const DROP: u8>(
    f0: &EdgeRot,
    f1: &EdgeRot,
    unwrap: impl Fn(f64) -> f64,
    c: &StencilConsts,
) -> VertexDerivatives {
    let (t0, m10, m20) = (&f0.f.t, &f0.f.m1, &f0.f.m2);
    let (t1, m11, m21) = (&f1.f.t, &f1.f.m1, &f1.f.m2);
    // qₖ = aₖ·bₖ, aₖ of edge i−1, bₖ of edge i: ∂qₖ = Ω⁰·cₖ − Ω¹·cₖ with
    // cₖ = aₖ × bₖ, so G = [Cᵀ A⁰, −Cᵀ A¹] and Gᵀ Γ G has the blocks
    // ±Aᵀ (C Γ Cᵀ) A.
    let pairs: [(&V3, &V3); Q] = [
        (t0, t1),
        (m10, t1),
        (m20, t1),
        (t0, m11),
        (t0, m21),
        (m10, m11),
        (m10, m21),
    ];
    let mut q = [0.0; Q];
    let mut cm = [[0.0; Q]; 3]; // cm[d][k] = (aₖ × bₖ)[d]
    for (k, (a, b)) in pairs.iter().enumerate() {
        q[k] = a.dot(b);
        let x = a.cross(b);
        for d in 0..3 {
            cm[d][k] = x[d];
        }
    }
    let (mut energy, gam, gamma) = energy_in_products::<DROP>(&q, unwrap, c);
    let (a0, a1) = (&f0.a, &f1.a);

    // The gradient: ±Aᵀ Σₖ γₖ cₖ.
    let gc: [f64; 3] = std::array::from_fn(|d| (0..Q).map(|k| gam[k] * cm[d][k]).sum());
    let mut grad = [0.0; 8];
    for j in 0..4 {
        grad[j] = a0[0][j] * gc[0] + a0[1][j] * gc[1] + a0[2][j] * gc[2];
        grad[4 + j] = -(a1[0][j] * gc[0] + a1[1][j] * gc[1] + a1[2][j] * gc[2]);
    }
    // M = C Γ Cᵀ.
    let mm = gamma.congruence(&cm);
    // Σₖ γₖ ∇²qₖ, each frame vector weighted by the other edge's vectors it
    // meets in q: the edge blocks ...
    let gam = if DROP == 1 { [0.0; Q] } else { gam };
    let w0 = turn_weights([
        (t0, &(t1 * gam[0] + m11 * gam[3] + m21 * gam[4])),
        (m10, &(t1 * gam[1] + m11 * gam[5] + m21 * gam[6])),
        (m20, &(t1 * gam[2])),
    ]);
    let w1 = turn_weights([
        (t1, &(t0 * gam[0] + m10 * gam[1] + m20 * gam[2])),
        (m11, &(t0 * gam[3] + m10 * gam[5])),
        (m21, &(t0 * gam[4] + m10 * gam[6])),
    ]);
    let (b0, b1) = (edge_block(f0, &w0), edge_block(f1, &w1));
    // ... and the mixed part Σₖ γₖ (Ω¹ × bₖ)·(Ω⁰ × aₖ) = Ω¹ᵀ N Ω⁰ with
    // N = (Σ γₖ qₖ) I − Σₖ γₖ aₖ bₖᵀ = −P⁰ᵀ (edge i−1's [`turn_weights`]); with
    // Gᵀ Γ G's −A¹ᵀ M A⁰ the edge–edge block is A¹ᵀ (N − M) A⁰.
    let p0 = if DROP == 2 { [[0.0; 3]; 3] } else { w0.1 };
    let nm: [[f64; 3]; 3] = std::array::from_fn(|d| std::array::from_fn(|e| -p0[e][d] - mm[d][e]));
    let (ma0, ma1, na0) = (mul_ma(&mm, a0), mul_ma(&mm, a1), mul_ma(&nm, a0));
    let mut h = [0.0; 36];
    for i in 0..4 {
        for j in 0..=i {
            h[pk(i, j)] =
                a0[0][i] * ma0[0][j] + a0[1][i] * ma0[1][j] + a0[2][i] * ma0[2][j] + b0[pk(i, j)];
            h[pk(4 + i, 4 + j)] =
                a1[0][i] * ma1[0][j] + a1[1][i] * ma1[1][j] + a1[2][i] * ma1[2][j] + b1[pk(i, j)];
        }
        for j in 0..4 {
            h[pk(4 + i, j)] = a1[0][i] * na0[0][j] + a1[1][i] * na0[1][j] + a1[2][i] * na0[2][j];
        }
    }
    // Stretching: a function of each edge's own length, ∇|e| = t,
    // ∇²|e| = (I − t tᵀ)/|e| over e.
    let ea = c.stiffness.stretch;
    if ea > 0.0 {
        let mut edge = |r: &EdgeRot, k: usize, off: usize| {
            let (e, de) = stretch::edge(r.f.len, c.rest_len[k], ea);
            let dde = stretch::edge_second(c.rest_len[k], ea);
            let (t, il) = (&r.f.t, r.f.inv_len);
            energy += e;
            for i in 0..3 {
                grad[off + i] += de * t[i];
                for j in 0..=i {
                    let d = if i == j { 1.0 } else { 0.0 };
                    h[pk(off + i, off + j)] += de * il * (d - t[i] * t[j]) + dde * t[i] * t[j];
                }
            }
        };
        edge(f1, 1, 4);
        if c.stretch_first {
            edge(f0, 0, 0);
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
) -> (f64, [f64; Q], Gamma) {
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
    // first derivatives in them (the sparse part) ...
    let sparse = [
        (
            0,
            0,
            0.5 * (4.0 * i3 * (es[0] * b0 + es[1] * b1) - 2.0 * i3 * b1 * (ks * b2 + kc * b3)),
        ),
        (0, 1, -2.0 * i2 * es[0]),
        (0, 2, -2.0 * i2 * es[1] + i2 * (ks * b2 + kc * b3)),
        (0, 3, i2 * b1 * ks),
        (0, 4, i2 * b1 * kc),
        (0, 5, kc),
        (0, 6, -ks),
        (1, 3, -kc),
        (1, 4, ks),
        (2, 3, -i1 * ks),
        (2, 4, -i1 * kc),
    ];
    // ... plus Vᵀ K V over V = (∇ω⁰₁, ∇ω⁰₂, ∇S, ∇C), K the energy's second
    // derivatives in (ω⁰₁, ω⁰₂, m) with ∇m = m_S ∇S + m_C ∇C, and m's own
    // second derivatives in (S, C).
    if DROP == 3 {
        // the coupling of curvature and twist through the vertex frame's half turn
        (ess[0][2], ess[1][2], ess[2][0], ess[2][1]) = (0.0, 0.0, 0.0, 0.0);
    }
    let e2m = ess[2][2];
    let k = [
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
    (
        e,
        gam,
        Gamma {
            sparse,
            v: [da, db, ds, dc],
            k,
        },
    )
}

/// The energy's Hessian Γ in the products q: Σ w (eₖ eₗᵀ + eₗ eₖᵀ) over
/// `sparse` (k ≤ l; the diagonal's w is half its entry) + Vᵀ K V.
struct Gamma {
    sparse: [(usize, usize, f64); 11],
    v: [[f64; Q]; 4],
    k: [[f64; 4]; 4],
}

impl Gamma {
    /// C Γ Cᵀ for the 3×7 `cm`, lower triangle filled both ways: through
    /// C Vᵀ (3×4) and the sparse pairs, without forming the 7×7 Γ.
    #[inline(always)]
    fn congruence(&self, cm: &[[f64; Q]; 3]) -> [[f64; 3]; 3] {
        let cv: [[f64; 4]; 3] = std::array::from_fn(|d| {
            std::array::from_fn(|a| (0..Q).map(|k| cm[d][k] * self.v[a][k]).sum())
        });
        let cvk: [[f64; 4]; 3] = std::array::from_fn(|d| {
            std::array::from_fn(|b| (0..4).map(|a| cv[d][a] * self.k[a][b]).sum())
        });
        // The sparse pairs are (0, l) and (1|2, 3|4): Σ cᵢ zᵢᵀ + zᵢ cᵢᵀ over
        // i = 0, 1, 2 with zᵢ the w-weighted sums of the cₗ they pair with.
        let col = |k: usize| [cm[0][k], cm[1][k], cm[2][k]];
        let mut z = [[0.0; 3]; 3];
        for &(k, l, w) in &self.sparse {
            let (i, o) = if k == 0 { (0, l) } else { (k, l) };
            let c = col(o);
            for d in 0..3 {
                z[i][d] += w * c[d];
            }
        }
        let ci = [col(0), col(1), col(2)];
        let mut m = [[0.0; 3]; 3];
        for d in 0..3 {
            for e in 0..=d {
                let mut v: f64 = (0..4).map(|b| cvk[d][b] * cv[e][b]).sum();
                for i in 0..3 {
                    v += ci[i][d] * z[i][e] + z[i][d] * ci[i][e];
                }
                m[d][e] = v;
                m[e][d] = v;
            }
        }
        m
    }

    /// The dense 7×7 Γ (tests).
    #[cfg(test)]
    #[allow(clippy::needless_range_loop)]
    fn dense(&self) -> [[f64; Q]; Q] {
        let mut g = [[0.0; Q]; Q];
        for &(k, l, w) in &self.sparse {
            sym(&mut g, k, l, if k == l { 2.0 * w } else { w });
        }
        for k in 0..Q {
            for l in 0..Q {
                for a in 0..4 {
                    for b in 0..4 {
                        g[k][l] += self.v[a][k] * self.k[a][b] * self.v[b][l];
                    }
                }
            }
        }
        g
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::stencil::{edge_dual, vertex_energy_d2, EdgeDual};
    use crate::hyperdual::{D2, R3};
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
            let f0 = edge_dual::<D2<4, 10>>([e0.x, e0.y, e0.z], th0, &st[0], &sd[0], 0);
            let f1 = edge_dual::<D2<4, 10>>([e1.x, e1.y, e1.z], th1, &st[1], &sd[1], 0);
            let j0 = EdgeRot::new(&e0, 1e-3, &st[0], &sd[0], th0).unwrap();
            let j1 = EdgeRot::new(&e1, 1e-3, &st[1], &sd[1], th1).unwrap();
            same_rot(&j0, &f0);
            same_rot(&j1, &f1);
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

    /// C Γ Cᵀ through the structured Γ equals the product with the dense 7×7 Γ.
    #[test]
    fn structured_congruence_equals_the_dense_one() {
        let q = [0.3, 0.2, -0.4, 0.1, 0.5, 0.7, -0.6];
        let rest = [0.1, -0.2, 0.05, 0.3];
        let c = crate::energy::stencil::strong_axis_test_consts(&rest);
        let (_, _, gamma) = energy_in_products::<KEEP_ALL>(&q, |m| m, &c);
        let cm = [
            [0.3, -1.0, 0.2, 0.8, -0.5, 0.1, 0.9],
            [0.7, 0.4, -0.3, 0.2, 0.6, -0.8, 0.05],
            [-0.2, 0.9, 0.5, -0.7, 0.3, 0.4, -0.1],
        ];
        let g = gamma.dense();
        let m = gamma.congruence(&cm);
        let scale = g.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()));
        for d in 0..3 {
            for e in 0..3 {
                let mut want = 0.0;
                for k in 0..Q {
                    for l in 0..Q {
                        want += cm[d][k] * g[k][l] * cm[e][l];
                    }
                }
                assert!((m[d][e] - want).abs() < 1e-12 * scale, "{d}{e}");
            }
        }
    }

    fn near(target: f64) -> impl Fn(f64) -> f64 {
        move |raw| frame::unwrap_near(raw, target)
    }

    /// The edge's frame is the 4-variable dual frame's value, and its first
    /// derivatives are the rigid turn ∂ⱼv = Aⱼ × v (the second derivatives are
    /// checked through the stencil's Hessian).
    fn same_rot(r: &EdgeRot, f: &EdgeDual<D2<4, 10>>) {
        let (len, [t, _, m1, m2], _) = f;
        assert!((r.f.len - len.v).abs() < 1e-14);
        for (v, d) in [(&r.f.t, t), (&r.f.m1, m1), (&r.f.m2, m2)] {
            for j in 0..4 {
                let om = V3::new(r.a[0][j], r.a[1][j], r.a[2][j]);
                let dv = om.cross(v);
                for c in 0..3 {
                    assert!((v[c] - d[c].v).abs() < 1e-14);
                    assert!((dv[c] - d[c].g[j]).abs() < 1e-13, "∂{j} of component {c}");
                }
            }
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
        let (st, sd) = crate::energy::stencil::test_sources();
        let rest = [0.1, -0.2, 0.05, 0.3];
        let c = crate::energy::stencil::strong_axis_test_consts(&rest);
        let f0 = edge_dual::<D2<4, 10>>([0.9, 0.35, -0.4], 0.7, &st[0], &sd[0], 0);
        let f1 = edge_dual::<D2<4, 10>>([0.9, 0.8, -0.2], 1.6, &st[1], &sd[1], 0);
        let want = vertex_energy_d2(&f0, &f1, &c);
        let target = want_target(&f0, &f1, &c);
        let j0 = EdgeRot::new(&V3::new(0.9, 0.35, -0.4), 1.0, &st[0], &sd[0], 0.7).unwrap();
        let j1 = EdgeRot::new(&V3::new(0.9, 0.8, -0.2), 1.0, &st[1], &sd[1], 1.6).unwrap();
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
