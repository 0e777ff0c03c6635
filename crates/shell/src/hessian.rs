//! A fixed sparsity structure for the Hessian of the shell's potential over
//! all 3n coordinates, and element Hessians written into it.
//!
//! The structure is the lower triangle of the vertex graph's 3×3 blocks:
//! every pair of vertices that share an element (triangle, hinge, coupling,
//! contact pair) gets one block, computed once from the stencils. Values are
//! accumulated straight into the block's slots, so an assembly is one pass
//! over the elements with no triplets and no sort. Slots: an off-diagonal
//! block (i > j) holds its 9 entries row-major, (3i + r, 3j + c) at
//! base + 3r + c; a diagonal block its 6 lower entries, (3i + r, 3i + c),
//! c ≤ r, at base + r(r + 1)/2 + c.

use crate::error::ShellError;

/// Lower-triangular block structure of a 3n × 3n symmetric matrix.
#[derive(Debug, Clone)]
pub struct HessianStructure {
    n: usize,
    /// Row i's blocks are `cols[start[i]..start[i + 1]]` (sorted, ≤ i).
    start: Vec<usize>,
    cols: Vec<usize>,
    /// Slot of the block's first entry, parallel to `cols`.
    base: Vec<usize>,
    nnz: usize,
    /// The stencils the structure was built from, in order: their vertices
    /// (`stencil_ids[stencil_at[k]..stencil_at[k + 1]]`) and, for stencil k of
    /// K vertices, the slot of block (a, b) at
    /// `stencil_slots[slot_at[k] + K·a + b]` (usize::MAX where the loops skip
    /// it: the upper triangle, repeated vertices). [`HessianStructure::add_element_at`] adds an element with
    /// them instead of searching a row for each of its blocks.
    stencil_ids: Vec<usize>,
    stencil_at: Vec<usize>,
    stencil_slots: Vec<usize>,
    slot_at: Vec<usize>,
    /// Whether [`HessianStructure::add_element`] projects each element to
    /// positive semi-definite first (a projected-Newton matrix).
    project: bool,
}

impl HessianStructure {
    /// The structure of `n` vertices coupled within each stencil.
    pub fn new<'a>(
        n: usize,
        stencils: impl Iterator<Item = &'a [usize]>,
    ) -> Result<Self, ShellError> {
        let mut rows: Vec<Vec<usize>> = (0..n).map(|i| vec![i]).collect();
        let mut stencil_ids = Vec::new();
        let mut stencil_at = vec![0];
        for s in stencils {
            stencil_ids.extend_from_slice(s);
            stencil_at.push(stencil_ids.len());
            for &a in s {
                if a >= n {
                    return Err(ShellError::IndexOutOfRange { index: a, len: n });
                }
                for &b in s {
                    if b < a {
                        rows[a].push(b);
                    }
                }
            }
        }
        let mut start = Vec::with_capacity(n + 1);
        let mut cols = Vec::new();
        let mut base = Vec::new();
        let mut nnz = 0;
        start.push(0);
        for (i, mut r) in rows.into_iter().enumerate() {
            r.sort_unstable();
            r.dedup();
            for j in r {
                cols.push(j);
                base.push(nnz);
                nnz += if j == i { 6 } else { 9 };
            }
            start.push(cols.len());
        }
        let mut out = HessianStructure {
            n,
            start,
            cols,
            base,
            nnz,
            stencil_ids: Vec::new(),
            stencil_at: Vec::new(),
            stencil_slots: Vec::new(),
            slot_at: vec![0],
            project: false,
        };
        let mut stencil_slots = Vec::new();
        for k in 0..stencil_at.len() - 1 {
            let ids = &stencil_ids[stencil_at[k]..stencil_at[k + 1]];
            for (a, &i) in ids.iter().enumerate() {
                for (b, &j) in ids.iter().enumerate() {
                    let skip = i < j || (i == j && a != b);
                    // every block of a stencil is in the structure built from it
                    stencil_slots.push(if skip {
                        usize::MAX
                    } else {
                        out.block(i, j).unwrap_or(usize::MAX)
                    });
                }
            }
            out.slot_at.push(stencil_slots.len());
        }
        out.stencil_ids = stencil_ids;
        out.stencil_at = stencil_at;
        out.stencil_slots = stencil_slots;
        Ok(out)
    }

    /// Number of stencils the structure was built from.
    pub fn stencil_count(&self) -> usize {
        self.stencil_at.len() - 1
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.n
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.nnz
    }

    /// (row, column) of every slot, row ≥ column.
    pub fn entries(&self) -> (Vec<usize>, Vec<usize>) {
        let mut r = vec![0; self.nnz];
        let mut c = vec![0; self.nnz];
        for i in 0..self.n {
            for k in self.start[i]..self.start[i + 1] {
                let (j, b) = (self.cols[k], self.base[k]);
                for p in 0..3 {
                    for q in 0..3 {
                        let slot = if j == i {
                            if q > p {
                                continue;
                            }
                            b + p * (p + 1) / 2 + q
                        } else {
                            b + 3 * p + q
                        };
                        r[slot] = 3 * i + p;
                        c[slot] = 3 * j + q;
                    }
                }
            }
        }
        (r, c)
    }

    /// Slot of block (i, j), i ≥ j.
    #[inline]
    fn block(&self, i: usize, j: usize) -> Option<usize> {
        let row = &self.cols[self.start[i]..self.start[i + 1]];
        row.binary_search(&j)
            .ok()
            .map(|k| self.base[self.start[i] + k])
    }

    /// Whether every block of the stencil is in the structure.
    pub fn contains(&self, ids: &[usize]) -> bool {
        ids.iter()
            .all(|&a| a < self.n && ids.iter().all(|&b| b > a || self.block(a, b).is_some()))
    }

    /// Whether elements are projected to positive semi-definite as they are
    /// added ([`project_psd`]; default off: the exact Hessian).
    pub fn set_projection(&mut self, on: bool) {
        self.project = on;
    }

    /// Adds `scale` · h, the Hessian of an element over the points `ids`
    /// (N = 3K), into `values` (projected to positive semi-definite first
    /// with [`HessianStructure::set_projection`]); returns false (adding
    /// nothing) when a block is not in the structure.
    pub fn add_element<const K: usize, const N: usize>(
        &self,
        ids: &[usize; K],
        h: &[[f64; N]; N],
        scale: f64,
        values: &mut [f64],
    ) -> bool {
        self.add_element_at(usize::MAX, ids, h, scale, values)
    }

    /// [`HessianStructure::add_element`] of an element that may be stencil
    /// `hint` of those the structure was built from: where its vertices are
    /// that stencil's, its blocks' slots are read from the table built with the
    /// structure, else searched for (same sums either way).
    pub fn add_element_at<const K: usize, const N: usize>(
        &self,
        hint: usize,
        ids: &[usize; K],
        h: &[[f64; N]; N],
        scale: f64,
        values: &mut [f64],
    ) -> bool {
        if self.project {
            // the element's own contribution scale·h, whatever the sign of scale
            let mut p = h.map(|row| row.map(|v| v * scale));
            project_psd(&mut p);
            return self.scatter(hint, ids, &p, 1.0, values);
        }
        self.scatter(hint, ids, h, scale, values)
    }

    /// Block slots of stencil `hint` if its vertices are `ids`.
    #[inline]
    fn stencil_blocks<const K: usize>(&self, hint: usize, ids: &[usize; K]) -> Option<&[usize]> {
        if hint >= self.stencil_count() {
            return None;
        }
        let (a, b) = (self.stencil_at[hint], self.stencil_at[hint + 1]);
        if self.stencil_ids[a..b] != ids[..] {
            return None;
        }
        // built from these vertices, the table has every block the loops add
        Some(&self.stencil_slots[self.slot_at[hint]..self.slot_at[hint + 1]])
    }

    /// [`HessianStructure::add_element`] never projected: for the pieces of
    /// an element added block by block (the couplings), which are not
    /// element Hessians on their own.
    pub fn add_element_unprojected<const K: usize, const N: usize>(
        &self,
        ids: &[usize; K],
        h: &[[f64; N]; N],
        scale: f64,
        values: &mut [f64],
    ) -> bool {
        self.scatter(usize::MAX, ids, h, scale, values)
    }

    fn scatter<const K: usize, const N: usize>(
        &self,
        hint: usize,
        ids: &[usize; K],
        h: &[[f64; N]; N],
        scale: f64,
        values: &mut [f64],
    ) -> bool {
        let mut slots = [[usize::MAX; K]; K];
        if let Some(table) = self.stencil_blocks(hint, ids) {
            for a in 0..K {
                slots[a].copy_from_slice(&table[K * a..K * a + K]);
            }
        } else {
            for a in 0..K {
                for b in 0..K {
                    let (i, j) = (ids[a], ids[b]);
                    if i < j || (i == j && a != b) {
                        continue;
                    }
                    match self.block(i, j) {
                        Some(s) => slots[a][b] = s,
                        None => return false,
                    }
                }
            }
        }
        for a in 0..K {
            for b in 0..K {
                let s = slots[a][b];
                if s == usize::MAX {
                    continue;
                }
                let diagonal = ids[a] == ids[b];
                for p in 0..3 {
                    for q in 0..3 {
                        let v = scale * h[3 * a + p][3 * b + q];
                        if diagonal {
                            if q <= p {
                                values[s + p * (p + 1) / 2 + q] += v;
                            }
                        } else {
                            values[s + 3 * p + q] += v;
                        }
                    }
                }
            }
        }
        true
    }

    /// The matrix as dense rows (tests and small problems).
    pub fn to_dense(&self, values: &[f64]) -> Vec<Vec<f64>> {
        let m = 3 * self.n;
        let mut d = vec![vec![0.0; m]; m];
        let (r, c) = self.entries();
        for ((&i, &j), &v) in r.iter().zip(&c).zip(values) {
            d[i][j] += v;
            if i != j {
                d[j][i] += v;
            }
        }
        d
    }
}

/// The nearest positive semi-definite matrix (Frobenius norm) of a symmetric
/// element Hessian: its eigenvalues clamped at zero (nalgebra's symmetric
/// eigen-decomposition; an element is at most 12 × 12). A matrix that passes
/// [`nearly_positive`] is left exactly as it is.
pub fn project_psd<const N: usize>(h: &mut [[f64; N]; N]) {
    let total: f64 = h.iter().flatten().map(|x| x * x).sum();
    if total == 0.0 || !total.is_finite() || nearly_positive(h) {
        return;
    }
    let m = nalgebra::DMatrix::from_fn(N, N, |i, j| 0.5 * (h[i][j] + h[j][i]));
    let eig = m.symmetric_eigen();
    if eig.eigenvalues.iter().all(|&l| l >= 0.0) {
        return;
    }
    let q = &eig.eigenvectors;
    let lambda: Vec<f64> = eig.eigenvalues.iter().map(|l| l.max(0.0)).collect();
    for (i, row) in h.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..N).map(|k| q[(i, k)] * lambda[k] * q[(j, k)]).sum();
        }
    }
}

/// Whether a + 10⁻¹⁰·tr(|a|)·I has a Cholesky factorisation: a has no
/// eigenvalue below −10⁻¹⁰ tr (round-off of a positive semi-definite
/// element, e.g. a membrane's rigid modes), so it is kept as it is. Most
/// elements pass this ~N³/6-flop test and skip the eigen-decomposition.
#[allow(clippy::needless_range_loop)]
fn nearly_positive<const N: usize>(a: &[[f64; N]; N]) -> bool {
    let tr: f64 = (0..N).map(|i| a[i][i].abs()).sum();
    let eps = 1e-10 * tr;
    let mut l = [[0.0; N]; N];
    for j in 0..N {
        let mut d = a[j][j] + eps - (0..j).map(|k| l[j][k] * l[j][k]).sum::<f64>();
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        d = d.sqrt();
        l[j][j] = d;
        for i in j + 1..N {
            l[i][j] = (a[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>()) / d;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An element's slots from the structure's table (the right hint) and
    /// from searching its rows (no hint, or the hint of another stencil) are
    /// the same: the values added agree entry for entry.
    #[test]
    fn elements_add_the_same_with_their_stencils_slots_or_searched_ones() {
        let stencils: Vec<Vec<usize>> = vec![
            vec![4, 1, 7, 2],
            vec![0, 3, 5],
            vec![6, 2, 1, 0],
            vec![3, 3],
        ];
        let s = HessianStructure::new(8, stencils.iter().map(|v| &v[..])).unwrap();
        assert_eq!(s.stencil_count(), 4);
        let h: [[f64; 12]; 12] = std::array::from_fn(|i| {
            std::array::from_fn(|j| 1.0 + (i.min(j) * 13 + i.max(j)) as f64 * 0.37)
        });
        let ids = [6, 2, 1, 0];
        let add = |hint: usize| {
            let mut v = vec![0.0; s.nnz()];
            assert!(s.add_element_at(hint, &ids, &h, -2.5, &mut v));
            v
        };
        let searched = add(usize::MAX);
        assert!(searched.iter().any(|&v| v != 0.0));
        assert_eq!(add(2), searched);
        assert_eq!(add(0), searched); // stencil 0 has other vertices: searched
        assert_eq!(add(99), searched);
        // and they are the element's entries: the dense matrix holds −2.5 h
        let d = s.to_dense(&searched);
        for a in 0..4 {
            for b in 0..4 {
                for p in 0..3 {
                    for q in 0..3 {
                        let want = -2.5 * h[3 * a + p][3 * b + q];
                        assert_eq!(d[3 * ids[a] + p][3 * ids[b] + q], want);
                    }
                }
            }
        }
        // a repeated vertex (the coupling's [3, 3]) through its table too
        let hh: [[f64; 6]; 6] = std::array::from_fn(|i| std::array::from_fn(|j| (i + j) as f64));
        let mut x = vec![0.0; s.nnz()];
        let mut y = vec![0.0; s.nnz()];
        assert!(s.add_element_at(3, &[3, 3], &hh, 1.0, &mut x));
        assert!(s.add_element_at(usize::MAX, &[3, 3], &hh, 1.0, &mut y));
        assert_eq!(x, y);
        // a block outside the structure is refused either way
        let mut z = vec![0.0; s.nnz()];
        assert!(!s.add_element_at(1, &[0, 3, 7], &[[1.0; 9]; 9], 1.0, &mut z));
    }
}
