//! Optional stretching energy E = ½ EA (|e|/|ē| − 1)² |ē| per edge, for
//! tests without edge-length constraints (the stages use constraints).

/// (energy, dE/d|e|) of one edge.
#[inline]
pub(crate) fn edge(len: f64, rest_len: f64, ea: f64) -> (f64, f64) {
    let strain = len / rest_len - 1.0;
    (0.5 * ea * strain * strain * rest_len, ea * strain)
}

/// d²E/d|e|² of one edge.
#[inline]
pub(crate) fn edge_second(rest_len: f64, ea: f64) -> f64 {
    ea / rest_len
}

/// Energy of one edge for any [`Real`](crate::hyperdual::Real), from its length.
#[inline(always)]
pub(crate) fn edge_generic<T: crate::hyperdual::Real>(len: T, rest_len: f64, ea: f64) -> T {
    let strain = len.scale(1.0 / rest_len) - T::cst(1.0);
    (strain * strain).scale(0.5 * ea * rest_len)
}
