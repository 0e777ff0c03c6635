//! A coupling whose offset turns with the panel: d = p_a − p_b held at
//! T = l₁ t̂ + l₂ b̂ + l₃ n̂, the local components l of the meshed offset in a
//! frame of the over panel at its coupled point, E = ½ k |d − T|².
//!
//! The rod stages hold a stacked pair at v = δ m₂, the over rod's normal:
//! where the panel turns, the offset turns with it, and the coupling carries
//! a moment. A fixed world vector (`CouplingKind::Vector`) does not: it is a
//! ball joint at a fixed offset. Measured on the gridshell, the shell then
//! let its panels roll about the couplings by up to 60° and came to rest up
//! to 0.37 m from the rod's equilibrium, 60 Newton iterations away.
//!
//! The frame comes from four vertices of the over panel: t = x_Q − x_P
//! along it, u = x_S − x_R across it, n = t × u, t̂ = t/|t|, n̂ = n/|n|,
//! b̂ = n̂ × t̂. Its gradient is written out below (reverse mode by hand,
//! over [`Real`], so that duals of it give the exact Hessian).

use crate::real::Real;
use crate::vec3::{add, cross, dot, norm, scale, sub};

/// Where the points of the stencil sit: the terms of d = Σ wᵢ y_{slotᵢ} and
/// the slots of the frame's P, Q, R, S, all into the coupling's distinct
/// vertices.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Slots {
    pub d: [(usize, f64); 4],
    pub d_len: usize,
    pub frame: [usize; 4],
}

/// (t̂, b̂, n̂) of the frame at P, Q, R, S; `None` where t or n vanishes.
#[inline(always)]
pub(crate) fn axes<S: Real>(p: [S; 3], q: [S; 3], r: [S; 3], s: [S; 3]) -> Option<[[S; 3]; 3]> {
    let t = sub(q, p);
    let n = cross(t, sub(s, r));
    let (lt, ln) = (norm(t), norm(n));
    if !(lt.val() > 0.0 && ln.val() > 0.0) {
        return None;
    }
    let (th, nh) = (scale(t, lt.recip()), scale(n, ln.recip()));
    Some([th, cross(nh, th), nh])
}

/// E and ∂E/∂y over the distinct vertices `y` (K of them; slots past the
/// stencil's own are untouched), with stiffness `k` and local offset `l`.
#[inline(always)]
pub(crate) fn energy_gradient<S: Real, const K: usize>(
    y: &[[S; 3]; K],
    slots: &Slots,
    l: [f64; 3],
    k: f64,
) -> Option<(S, [[S; 3]; K])> {
    let [ip, iq, ir, is] = slots.frame;
    let t = sub(y[iq], y[ip]);
    let u = sub(y[is], y[ir]);
    let n = cross(t, u);
    let (lt, ln) = (norm(t), norm(n));
    if !(lt.val() > 0.0 && ln.val() > 0.0) {
        return None;
    }
    let (th, nh) = (scale(t, lt.recip()), scale(n, ln.recip()));
    let bh = cross(nh, th);
    let target = add(
        add(scale(th, S::cst(l[0])), scale(bh, S::cst(l[1]))),
        scale(nh, S::cst(l[2])),
    );
    let mut d = [S::cst(0.0); 3];
    for &(i, w) in &slots.d[..slots.d_len] {
        d = add(d, scale(y[i], S::cst(w)));
    }
    let e = sub(d, target);
    let energy = dot(e, e) * (0.5 * k);
    let g = scale(e, S::cst(k)); // ∂E/∂d; ∂E/∂T = −g
                                 // T through t̂, b̂ = n̂ × t̂ and n̂ (w·(n̂ × t̂) = t̂·(w × n̂) = n̂·(t̂ × w))
    let w = scale(g, S::cst(-l[1]));
    let g_th = add(scale(g, S::cst(-l[0])), cross(w, nh));
    let g_nh = add(scale(g, S::cst(-l[2])), cross(th, w));
    // through the normalisations: ∂â = (I − â âᵀ) ∂/∂â / |a|
    let g_t = scale(sub(g_th, scale(th, dot(th, g_th))), lt.recip());
    let g_n = scale(sub(g_nh, scale(nh, dot(nh, g_nh))), ln.recip());
    // through n = t × u: n·G = t·(u × G) = u·(G × t)
    let g_t = add(g_t, cross(u, g_n));
    let g_u = cross(g_n, t);
    let mut out = [[S::cst(0.0); 3]; K];
    for &(i, w) in &slots.d[..slots.d_len] {
        out[i] = add(out[i], scale(g, S::cst(w)));
    }
    out[iq] = add(out[iq], g_t);
    out[ip] = sub(out[ip], g_t);
    out[is] = add(out[is], g_u);
    out[ir] = sub(out[ir], g_u);
    Some((energy, out))
}
