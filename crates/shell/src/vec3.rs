//! Plain `[S; 3]` arithmetic for the hot loops (S = f64, or a dual for
//! the Hessians). `#[inline(always)]` is
//! honoured at every optimisation level, so these are as fast as hand
//! written scalar code even in debug builds (nalgebra's generic operators
//! are not, which made the test suite slow).

use crate::mesh::V3;
use crate::real::Real;

/// A point or vector as a plain array.
pub type P3 = [f64; 3];

#[inline(always)]
pub fn sub<S: Real>(a: [S; 3], b: [S; 3]) -> [S; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline(always)]
pub fn add<S: Real>(a: [S; 3], b: [S; 3]) -> [S; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline(always)]
pub fn scale<S: Real>(a: [S; 3], s: S) -> [S; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}
/// a·s + b·t
#[inline(always)]
pub fn lin2<S: Real>(a: [S; 3], s: S, b: [S; 3], t: S) -> [S; 3] {
    [
        a[0] * s + b[0] * t,
        a[1] * s + b[1] * t,
        a[2] * s + b[2] * t,
    ]
}
#[inline(always)]
pub fn dot<S: Real>(a: [S; 3], b: [S; 3]) -> S {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline(always)]
pub fn cross<S: Real>(a: [S; 3], b: [S; 3]) -> [S; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
#[inline(always)]
pub fn norm2<S: Real>(a: [S; 3]) -> S {
    dot(a, a)
}
#[inline(always)]
pub fn norm<S: Real>(a: [S; 3]) -> S {
    dot(a, a).sqrt()
}
/// acc += a·s
#[inline(always)]
pub fn axpy<S: Real>(acc: &mut [S; 3], a: [S; 3], s: S) {
    acc[0] += a[0] * s;
    acc[1] += a[1] * s;
    acc[2] += a[2] * s;
}
/// The constant point p as S.
#[inline(always)]
pub fn cst3<S: Real>(p: P3) -> [S; 3] {
    [S::cst(p[0]), S::cst(p[1]), S::cst(p[2])]
}

/// Copies nalgebra vectors into plain arrays.
pub fn to_raw(x: &[V3], out: &mut Vec<P3>) {
    out.clear();
    out.extend(x.iter().map(|v| [v.x, v.y, v.z]));
}

/// Adds plain arrays into nalgebra vectors.
pub fn add_from_raw(g: &[P3], out: &mut [V3]) {
    for (o, v) in out.iter_mut().zip(g) {
        o.x += v[0];
        o.y += v[1];
        o.z += v[2];
    }
}
