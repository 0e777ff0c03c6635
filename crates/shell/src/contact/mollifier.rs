//! Edge–edge mollifier (IPC, Li et al. 2020, §4.3): a factor that fades an
//! edge–edge contact term out as the two edges turn parallel.
//!
//! Why: the segment distance d(e_a, e_b) has a kink at parallel edges (the
//! closest points jump from one end to the other as the angle changes sign)
//! and its Hessian grows like 1/sin θ as they approach it (the closest
//! parameters s, t are ill-conditioned). A hard rule that leaves such pairs
//! out makes the contact energy jump where a pair crosses the rule's angle.
//! Multiplying the pair's energy f by
//!
//!   m(c) = −c²/ε² + 2c/ε for c < ε, 1 for c ≥ ε,  c = |e_a × e_b|²,
//!
//! instead makes it C¹ in the angle: m(0) = 0, m(ε) = 1, m'(ε) = 0, and
//! near parallel m ~ 2c/ε ~ sin²θ, which cancels the kink and the 1/sin θ of
//! ∇²d. Exactly parallel edges contribute nothing; the vertex–face pairs
//! hold them (an end of one edge is then as close as the edges are).
//!
//! ε = [`THRESHOLD_FACTOR`]·|e_a|²|e_b|² with the edges' *rest* lengths
//! ([`threshold`]), so it is fixed per pair and m < 1 exactly for
//! sin θ < √THRESHOLD_FACTOR ≈ 0.032 (1.8°) at rest lengths.
//!
//! Derivatives over the 12 coordinates (x_a0, x_a1, x_b0, x_b1), with
//! e_a = x_a1 − x_a0, e_b = x_b1 − x_b0 and c = |e_a|²|e_b|² − (e_a·e_b)²:
//!
//!   ∂c/∂e_a = 2|e_b|² e_a − 2(e_a·e_b) e_b,  ∂c/∂e_b likewise swapped,
//!   ∂²c/∂e_a² = 2|e_b|² I − 2 e_b e_bᵀ,
//!   ∂²c/∂e_a∂e_b = 4 e_a e_bᵀ − 2 e_b e_aᵀ − 2(e_a·e_b) I,
//!   ∇m = m'(c)∇c,  ∇²m = m''(c)∇c∇cᵀ + m'(c)∇²c,
//!
//! m' = 2(ε − c)/ε², m'' = −2/ε² (c < ε; zero beyond). [`product`] applies
//! the product rule to a mollified term m·f.

use crate::vec3::{cross, dot, scale, sub, P3};

/// ε = THRESHOLD_FACTOR·|e_a|²|e_b|² at rest (IPC's value): the mollifier
/// acts below sin θ = √10⁻³ ≈ 0.032.
pub const THRESHOLD_FACTOR: f64 = 1e-3;

/// ε of a pair from its rest positions (a₀, a₁, b₀, b₁) (m⁴).
pub fn threshold(rest: &[P3; 4]) -> f64 {
    let (a, b) = (sub(rest[1], rest[0]), sub(rest[3], rest[2]));
    THRESHOLD_FACTOR * dot(a, a) * dot(b, b)
}

/// c = |e_a × e_b|² (m⁴), from the cross product (the form
/// |e_a|²|e_b|² − (e_a·e_b)² cancels near parallel).
pub fn cross_squared(x: &[P3; 4]) -> f64 {
    let u = cross(sub(x[1], x[0]), sub(x[3], x[2]));
    dot(u, u)
}

/// (m, m', m'') at c for threshold ε > 0.
#[inline]
pub fn scalar(c: f64, eps: f64) -> (f64, f64, f64) {
    if c >= eps {
        return (1.0, 0.0, 0.0);
    }
    let r = c / eps;
    (r * (2.0 - r), 2.0 * (1.0 - r) / eps, -2.0 / (eps * eps))
}

/// m at `x`.
pub fn value(x: &[P3; 4], eps: f64) -> f64 {
    scalar(cross_squared(x), eps).0
}

/// c, ∇c and ∇²c over the 12 coordinates.
pub fn cross_derivatives(x: &[P3; 4]) -> (f64, [f64; 12], [[f64; 12]; 12]) {
    let (a, b) = (sub(x[1], x[0]), sub(x[3], x[2]));
    (cross_squared(x), cross_gradient(a, b), cross_hessian(a, b))
}

/// ∇c over the 12 coordinates.
fn cross_gradient(a: P3, b: P3) -> [f64; 12] {
    // 2|e_b|²e_a − 2(e_a·e_b)e_b = 2 e_b × (e_a × e_b), without cancellation
    let u = cross(a, b);
    let ga = scale(cross(b, u), 2.0);
    let gb = scale(cross(u, a), 2.0);
    std::array::from_fn(|i| {
        let k = i % 3;
        match i / 3 {
            0 => -ga[k],
            1 => ga[k],
            2 => -gb[k],
            _ => gb[k],
        }
    })
}

/// ∇²c over the 12 coordinates.
fn cross_hessian(a: P3, b: P3) -> [[f64; 12]; 12] {
    let (aa, bb, ab) = (dot(a, a), dot(b, b), dot(a, b));
    let delta = |i: usize, j: usize| if i == j { 1.0 } else { 0.0 };
    // 6 × 6 over (e_a, e_b)
    let he = |i: usize, j: usize| -> f64 {
        let (p, q) = (i % 3, j % 3);
        match (i / 3, j / 3) {
            (0, 0) => 2.0 * (bb * delta(p, q) - b[p] * b[q]),
            (1, 1) => 2.0 * (aa * delta(p, q) - a[p] * a[q]),
            (0, 1) => 4.0 * a[p] * b[q] - 2.0 * b[p] * a[q] - 2.0 * ab * delta(p, q),
            _ => 4.0 * b[p] * a[q] - 2.0 * a[p] * b[q] - 2.0 * ab * delta(p, q),
        }
    };
    // x_a0 = −e_a, x_a1 = +e_a, x_b0 = −e_b, x_b1 = +e_b
    let sign = |v: usize| if v.is_multiple_of(2) { -1.0 } else { 1.0 };
    std::array::from_fn(|i| {
        std::array::from_fn(|j| {
            let (vi, vj) = (i / 3, j / 3);
            sign(vi) * sign(vj) * he((vi / 2) * 3 + i % 3, (vj / 2) * 3 + j % 3)
        })
    })
}

/// m and ∇m at `x`.
pub fn gradient(x: &[P3; 4], eps: f64) -> (f64, [f64; 12]) {
    let (a, b) = (sub(x[1], x[0]), sub(x[3], x[2]));
    let (m, dm, _) = scalar(cross_squared(x), eps);
    if dm == 0.0 {
        return (m, [0.0; 12]);
    }
    (m, cross_gradient(a, b).map(|g| dm * g))
}

/// m, ∇m and ∇²m at `x` (zero derivatives for c ≥ ε).
pub fn hessian(x: &[P3; 4], eps: f64) -> (f64, [f64; 12], [[f64; 12]; 12]) {
    let (a, b) = (sub(x[1], x[0]), sub(x[3], x[2]));
    let (m, dm, ddm) = scalar(cross_squared(x), eps);
    if dm == 0.0 && ddm == 0.0 {
        return (m, [0.0; 12], [[0.0; 12]; 12]);
    }
    let gc = cross_gradient(a, b);
    let mut h = cross_hessian(a, b);
    for (i, row) in h.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = ddm * gc[i] * gc[j] + dm * *v;
        }
    }
    (m, gc.map(|g| dm * g), h)
}

/// Gradient of m·f by the product rule: m∇f + f∇m.
pub fn product_gradient(m: f64, gm: &[f64; 12], f: f64, gf: &[f64; 12]) -> [f64; 12] {
    std::array::from_fn(|i| m * gf[i] + f * gm[i])
}

/// Hessian of m·f by the product rule, m∇²f + ∇m∇fᵀ + ∇f∇mᵀ + f∇²m,
/// written over `hf` (∇²f on entry).
pub fn product(
    (m, gm, hm): (f64, &[f64; 12], &[[f64; 12]; 12]),
    f: f64,
    gf: &[f64; 12],
    hf: &mut [[f64; 12]; 12],
) {
    for (i, row) in hf.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = m * *v + gm[i] * gf[j] + gf[i] * gm[j] + f * hm[i][j];
        }
    }
}
