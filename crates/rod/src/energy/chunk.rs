//! The energy and gradient pass of one rod, a chunk of edges at a time, in
//! loops over structure-of-arrays buffers that compile to SIMD code.
//!
//! Per chunk of up to [`CHUNK`] edges: (1) each edge's frame (length, tangent,
//! time-parallel transported director d₁ and material frame; [`EdgeFrame::new`]'s
//! formulas), (2) each vertex's reference twist and twist, (3) its bending,
//! twisting and stretching with their partials (the formulas of
//! [`super::bend::vertex`], [`super::twist::vertex`], [`super::stretch::edge`] and
//! [`super::kb_pullback`]), written per lane into arrays; (4) each edge's
//! complete dE/de and the scatter to the gradient. The energies are summed and
//! the gradient assembled in the order of the one-vertex-at-a-time pass, so the
//! numbers are those of the f64 formulas up to the lane functions' sin/cos and
//! atan2 ([`super::lanes`], within a few ε of libm). Each edge's frame is built
//! once and read by its two vertices.
//!
//! The loops have no early exits: a chunk's checks (zero-length edge, tangent
//! reversed against its source, edges folded back) are reduced to one flag, and
//! only a chunk that fails is scanned again, edge by edge and vertex by vertex
//! with the scalar checks, for the error the caller reports.
//!
//! [`EdgeFrame::new`]: crate::frame::EdgeFrame::new

use crate::energy::{self, bend, lanes, stretch, twist};
use crate::frame::{self, EdgeFrame, V3};
use crate::Stiffness;

/// Edges per chunk (the stack buffers hold one more, the previous chunk's last).
pub(crate) const CHUNK: usize = 32;
const L: usize = CHUNK + 1;

/// One rod's data the pass reads.
pub(crate) struct RodInput<'a> {
    /// 3(n+1) positions, then n angles θ.
    pub x: &'a [f64],
    pub n: usize,
    pub rest_len: &'a [f64],
    pub inv_lbar: &'a [f64],
    pub src_t: &'a [V3],
    pub src_d1: &'a [V3],
    pub twist_ref: &'a [f64],
    pub rest_curvature: Option<&'a [[f64; 4]]>,
    pub rest_twist: Option<&'a [f64]>,
    pub stiffness: Stiffness,
}

/// Frames of a chunk's edges (slot 0: the previous chunk's last edge).
#[derive(Clone, Copy)]
struct Edges {
    len: [f64; L],
    il: [f64; L],
    t: [[f64; L]; 3],
    d1: [[f64; L]; 3],
    m1: [[f64; L]; 3],
    m2: [[f64; L]; 3],
    /// The finite-transport gradient ([`crate::frame::EdgeFrame::g`]).
    g: [[f64; L]; 3],
}

/// What each vertex of a chunk hands to the scalar sums.
struct Vertices {
    bend: [f64; CHUNK],
    twist: [f64; CHUNK],
    stretch: [f64; CHUNK],
    /// Vertex i's dE/deⁱ⁻¹ with the frames' rotations held fixed, and the
    /// coefficient of edge i−1's frame rotation rate.
    a0: [[f64; CHUNK]; 3],
    c0: [f64; CHUNK],
    /// Edge i's (slot l + 1) pending dE/deⁱ and rate coefficient: its
    /// stretch and vertex i's terms (vertex i + 1 adds the rest); slot 0 the
    /// previous chunk's last.
    pend: [[f64; L]; 3],
    ctau: [f64; L],
    /// Complete dE/de of the chunk's edges (slot l + 1 is edge start − 1 + l;
    /// slot 0 the previous one) and their θ gradients.
    tot: [[f64; L]; 3],
    theta: [f64; CHUNK],
}

/// The pass's buffers, zeroed once per evaluation of a system and reused by
/// each of its rods (zeroing them per rod cost a fifth of the pass).
pub(crate) struct Scratch {
    e: Edges,
    v: Vertices,
    /// sin θ, cos θ of the chunk's edges.
    sn: [f64; L],
    cs: [f64; L],
    /// Rest curvature (the vertex frame's: the mean of the halves) and rest twist.
    rw: [[f64; CHUNK]; 2],
    rt: [f64; CHUNK],
    /// The twist m, m/2 and sin, cos of m/2.
    m: [f64; CHUNK],
    half: [f64; CHUNK],
    sh: [f64; CHUNK],
    ch: [f64; CHUNK],
}

impl Scratch {
    pub(crate) fn new() -> Box<Self> {
        Box::new(Self {
            e: Edges {
                len: [0.0; L],
                il: [0.0; L],
                t: [[0.0; L]; 3],
                d1: [[0.0; L]; 3],
                m1: [[0.0; L]; 3],
                m2: [[0.0; L]; 3],
                g: [[0.0; L]; 3],
            },
            v: Vertices {
                bend: [0.0; CHUNK],
                twist: [0.0; CHUNK],
                stretch: [0.0; CHUNK],
                a0: [[0.0; CHUNK]; 3],
                c0: [0.0; CHUNK],
                pend: [[0.0; L]; 3],
                ctau: [0.0; L],
                tot: [[0.0; L]; 3],
                theta: [0.0; CHUNK],
            },
            sn: [0.0; L],
            cs: [0.0; L],
            rw: [[0.0; CHUNK]; 2],
            rt: [0.0; CHUNK],
            m: [0.0; CHUNK],
            half: [0.0; CHUNK],
            sh: [0.0; CHUNK],
            ch: [0.0; CHUNK],
        })
    }
}

/// Why a chunk failed, found by the scalar rescan.
pub(crate) enum Fault {
    Edge(usize, frame::EdgeFault),
    Folded(usize),
}

/// Energy terms of one rod (bend, twist, stretch) and, with `grad` given, its
/// gradient written (not added) into the rod's block (4n + 3); the first failing
/// check otherwise. The AVX2 build where the CPU has it (the same operations,
/// four lanes wide instead of two: the same bits).
pub(crate) fn rod_terms(
    r: &RodInput,
    grad: Option<&mut [f64]>,
    sc: &mut Scratch,
) -> Result<[f64; 3], Fault> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        return unsafe { rod_pass_avx2(r, grad, sc) };
    }
    rod_pass(r, grad, sc)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn rod_pass_avx2(
    r: &RodInput,
    grad: Option<&mut [f64]>,
    sc: &mut Scratch,
) -> Result<[f64; 3], Fault> {
    rod_pass(r, grad, sc)
}

/// [`rod_terms`] for the build's baseline instruction set.
#[inline(always)]
pub(crate) fn rod_pass(
    r: &RodInput,
    mut grad: Option<&mut [f64]>,
    sc: &mut Scratch,
) -> Result<[f64; 3], Fault> {
    let n = r.n;
    let np = 3 * (n + 1);
    assert!(r.x.len() >= np + n && r.rest_len.len() >= n && r.inv_lbar.len() + 1 >= n);
    assert!(r.src_t.len() >= n && r.src_d1.len() >= n && r.twist_ref.len() + 1 >= n);
    if let Some(g) = &grad {
        assert!(g.len() >= np + n);
    }
    let theta = &r.x[np..np + n];
    let ea = r.stiffness.stretch;
    let (mut e_bend, mut e_twist, mut e_stretch) = (0.0, 0.0, 0.0);
    if !edge_frames(sc, 0, r, 0, 1) {
        return Err(rescan_edges(r, 0, 1));
    }
    // Edge 0's stretch (the vertices add edge i's).
    let e = &sc.e;
    let (es0, de0) = stretch::edge(e.len[0], r.rest_len[0], ea);
    e_stretch += es0;
    // Slot 0 of the pending sums carries edge `start − 1`'s: dE/de so far
    // (its stretch and its first vertex's terms), its rate coefficient, and the
    // previous edge's complete dE/de (none before edge 0).
    for ((p, q), t) in sc.v.pend.iter_mut().zip(&mut sc.v.tot).zip(&sc.e.t) {
        p[0] = t[0] * de0;
        q[0] = 0.0;
    }
    sc.v.ctau[0] = 0.0;
    let mut start = 1;
    while start < n {
        let end = (start + CHUNK).min(n);
        let cnt = end - start;
        if !edge_frames(sc, 1, r, start, cnt) {
            return Err(rescan_edges(r, start, cnt));
        }
        if !vertex_terms(sc, r, start, cnt, theta) {
            return Err(rescan_vertices(&sc.e, start, cnt));
        }
        let v = &sc.v;
        for l in 0..cnt {
            e_stretch += v.stretch[l];
            e_bend += v.bend[l];
            e_twist += v.twist[l];
        }
        if let Some(g) = grad.as_deref_mut() {
            complete_edges(&sc.e, &mut sc.v, cnt);
            scatter(&sc.v, g, np, start - 1, cnt);
        }
        shift_last(&mut sc.e, &mut sc.v, cnt);
        start = end;
    }
    if let Some(g) = grad {
        // The last edge has only its first vertex's terms.
        let (e, v) = (&sc.e, &sc.v);
        let c = v.ctau[0];
        g[np + n - 1] = c;
        for d in 0..3 {
            let ge = v.pend[d][0] + e.g[d][0] * c;
            g[3 * (n - 1) + d] = v.tot[d][0] - ge;
            g[3 * n + d] = 0.0 + ge;
        }
    }
    Ok([e_bend, e_twist, e_stretch])
}

/// Edges `start − 1 + l` (slot l), l < `cnt`, are complete once vertex
/// `start + l` has added its terms: their dE/de with the finite transport
/// (the frame's rate g·δe times the rate coefficient) into `tot` slot l + 1.
#[inline(always)]
fn complete_edges(e: &Edges, v: &mut Vertices, cnt: usize) {
    let cnt = cnt.min(CHUNK);
    let Vertices {
        pend,
        ctau,
        tot,
        a0,
        c0,
        theta,
        ..
    } = v;
    for l in 0..cnt {
        let c = ctau[l] + c0[l];
        theta[l] = c;
        for d in 0..3 {
            tot[d][l + 1] = (pend[d][l] + a0[d][l]) + e.g[d][l] * c;
        }
    }
}

/// The gradient of edges `j0`.. `j0 + cnt` (θ) and of their first vertices
/// (dE/dxⱼ = dE/deʲ⁻¹ − dE/deʲ) into the rod's block `g`.
#[inline(always)]
fn scatter(v: &Vertices, g: &mut [f64], np: usize, j0: usize, cnt: usize) {
    let cnt = cnt.min(CHUNK);
    g[np + j0..np + j0 + cnt].copy_from_slice(&v.theta[..cnt]);
    let gp = &mut g[3 * j0..3 * (j0 + cnt)];
    for l in 0..cnt {
        for d in 0..3 {
            gp[3 * l + d] = v.tot[d][l] - v.tot[d][l + 1];
        }
    }
}

/// Moves slot `cnt` (the chunk's last edge) to slot 0, with its pending sums.
#[inline(always)]
fn shift_last(e: &mut Edges, v: &mut Vertices, cnt: usize) {
    v.ctau[0] = v.ctau[cnt];
    for d in 0..3 {
        v.pend[d][0] = v.pend[d][cnt];
        v.tot[d][0] = v.tot[d][cnt];
    }
    e.len[0] = e.len[cnt];
    e.il[0] = e.il[cnt];
    for d in 0..3 {
        e.t[d][0] = e.t[d][cnt];
        e.d1[d][0] = e.d1[d][cnt];
        e.m1[d][0] = e.m1[d][cnt];
        e.m2[d][0] = e.m2[d][cnt];
        e.g[d][0] = e.g[d][cnt];
    }
}

#[inline(always)]
fn get(a: &[[f64; L]; 3], l: usize) -> V3 {
    V3::new(a[0][l], a[1][l], a[2][l])
}

#[inline(always)]
fn put(a: &mut [[f64; L]; 3], l: usize, v: &V3) {
    a[0][l] = v.x;
    a[1][l] = v.y;
    a[2][l] = v.z;
}

/// Frames of edges `first`.. `first + cnt` into slots `slot`..; false if one
/// fails its checks.
#[inline(always)]
fn edge_frames(sc: &mut Scratch, slot: usize, r: &RodInput, first: usize, cnt: usize) -> bool {
    let cnt = cnt.min(L - slot);
    let x = &r.x[3 * first..3 * (first + cnt) + 3];
    let np = 3 * (r.n + 1);
    let th = &r.x[np + first..np + first + cnt];
    let (rest, st, sd) = (
        &r.rest_len[first..first + cnt],
        &r.src_t[first..first + cnt],
        &r.src_d1[first..first + cnt],
    );
    let Scratch { e, sn, cs, .. } = sc;
    lanes::sin_cos_all(th, &mut sn[..cnt], &mut cs[..cnt]);
    let mut ok = true;
    for k in 0..cnt {
        let l = slot + k;
        let ev = V3::new(
            x[3 * k + 3] - x[3 * k],
            x[3 * k + 4] - x[3 * k + 1],
            x[3 * k + 5] - x[3 * k + 2],
        );
        let (f, opc) = EdgeFrame::unchecked(&ev, &st[k], &sd[k], (sn[k], cs[k]));
        // frame::check_length and check_source_angle, as flags.
        ok &= f.len > frame::ZERO_LENGTH_FRACTION * rest[k];
        ok &= opc >= frame::REVERSED_TOLERANCE;
        e.len[l] = f.len;
        e.il[l] = f.inv_len;
        put(&mut e.t, l, &f.t);
        put(&mut e.d1, l, &f.d1);
        put(&mut e.m1, l, &f.m1);
        put(&mut e.m2, l, &f.m2);
        put(&mut e.g, l, &f.g);
    }
    ok
}

/// Each vertex `first + l` (edges in slots l, l + 1) for l < `cnt`; false if
/// two of its edges fold back.
#[inline(always)]
fn vertex_terms(sc: &mut Scratch, r: &RodInput, first: usize, cnt: usize, theta: &[f64]) -> bool {
    let cnt = cnt.min(CHUNK);
    let Stiffness {
        b11,
        b22,
        beta,
        stretch: ea,
    } = r.stiffness;
    let th0 = &theta[first - 1..first - 1 + cnt];
    let th1 = &theta[first..first + cnt];
    let tref = &r.twist_ref[first - 1..first - 1 + cnt];
    let ilb = &r.inv_lbar[first - 1..first - 1 + cnt];
    let rest_len = &r.rest_len[first..first + cnt];
    let Scratch {
        e,
        v,
        rw,
        rt,
        m: m_of,
        half,
        sh,
        ch,
        ..
    } = sc;
    // Rest strains: the vertex frame's rest curvature is the mean of the halves.
    if let Some(rc) = r.rest_curvature {
        for (l, c) in rc[first - 1..first - 1 + cnt].iter().enumerate() {
            [rw[0][l], rw[1][l]] = bend::rest_of(c);
        }
    } else {
        rw[0][..cnt].fill(0.0);
        rw[1][..cnt].fill(0.0);
    }
    match r.rest_twist {
        Some(rts) => rt[..cnt].copy_from_slice(&rts[first - 1..first - 1 + cnt]),
        None => rt[..cnt].fill(0.0),
    }
    // The twist mᵢ (the bending's vertex frame turns by mᵢ/2).
    let mut ok = true;
    for l in 0..cnt {
        let (t0, t1) = (get(&e.t, l), get(&e.t, l + 1));
        let opc = 1.0 + t0.dot(&t1);
        ok &= opc > frame::FOLD_TOLERANCE;
        let raw =
            frame::reference_twist_with(&t0, &get(&e.d1, l), &t1, &get(&e.d1, l + 1), lanes::atan2);
        let m = twist::twist(th0[l], th1[l], lanes::unwrap_near(raw, tref[l]));
        m_of[l] = m;
        half[l] = 0.5 * m;
    }
    lanes::sin_cos_all(&half[..cnt], &mut sh[..cnt], &mut ch[..cnt]);
    for l in 0..cnt {
        let (t0, t1) = (get(&e.t, l), get(&e.t, l + 1));
        let inv_opc = 1.0 / (1.0 + t0.dot(&t1));
        let kb = energy::curvature_binormal(&t0.cross(&t1), inv_opc);
        let il = ilb[l];
        let bv = bend::vertex(
            &kb,
            &get(&e.m1, l),
            &get(&e.m2, l),
            (sh[l], ch[l]),
            [rw[0][l], rw[1][l]],
            il,
            (b11, b22),
        );
        v.bend[l] = bv.energy;
        // Twisting (zero for β = 0); dE/dm of both chains through m.
        let (et, dt) = twist::vertex(m_of[l], rt[l], il, beta);
        v.twist[l] = et;
        let tau = bv.dm + dt;
        // dE/dκb to the edge vectors, plus the twist's dependence on κb.
        let (il0, il1) = (e.il[l], e.il[l + 1]);
        let (p0, p1) = energy::kb_pullback((&t0, &t1), [il0, il1], &kb, inv_opc, &bv.gkb);
        let a0 = p0 + kb * (0.5 * tau * il0);
        let a1 = p1 + kb * (0.5 * tau * il1);
        let (es, de) = stretch::edge(e.len[l + 1], rest_len[l], ea);
        v.stretch[l] = es;
        for dd in 0..3 {
            v.a0[dd][l] = a0[dd];
            v.pend[dd][l + 1] = t1[dd] * de + a1[dd];
        }
        v.c0[l] = bv.c0 - tau;
        v.ctau[l + 1] = 0.0 + tau;
    }
    ok
}

/// The first failing edge of a chunk, by the scalar frame's checks.
#[cold]
fn rescan_edges(r: &RodInput, first: usize, cnt: usize) -> Fault {
    let np = 3 * (r.n + 1);
    for j in first..first + cnt {
        let p = &r.x[3 * j..3 * j + 6];
        let ev = V3::new(p[3] - p[0], p[4] - p[1], p[5] - p[2]);
        if let Err(f) =
            frame::EdgeFrame::new(&ev, r.rest_len[j], &r.src_t[j], &r.src_d1[j], r.x[np + j])
        {
            return Fault::Edge(j, f);
        }
    }
    // The lanes' and the scalar checks agree; this is not reached.
    Fault::Edge(first, frame::EdgeFault::ZeroLength(f64::NAN))
}

/// The first vertex of a chunk whose two edges fold back.
#[cold]
fn rescan_vertices(e: &Edges, first: usize, cnt: usize) -> Fault {
    for l in 0..cnt {
        let opc = 1.0 + get(&e.t, l).dot(&get(&e.t, l + 1));
        if opc.is_nan() || opc <= frame::FOLD_TOLERANCE {
            return Fault::Folded(first + l);
        }
    }
    Fault::Folded(first)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::stencil::StencilConsts;
    use crate::energy::stencil_chain::vertex_derivatives;
    use crate::{RodSpec, System};

    fn uniform(s: &mut u64) -> f64 {
        *s ^= *s << 13;
        *s ^= *s >> 7;
        *s ^= *s << 17;
        (*s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }

    /// Rods of 3 to 100 edges (chunks full, partial, one edge past a boundary),
    /// bent up to ~0.5 rad per vertex, θ up to ±40 rad, with and without rest
    /// curvature, rest twist, torsion and stretch stiffness; x moved off the
    /// sources so that the transport and the reference twist are not trivial.
    fn system() -> (System, Vec<f64>) {
        let mut s = 0x1234_5678_9abc_def1_u64;
        let mut sys = System::new();
        for (k, n) in [3usize, 31, 32, 33, 34, 65, 100].into_iter().enumerate() {
            let mut t = V3::new(1.0, 0.2, -0.1).normalize();
            let mut p = V3::zeros();
            let mut positions = vec![[0.0; 3]];
            for _ in 0..n {
                let w = V3::new(uniform(&mut s), uniform(&mut s), uniform(&mut s));
                t = (t + w * 0.25).normalize();
                p += t * 0.1;
                positions.push([p.x, p.y, p.z]);
            }
            let spec = RodSpec {
                positions,
                theta: (0..n)
                    .map(|j| 40.0 * uniform(&mut s) + 0.1 * j as f64)
                    .collect(),
                directors: (0..n)
                    .map(|_| [uniform(&mut s), uniform(&mut s), 1.0])
                    .collect(),
                rest_lengths: (0..n)
                    .map(|_| 0.1 * (1.0 + 0.1 * uniform(&mut s)))
                    .collect(),
                stiffness: Stiffness {
                    b11: 40.0,
                    b22: 0.3,
                    beta: if k == 2 { 0.0 } else { 0.5 },
                    stretch: if k % 2 == 0 { 200.0 } else { 0.0 },
                },
                rest_curvature: (k % 3 != 1).then(|| {
                    (1..n)
                        .map(|_| [0.3 * uniform(&mut s), 0.1, 0.2, -0.1])
                        .collect()
                }),
                rest_twist: (k % 2 == 1).then(|| (1..n).map(|_| 0.4 * uniform(&mut s)).collect()),
                vertex_loads: None,
                reference_twist: None,
            };
            sys.add_rod(spec).unwrap();
        }
        let mut x = sys.initial_x();
        for v in x.iter_mut() {
            *v += 0.02 * uniform(&mut s);
        }
        (sys, x)
    }

    /// Energy and gradient of every rod as sums over its vertices of the
    /// chain-rule stencil (libm's sin/cos, `frame::atan2`, the products of the
    /// two frames: other formulas than the pass's).
    fn stencil_sums(sys: &System, x: &[f64]) -> (f64, Vec<f64>) {
        let mut g = vec![0.0; x.len()];
        let mut energy = 0.0;
        let zero4 = [0.0; 4];
        for rod in &sys.rods {
            let (n, o) = (rod.n, rod.offset);
            let np = 3 * (n + 1);
            let xr = &x[o..o + np + n];
            let edge = |j: usize| rod.edge_rot(xr, j).unwrap();
            for i in 1..n {
                let c = StencilConsts {
                    rest_len: [rod.rest_len[i - 1], rod.rest_len[i]],
                    rest_curvature: rod.rest_curvature.as_ref().map_or(&zero4, |v| &v[i - 1]),
                    rest_twist: rod.rest_twist.as_ref().map_or(0.0, |v| v[i - 1]),
                    inv_lbar: rod.inv_lbar[i - 1],
                    twist_shift: 0.0,
                    stretch_first: i == 1,
                    stiffness: rod.stiffness,
                };
                let dth = x[o + np + i] - x[o + np + i - 1];
                let reference = rod.twist_ref[i - 1];
                let unwrap = |raw: f64| dth + frame::unwrap_near(raw - dth, reference);
                let d = vertex_derivatives(&edge(i - 1), &edge(i), unwrap, &c);
                energy += d.energy;
                for a in 0..3 {
                    g[o + 3 * (i - 1) + a] -= d.grad[a];
                    g[o + 3 * i + a] += d.grad[a] - d.grad[4 + a];
                    g[o + 3 * (i + 1) + a] += d.grad[4 + a];
                }
                g[o + np + i - 1] += d.grad[3];
                g[o + np + i] += d.grad[7];
            }
        }
        (energy, g)
    }

    #[test]
    fn pass_equals_the_chain_rule_stencils_to_round_off() {
        let (sys, x) = system();
        let mut g = vec![0.0; x.len()];
        let e = sys.energy_gradient(&x, &mut g).unwrap();
        let (e_ref, g_ref) = stencil_sums(&sys, &x);
        let scale = g_ref.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let worst = g
            .iter()
            .zip(&g_ref)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        eprintln!(
            "energy {:.3e} relative, gradient {:.3e} of its largest entry",
            (e.total - e_ref).abs() / e_ref,
            worst / scale
        );
        assert!(
            (e.total - e_ref).abs() <= 1e-13 * e_ref,
            "{} vs {e_ref}",
            e.total
        );
        assert!(
            worst <= 1e-12 * scale,
            "gradient off by {worst:e} (largest {scale:e})"
        );
        // The comparison sees a gradient entry off by a part in 10⁹.
        let mut h = g.clone();
        h[17] += 1e-9 * scale;
        assert!(h
            .iter()
            .zip(&g_ref)
            .any(|(a, b)| (a - b).abs() > 1e-12 * scale));
    }

    /// The AVX2 build and the baseline build give the same bits.
    #[test]
    fn baseline_and_dispatched_builds_agree_bitwise() {
        let (sys, x) = system();
        let mut sc = Scratch::new();
        for rod in &sys.rods {
            let input = rod.input(&x);
            let xr = input.x;
            let (mut ga, mut gb) = (vec![0.0; xr.len()], vec![0.0; xr.len()]);
            let a = rod_pass(&input, Some(&mut ga), &mut sc).ok().unwrap();
            let b = rod_terms(&input, Some(&mut gb), &mut sc).ok().unwrap();
            assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits));
            assert!(ga.iter().zip(&gb).all(|(p, q)| p.to_bits() == q.to_bits()));
        }
    }
}
