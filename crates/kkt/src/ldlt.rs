//! Up-looking simplicial `P A Pᵀ = L D Lᵀ` with the inertia of `D`.
//!
//! Written here rather than taken from faer's simplicial LDLᵀ: faer's dynamic
//! regularisation tests every pivot against one absolute ε, while the KKT
//! pivots legitimately span many decades (a constraint row's Schur pivot is
//! `−J²/(h + δₓ)` with δₓ up to 10⁸); the test here is relative to what was
//! summed into each pivot, which needs the row's accumulated magnitudes
//! inside the elimination loop. The elimination tree and column counts are
//! the classic ones (Liu; Davis, *Direct Methods for Sparse Linear Systems*,
//! §4), the row patterns come from walking that tree.

use crate::{ordering, KktError, BACKWARD_ERROR, MAX_REFINEMENT, ORDER_RETRIES, PIVOT_TOLERANCE};

const NONE: usize = usize::MAX;

/// Inertia of the last factorisation: pivots of each sign, and how many were
/// perturbed (counted in `positive`/`negative` by the sign they were given).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Inertia {
    pub positive: usize,
    pub negative: usize,
    pub perturbed: usize,
}

/// Symbolic analysis (once per pattern) and the numeric factor (per matrix).
#[derive(Debug)]
pub struct KktLdlt {
    n: usize,
    /// `fwd[k]`: the original row eliminated k-th.
    fwd: Vec<usize>,
    held_back: usize,
    /// `P A Pᵀ`'s upper triangle by columns (row ≤ column), and where each
    /// input entry lands in it.
    a_ptr: Vec<usize>,
    a_idx: Vec<usize>,
    a_val: Vec<f64>,
    target: Vec<usize>,
    /// Each input entry's row (for error messages).
    entry_row: Vec<usize>,
    /// The strictly lower `L` by columns (its pattern fixed by the analysis).
    l_ptr: Vec<usize>,
    l_idx: Vec<usize>,
    l_val: Vec<f64>,
    d: Vec<f64>,
    /// Row k of `L` by rows, ascending: its columns and where each entry sits
    /// in `l_idx`/`l_val`.
    row_start: Vec<usize>,
    row_col: Vec<usize>,
    row_pos: Vec<usize>,
    // Workspace.
    y: Vec<f64>,
    x: Vec<f64>,
    r: Vec<f64>,
    perturbed_rows: Vec<usize>,
    inertia: Option<Inertia>,
}

impl KktLdlt {
    /// Analyses the upper triangle given by compressed rows (0-based,
    /// columns ≥ row, strictly increasing in each row; a missing diagonal is
    /// a zero). `values` (the first matrix) decide which rows wait for a
    /// neighbour in the ordering.
    pub fn analyse(
        n: usize,
        row_ptr: &[usize],
        col_idx: &[usize],
        values: &[f64],
    ) -> Result<Self, KktError> {
        validate(n, row_ptr, col_idx)?;
        let nnz = col_idx.len();
        if values.len() != nnz {
            return Err(KktError::Length {
                what: "matrix values",
                expected: nnz,
                got: values.len(),
            });
        }
        // A trial factorisation of these values checks the order; where it
        // perturbed pivots, the weak rows there (the perturbed rows and their
        // neighbours) stop pairing and follow their last neighbour instead.
        let mut late = vec![false; n];
        let mut best: Option<(usize, Self)> = None;
        for _ in 0..=ORDER_RETRIES {
            let (fwd, held_back) = ordering::order(n, row_ptr, col_idx, values, &late)?;
            let mut trial = Self::with_order(n, row_ptr, col_idx, fwd, held_back);
            let perturbed = trial.factorize(values).map_or(0, |i| i.perturbed);
            let rows = std::mem::take(&mut trial.perturbed_rows);
            trial.inertia = None;
            if best.as_ref().is_none_or(|(p, _)| perturbed < *p) {
                best = Some((perturbed, trial));
            }
            let before = late.iter().filter(|&&l| l).count();
            for &r in &rows {
                late[r] = true;
                for &c in &col_idx[row_ptr[r]..row_ptr[r + 1]] {
                    late[c] = true;
                }
                for i in 0..r {
                    if col_idx[row_ptr[i]..row_ptr[i + 1]]
                        .binary_search(&r)
                        .is_ok()
                    {
                        late[i] = true;
                    }
                }
            }
            if perturbed == 0 || late.iter().filter(|&&l| l).count() == before {
                break;
            }
        }
        let (_, ldlt) = best.expect("at least one attempt");
        Ok(ldlt)
    }

    /// The structures for the order `fwd` of a validated pattern.
    fn with_order(
        n: usize,
        row_ptr: &[usize],
        col_idx: &[usize],
        fwd: Vec<usize>,
        held_back: usize,
    ) -> Self {
        let nnz = col_idx.len();
        let mut inv = vec![0usize; n];
        for (k, &old) in fwd.iter().enumerate() {
            inv[old] = k;
        }

        // P A Pᵀ, upper triangle by columns: entry (r, c) goes to column
        // max(inv r, inv c).
        let mut a_ptr = vec![0usize; n + 1];
        for r in 0..n {
            for &c in &col_idx[row_ptr[r]..row_ptr[r + 1]] {
                a_ptr[inv[r].max(inv[c]) + 1] += 1;
            }
        }
        for k in 0..n {
            a_ptr[k + 1] += a_ptr[k];
        }
        let mut next = a_ptr.clone();
        let mut a_idx = vec![0usize; nnz];
        let mut target = vec![0usize; nnz];
        let mut entry_row = vec![0usize; nnz];
        for r in 0..n {
            for p in row_ptr[r]..row_ptr[r + 1] {
                entry_row[p] = r;
                let (i, j) = (inv[r], inv[col_idx[p]]);
                let col = i.max(j);
                a_idx[next[col]] = i.min(j);
                target[p] = next[col];
                next[col] += 1;
            }
        }

        // Elimination tree and column counts of L.
        let mut parent = vec![NONE; n];
        let mut flag = vec![NONE; n];
        let mut l_len = vec![0usize; n];
        for k in 0..n {
            flag[k] = k;
            for &start in &a_idx[a_ptr[k]..a_ptr[k + 1]] {
                let mut i = start;
                while i < k && flag[i] != k {
                    if parent[i] == NONE {
                        parent[i] = k;
                    }
                    l_len[i] += 1;
                    flag[i] = k;
                    i = parent[i];
                }
            }
        }
        let mut l_ptr = vec![0usize; n + 1];
        for k in 0..n {
            l_ptr[k + 1] = l_ptr[k] + l_len[k];
        }
        let l_nnz = l_ptr[n];

        // Row patterns: row k of L is the union of the tree paths from the
        // entries of column k of the upper triangle up to k. Ascending order
        // is a valid elimination order for the up-looking solve.
        let mut next = l_ptr[..n].to_vec();
        let mut l_idx = vec![0usize; l_nnz];
        let mut row_start = vec![0usize; n + 1];
        let mut row_col = Vec::with_capacity(l_nnz);
        let mut row_pos = Vec::with_capacity(l_nnz);
        let mut reach = Vec::new();
        flag.fill(NONE);
        for k in 0..n {
            flag[k] = k;
            reach.clear();
            for &start in &a_idx[a_ptr[k]..a_ptr[k + 1]] {
                let mut i = start;
                while flag[i] != k {
                    reach.push(i);
                    flag[i] = k;
                    i = parent[i];
                }
            }
            reach.sort_unstable();
            for &i in &reach {
                row_col.push(i);
                row_pos.push(next[i]);
                l_idx[next[i]] = k;
                next[i] += 1;
            }
            row_start[k + 1] = row_col.len();
        }
        KktLdlt {
            n,
            fwd,
            held_back,
            a_ptr,
            a_idx,
            a_val: vec![0.0; nnz],
            target,
            entry_row,
            l_ptr,
            l_idx,
            l_val: vec![0.0; l_nnz],
            d: vec![0.0; n],
            row_start,
            row_col,
            row_pos,
            y: vec![0.0; n],
            x: vec![0.0; n],
            r: vec![0.0; n],
            perturbed_rows: Vec::new(),
            inertia: None,
        }
    }

    pub fn n(&self) -> usize {
        self.n
    }

    /// Entries of `L` below the diagonal.
    pub fn factor_nnz(&self) -> usize {
        self.l_ptr[self.n]
    }

    /// Rows the ordering held back until a neighbour was eliminated.
    pub fn held_back(&self) -> usize {
        self.held_back
    }

    /// The last factorisation's inertia (`None` before one, or after a failed one).
    pub fn inertia(&self) -> Option<Inertia> {
        self.inertia
    }

    /// The original rows whose pivots the last factorisation perturbed.
    pub fn perturbed_rows(&self) -> &[usize] {
        &self.perturbed_rows
    }

    /// Factorises the matrix with the analysed pattern and these values.
    pub fn factorize(&mut self, values: &[f64]) -> Result<Inertia, KktError> {
        self.inertia = None;
        self.perturbed_rows.clear();
        if values.len() != self.target.len() {
            return Err(KktError::Length {
                what: "matrix values",
                expected: self.target.len(),
                got: values.len(),
            });
        }
        // v·0 is 0 for every finite v and NaN for NaN and ±∞: one cheap
        // pass tells whether all are finite; among finite values a plain
        // comparison is `f64::max`.
        let probe: f64 = values.iter().map(|v| v * 0.0).sum();
        if probe != 0.0 {
            let p = values
                .iter()
                .position(|v| !v.is_finite())
                .expect("a non-finite value");
            return Err(KktError::NotFinite {
                row: self.entry_row[p],
            });
        }
        let a_max = values
            .iter()
            .fold(0.0f64, |m, v| if v.abs() > m { v.abs() } else { m });
        let a_val = &mut self.a_val[..];
        assert_eq!(a_val.len(), values.len());
        let ap = a_val.as_mut_ptr();
        for (&t, &v) in self.target.iter().zip(values) {
            debug_assert!(t < values.len());
            // SAFETY: `target` is a permutation of 0..nnz built by the
            // analysis, and a_val has nnz entries.
            unsafe { *ap.add(t) = v };
        }
        let floor = if a_max > 0.0 {
            PIVOT_TOLERANCE * a_max
        } else {
            PIVOT_TOLERANCE
        };

        let n = self.n;
        let mut inertia = Inertia {
            positive: 0,
            negative: 0,
            perturbed: 0,
        };
        let KktLdlt {
            fwd,
            a_ptr,
            a_idx,
            a_val,
            l_ptr,
            l_idx,
            l_val,
            d: pivots,
            row_start,
            row_col,
            row_pos,
            y,
            perturbed_rows,
            ..
        } = self;
        y.fill(0.0); // a failed factorisation may have left it dirty
        assert!(y.len() == n && pivots.len() == n && l_val.len() == l_idx.len());
        // The indices below come from the analysis (`with_order`): every row
        // in a_idx, row_col and l_idx is < n, every row_pos p satisfies
        // l_ptr[i] ≤ p < l_ptr[i + 1] ≤ l_val.len() for its column i. Hence
        // the unchecked accesses (y, pivots and L have n, n and l_nnz
        // entries, asserted above).
        let (yp, dp, lv) = (y.as_mut_ptr(), pivots.as_mut_ptr(), l_val.as_mut_ptr());
        for k in 0..n {
            for (&i, &a) in a_idx[a_ptr[k]..a_ptr[k + 1]]
                .iter()
                .zip(&a_val[a_ptr[k]..a_ptr[k + 1]])
            {
                debug_assert!(i < n);
                // SAFETY: see above.
                unsafe { *yp.add(i) += a };
            }
            let mut d = y[k];
            let mut magnitude = d.abs();
            y[k] = 0.0;
            for (&i, &pos) in row_col[row_start[k]..row_start[k + 1]]
                .iter()
                .zip(&row_pos[row_start[k]..row_start[k + 1]])
            {
                debug_assert!(i < k && l_ptr[i] <= pos && pos < l_ptr[i + 1]);
                // SAFETY: see above.
                unsafe {
                    let yi = *yp.add(i);
                    *yp.add(i) = 0.0;
                    let start = *l_ptr.get_unchecked(i);
                    let done = std::slice::from_raw_parts(lv.add(start), pos - start);
                    let rows = l_idx.get_unchecked(start..pos);
                    axpy_scatter(y, rows, done, yi);
                    let lki = yi / *dp.add(i);
                    d -= lki * yi;
                    magnitude += (lki * yi).abs();
                    *lv.add(pos) = lki;
                }
            }
            if !d.is_finite() {
                return Err(KktError::NotFinite { row: fwd[k] });
            }
            if d.abs() <= PIVOT_TOLERANCE * magnitude || d == 0.0 {
                let bound = if magnitude > 0.0 {
                    PIVOT_TOLERANCE * magnitude
                } else {
                    floor
                };
                d = if d < 0.0 { -bound } else { bound };
                inertia.perturbed += 1;
                perturbed_rows.push(fwd[k]);
            }
            if d > 0.0 {
                inertia.positive += 1;
            } else {
                inertia.negative += 1;
            }
            pivots[k] = d;
        }
        self.inertia = Some(inertia);
        Ok(inertia)
    }

    /// Solves `A x = b` for one right-hand side in place, refining against
    /// `A` until the componentwise backward error is at round-off
    /// ([`BACKWARD_ERROR`]) or stops halving, at most [`MAX_REFINEMENT`]
    /// steps; returns the steps taken.
    pub fn solve_in_place(&mut self, b: &mut [f64]) -> Result<usize, KktError> {
        self.inertia.ok_or(KktError::NotFactorized)?;
        if b.len() != self.n {
            return Err(KktError::Length {
                what: "right-hand side",
                expected: self.n,
                got: b.len(),
            });
        }
        let mut x = std::mem::take(&mut self.x);
        let mut r = std::mem::take(&mut self.r);
        for (k, &old) in self.fwd.iter().enumerate() {
            x[k] = b[old];
        }
        let rhs = x.clone();
        // The factorisation's scatter vector is free between factorisations.
        let mut scale = std::mem::take(&mut self.y);
        self.substitute(&mut x);
        let mut steps = 0;
        let mut last = f64::INFINITY;
        loop {
            let omega = self.residual(&rhs, &x, &mut r, &mut scale);
            if omega <= BACKWARD_ERROR || steps == MAX_REFINEMENT || omega > 0.5 * last {
                break;
            }
            last = omega;
            self.substitute(&mut r);
            for (xk, rk) in x.iter_mut().zip(&r) {
                *xk += rk;
            }
            steps += 1;
        }
        for (k, &old) in self.fwd.iter().enumerate() {
            b[old] = x[k];
        }
        self.x = x;
        self.r = r;
        self.y = scale;
        Ok(steps)
    }

    /// x ← (L D Lᵀ)⁻¹ x, in the permuted numbering.
    fn substitute(&self, x: &mut [f64]) {
        let n = self.n;
        assert!(x.len() == n && self.l_ptr.len() == n + 1);
        let column = |j: usize| {
            debug_assert!(j < n);
            // SAFETY: j < n, and l_ptr (n + 1 entries) is monotone up to
            // l_ptr[n] = l_idx.len() = l_val.len() (the analysis).
            unsafe {
                let range = *self.l_ptr.get_unchecked(j)..*self.l_ptr.get_unchecked(j + 1);
                (
                    self.l_idx.get_unchecked(range.clone()),
                    self.l_val.get_unchecked(range),
                )
            }
        };
        for j in 0..n {
            let (idx, val) = column(j);
            axpy_scatter(x, idx, val, x[j]);
        }
        for (xj, dj) in x.iter_mut().zip(&self.d) {
            *xj /= dj;
        }
        for j in (0..n).rev() {
            let (idx, val) = column(j);
            x[j] = dot_gather(x[j], x, idx, val);
        }
    }

    /// r ← rhs − P A Pᵀ x (the stored upper triangle, used symmetrically);
    /// returns the componentwise backward error max |r| / (|A| |x| + |rhs|).
    fn residual(&self, rhs: &[f64], x: &[f64], r: &mut [f64], scale: &mut [f64]) -> f64 {
        for (s, b) in scale.iter_mut().zip(rhs) {
            *s = b.abs();
        }
        r.copy_from_slice(rhs);
        let n = self.n;
        assert!(x.len() == n && r.len() == n && scale.len() == n);
        let (rp, sp) = (r.as_mut_ptr(), scale.as_mut_ptr());
        for j in 0..n {
            let xj = x[j];
            // SAFETY: j < n, and every index in `a_idx` is a row < n written
            // by the analysis; x, r and scale have n entries.
            let (mut rj, mut sj) = unsafe { (*rp.add(j), *sp.add(j)) };
            let range = self.a_ptr[j]..self.a_ptr[j + 1];
            for (&i, &a) in self.a_idx[range.clone()].iter().zip(&self.a_val[range]) {
                debug_assert!(i < n);
                if i == j {
                    rj -= a * xj;
                    sj += (a * xj).abs();
                } else {
                    unsafe {
                        let xi = *x.get_unchecked(i);
                        *rp.add(i) -= a * xj;
                        *sp.add(i) += (a * xj).abs();
                        rj -= a * xi;
                        sj += (a * xi).abs();
                    }
                }
            }
            unsafe {
                *rp.add(j) = rj;
                *sp.add(j) = sj;
            }
        }
        r.iter()
            .zip(scale.iter())
            .map(|(ri, si)| if *si > 0.0 { ri.abs() / si } else { ri.abs() })
            .fold(0.0, f64::max)
    }
}

/// `y[idx[p]] −= val[p] · s` for every p: the inner loop of the
/// factorisation and of the forward substitution (each index once, so the
/// order of the updates does not matter), four at a time and without bounds
/// checks on `y`.
#[inline(always)]
fn axpy_scatter(y: &mut [f64], idx: &[usize], val: &[f64], s: f64) {
    debug_assert_eq!(idx.len(), val.len());
    let n = y.len();
    let yp = y.as_mut_ptr();
    let mut quads_i = idx.chunks_exact(4);
    let mut quads_v = val.chunks_exact(4);
    for (i, v) in (&mut quads_i).zip(&mut quads_v) {
        debug_assert!(i.iter().all(|&i| i < n));
        // SAFETY: every index in `l_idx` is a row < n written by the
        // analysis (`with_order`), and y has n entries.
        unsafe {
            *yp.add(i[0]) -= v[0] * s;
            *yp.add(i[1]) -= v[1] * s;
            *yp.add(i[2]) -= v[2] * s;
            *yp.add(i[3]) -= v[3] * s;
        }
    }
    for (&i, &v) in quads_i.remainder().iter().zip(quads_v.remainder()) {
        debug_assert!(i < n);
        // SAFETY: as above.
        unsafe { *yp.add(i) -= v * s };
    }
}

/// `acc − Σ_p val[p] · x[idx[p]]`, subtracted in order (the backward
/// substitution's dot product), without bounds checks on `x`.
#[inline(always)]
fn dot_gather(mut acc: f64, x: &[f64], idx: &[usize], val: &[f64]) -> f64 {
    debug_assert_eq!(idx.len(), val.len());
    let n = x.len();
    let xp = x.as_ptr();
    let mut quads_i = idx.chunks_exact(4);
    let mut quads_v = val.chunks_exact(4);
    for (i, v) in (&mut quads_i).zip(&mut quads_v) {
        debug_assert!(i.iter().all(|&i| i < n));
        // SAFETY: as in `axpy_scatter`.
        unsafe {
            acc -= v[0] * *xp.add(i[0]);
            acc -= v[1] * *xp.add(i[1]);
            acc -= v[2] * *xp.add(i[2]);
            acc -= v[3] * *xp.add(i[3]);
        }
    }
    for (&i, &v) in quads_i.remainder().iter().zip(quads_v.remainder()) {
        debug_assert!(i < n);
        // SAFETY: as in `axpy_scatter`.
        acc -= v * unsafe { *xp.add(i) };
    }
    acc
}

/// The upper triangle by compressed rows: monotone pointers, columns in
/// `row..n`, strictly increasing within a row.
fn validate(n: usize, row_ptr: &[usize], col_idx: &[usize]) -> Result<(), KktError> {
    if row_ptr.len() != n + 1 {
        return Err(KktError::Length {
            what: "row pointers",
            expected: n + 1,
            got: row_ptr.len(),
        });
    }
    if row_ptr[0] != 0 || row_ptr[n] != col_idx.len() {
        return Err(KktError::Pattern(format!(
            "row pointers run from {} to {}, the columns are {}",
            row_ptr[0],
            row_ptr[n],
            col_idx.len()
        )));
    }
    for r in 0..n {
        if row_ptr[r + 1] < row_ptr[r] {
            return Err(KktError::Pattern(format!(
                "row pointer {} decreases",
                r + 1
            )));
        }
        let mut last: Option<usize> = None;
        for &c in &col_idx[row_ptr[r]..row_ptr[r + 1]] {
            if c < r || c >= n {
                return Err(KktError::Pattern(format!(
                    "row {r} has column {c}, outside {r}..{n}"
                )));
            }
            if last.is_some_and(|l| c <= l) {
                return Err(KktError::Pattern(format!(
                    "row {r}: columns not strictly increasing at {c}"
                )));
            }
            last = Some(c);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{axpy_scatter, dot_gather};

    /// The unrolled, unchecked loops give bit for bit what the plain loops
    /// give, for every remainder of four (the tail path), none to two
    /// groups of four, and an empty column.
    #[test]
    fn unrolled_loops_equal_the_plain_ones_bit_for_bit() {
        let y0: Vec<f64> = (0..11).map(|i| (i as f64 * 0.7).sin()).collect();
        for len in 0..11 {
            let idx: Vec<usize> = (0..len).map(|p| (p * 7 + 2) % 11).collect();
            let val: Vec<f64> = (0..len).map(|p| 1.0 / (p as f64 + 1.3)).collect();
            let s = -0.37;
            let mut fast = y0.clone();
            axpy_scatter(&mut fast, &idx, &val, s);
            let mut plain = y0.clone();
            for (&i, &v) in idx.iter().zip(&val) {
                plain[i] -= v * s;
            }
            assert_eq!(fast, plain, "axpy, length {len}");
            let mut acc = 0.25;
            for (&i, &v) in idx.iter().zip(&val) {
                acc -= v * y0[i];
            }
            assert_eq!(dot_gather(0.25, &y0, &idx, &val).to_bits(), acc.to_bits());
            // A wrong sign would show.
            if len > 0 {
                assert_ne!(dot_gather(-0.25, &y0, &idx, &val), acc);
            }
        }
    }
}
