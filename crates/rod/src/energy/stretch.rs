//! Optional stretching energy E = ½ EA (|e|/|ē| − 1)² |ē| per edge, for
//! tests without edge-length constraints (the stages use constraints).

/// (energy, dE/d|e|) of one edge.
#[inline]
pub(crate) fn edge(len: f64, rest_len: f64, ea: f64) -> (f64, f64) {
    let strain = len / rest_len - 1.0;
    (0.5 * ea * strain * strain * rest_len, ea * strain)
}
