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
}

impl HessianStructure {
    /// The structure of `n` vertices coupled within each stencil.
    pub fn new<'a>(
        n: usize,
        stencils: impl Iterator<Item = &'a [usize]>,
    ) -> Result<Self, ShellError> {
        let mut rows: Vec<Vec<usize>> = (0..n).map(|i| vec![i]).collect();
        for s in stencils {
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
        Ok(HessianStructure {
            n,
            start,
            cols,
            base,
            nnz,
        })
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

    /// Adds `scale` · h, the Hessian of an element over the points `ids`
    /// (N = 3K), into `values`; returns false (adding nothing) when a block
    /// is not in the structure.
    pub fn add_element<const K: usize, const N: usize>(
        &self,
        ids: &[usize; K],
        h: &[[f64; N]; N],
        scale: f64,
        values: &mut [f64],
    ) -> bool {
        let mut slots = [[usize::MAX; K]; K];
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
