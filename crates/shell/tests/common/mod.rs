//! Shared helpers of the integration tests.
#![allow(dead_code)]

use rand::{Rng, SeedableRng};
use shell::contact::edge_edge::{distance_gradient, segment_distance};
use shell::{RodStrip, ShellMesh, StripOptions, V3};

pub type Rng64 = rand::rngs::StdRng;

pub fn rng(seed: u64) -> Rng64 {
    Rng64::seed_from_u64(seed)
}

/// Straight rod along x from (x0, y0, z0), `n` edges of total length `l`,
/// m1 = +y.
pub fn straight_rod(n: usize, l: f64, origin: V3) -> (Vec<V3>, Vec<V3>) {
    let x = (0..=n)
        .map(|i| origin + V3::new(l * i as f64 / n as f64, 0.0, 0.0))
        .collect();
    let m1 = vec![V3::new(0.0, 1.0, 0.0); n];
    (x, m1)
}

/// A small strip panel (straight, flat at its rest state).
pub fn small_strip(n: usize, l: f64, w: f64, rows: usize) -> ShellMesh {
    let (x, m1) = straight_rod(n, l, V3::zeros());
    rod_strip(&x, &m1, w, rows)
}

/// A strip panel of width `w` with at least `rows` rows meshed from a rod
/// (centreline `x`, width directions `m1` per edge).
pub fn rod_strip(x: &[V3], m1: &[V3], w: f64, rows: usize) -> ShellMesh {
    rod_strip_anchored(x, m1, w, rows, &[])
}

/// [`rod_strip`] with the rod vertices `anchors` as mesh vertices.
pub fn rod_strip_anchored(
    x: &[V3],
    m1: &[V3],
    w: f64,
    rows: usize,
    anchors: &[usize],
) -> ShellMesh {
    let mut mesh = ShellMesh::new();
    mesh.add_strip(
        RodStrip {
            centreline: x,
            m1,
            width: w,
        },
        &StripOptions {
            min_rows: rows,
            anchors: anchors.to_vec(),
            ..Default::default()
        },
    )
    .expect("strip");
    mesh
}

/// Smoothly bent and twisted positions of a flat rest mesh (x along the
/// panel, y across), plus random noise of amplitude `noise`.
pub fn deform(rest: &[V3], rng: &mut Rng64, bend: f64, twist: f64, noise: f64) -> Vec<V3> {
    rest.iter()
        .map(|p| {
            let (s, u) = (p.x, p.y);
            // twist about the x axis by angle twist*s, then bend in the xz plane.
            let phi = twist * s;
            let (y, z) = (u * phi.cos(), u * phi.sin());
            let (xx, zz) = if bend.abs() > 1e-12 {
                let r = 1.0 / bend;
                ((r - z) * (s / r).sin(), r - (r - z) * (s / r).cos())
            } else {
                (s, z)
            };
            V3::new(
                xx + noise * rng.gen_range(-1.0..1.0),
                y + noise * rng.gen_range(-1.0..1.0),
                zz + noise * rng.gen_range(-1.0..1.0),
            )
        })
        .collect()
}

/// Best relative error over a sweep of central-difference steps between
/// the analytic gradient `g` and the FD gradient of `e` at `x`. The error
/// is ‖g_fd − g‖ / ‖g‖ over all components.
pub fn fd_gradient_error(x: &[V3], g: &[V3], e: &dyn Fn(&[V3]) -> f64, scale: f64) -> f64 {
    let gnorm = g.iter().map(|v| v.norm_squared()).sum::<f64>().sqrt();
    assert!(gnorm > 0.0, "zero gradient: nothing to check");
    let mut best = f64::INFINITY;
    for k in 2..9 {
        let h = scale * 10f64.powi(-k);
        let mut xp = x.to_vec();
        let mut err2 = 0.0;
        for i in 0..x.len() {
            for d in 0..3 {
                let orig = xp[i][d];
                xp[i][d] = orig + h;
                let ep = e(&xp);
                xp[i][d] = orig - h;
                let em = e(&xp);
                xp[i][d] = orig;
                let fd = (ep - em) / (2.0 * h);
                err2 += (fd - g[i][d]).powi(2);
            }
        }
        best = best.min(err2.sqrt() / gnorm);
    }
    best
}

/// Random points.
pub fn random_v3(rng: &mut Rng64, s: f64) -> V3 {
    V3::new(
        rng.gen_range(-s..s),
        rng.gen_range(-s..s),
        rng.gen_range(-s..s),
    )
}

/// Flat equilateral lattice of `nx` × `ny` vertices with edge `h` in the
/// plane z = 0, rotated in-plane by `angle`; returns (positions, triangles).
pub fn equilateral_lattice(nx: usize, ny: usize, h: f64, angle: f64) -> (Vec<V3>, Vec<[usize; 3]>) {
    let (c, s) = (angle.cos(), angle.sin());
    let mut pts = Vec::with_capacity(nx * ny);
    for j in 0..ny {
        for i in 0..nx {
            let x = i as f64 * h + if j % 2 == 1 { h / 2.0 } else { 0.0 };
            let y = j as f64 * h * 3f64.sqrt() / 2.0;
            pts.push(V3::new(c * x - s * y, s * x + c * y, 0.0));
        }
    }
    let id = |i: usize, j: usize| j * nx + i;
    let mut tris = Vec::new();
    for j in 0..ny - 1 {
        for i in 0..nx - 1 {
            if j % 2 == 0 {
                tris.push([id(i, j), id(i + 1, j), id(i, j + 1)]);
                tris.push([id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)]);
            } else {
                tris.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
                tris.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            }
        }
    }
    (pts, tris)
}

/// Rolls flat points isometrically onto the cylinder of radius `r` whose
/// axis is parallel to y: x ↦ arc length around the axis.
pub fn roll(p: &[V3], r: f64) -> Vec<V3> {
    p.iter()
        .map(|q| V3::new(r * (q.x / r).sin(), q.y, r * (1.0 - (q.x / r).cos())))
        .collect()
}

/// Relative errors of ∇d (against differences of d) and of `h` (against
/// differences of ∇d), best over steps 10⁻³…10⁻⁷.
pub fn edge_edge_fd_errors(x: &[[f64; 3]; 4], h: &[[f64; 12]; 12]) -> (f64, f64) {
    let grad = |x: &[[f64; 3]; 4]| {
        let g = distance_gradient(x).unwrap().1;
        std::array::from_fn(|i| g[i / 3][i % 3])
    };
    stencil_fd_errors(&segment_distance, &grad, x, h, 3..8)
}

/// Relative errors of `grad` (against central differences of `f`) and of `h`
/// (against central differences of `grad`) for a function of four points, best
/// over the steps 10⁻ᵏ, k in `exponents`.
pub fn stencil_fd_errors(
    f: &dyn Fn(&[[f64; 3]; 4]) -> f64,
    grad: &dyn Fn(&[[f64; 3]; 4]) -> [f64; 12],
    x: &[[f64; 3]; 4],
    h: &[[f64; 12]; 12],
    exponents: std::ops::Range<i32>,
) -> (f64, f64) {
    let g = grad(x);
    let gn: f64 = g.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-12);
    let hn: f64 = h
        .iter()
        .flatten()
        .map(|v| v * v)
        .sum::<f64>()
        .sqrt()
        .max(1e-12);
    let (mut eg, mut eh) = (f64::INFINITY, f64::INFINITY);
    for k in exponents {
        let step = 10f64.powi(-k);
        let (mut sg, mut sh) = (0.0, 0.0);
        for j in 0..12 {
            let (mut xp, mut xm) = (*x, *x);
            xp[j / 3][j % 3] += step;
            xm[j / 3][j % 3] -= step;
            sg += ((f(&xp) - f(&xm)) / (2.0 * step) - g[j]).powi(2);
            let (gp, gm) = (grad(&xp), grad(&xm));
            for i in 0..12 {
                sh += ((gp[i] - gm[i]) / (2.0 * step) - h[i][j]).powi(2);
            }
        }
        eg = eg.min(sg.sqrt() / gn);
        eh = eh.min(sh.sqrt() / hn);
    }
    (eg, eh)
}

/// Asserts that every vertex from `first_b` on (panel B) above the plan footprint of
/// the triangles before it (panel A) lies above A there; returns how many were over A.
pub fn assert_b_over_a(x: &[V3], tris: &[[usize; 3]], first_b: usize) -> usize {
    let mut checked = 0;
    for (vb, p) in x.iter().enumerate().skip(first_b) {
        for t in tris.iter().filter(|t| t[0] < first_b) {
            let (a, b, c) = (x[t[0]], x[t[1]], x[t[2]]);
            // barycentric in xy
            let det = (b.x - a.x) * (c.y - a.y) - (c.x - a.x) * (b.y - a.y);
            let l1 = ((p.x - a.x) * (c.y - a.y) - (c.x - a.x) * (p.y - a.y)) / det;
            let l2 = ((b.x - a.x) * (p.y - a.y) - (p.x - a.x) * (b.y - a.y)) / det;
            if l1 >= 0.0 && l2 >= 0.0 && l1 + l2 <= 1.0 {
                let z = a.z + l1 * (b.z - a.z) + l2 * (c.z - a.z);
                assert!(p.z > z, "B vertex {vb} at z {} below A ({z})", p.z);
                checked += 1;
                break;
            }
        }
    }
    checked
}
