//! The exact Hessian of the Lagrangian σ·E + Σ λᵣ gᵣ, lower triangle, with a
//! sparsity structure fixed when rods and constraint rows are added.
//!
//! Energy: each interior vertex's bending, twisting (and stretching) energy
//! is a function of its two edges' (e, θ); its 8×8 Hessian comes from the
//! chain rule through the edges' frame products
//! (`energy::stencil_chain`, through each edge's rigid turn; the 8-variable
//! second-order duals of [`crate::hyperdual`] are its test oracle) and is
//! mapped onto the 11 variables x_{i−1}, x_i, x_{i+1}, θ_{i−1}, θ_i. Vertex loads are linear
//! (no Hessian). Constraints: each family emits its own entries
//! ([`crate::constraints`]).

use std::collections::HashMap;

use crate::energy::stencil::StencilConsts;
use crate::energy::stencil_chain::vertex_derivatives;
use crate::frame;
use crate::hyperdual::D2;
use crate::system::edge_error;
use crate::{RodError, System};

/// Stencil variables (9 positions, 2 angles) → packed lower-triangle size.
const S: usize = 11;
const SP: usize = S * (S + 1) / 2;

#[derive(Clone, Debug, Default)]
pub(crate) struct Pattern {
    rows: Vec<usize>,
    cols: Vec<usize>,
    lookup: HashMap<(usize, usize), usize>,
    /// Per rod, per interior vertex i (1..n): entry index of each packed
    /// local pair of the 11 stencil variables.
    stencils: Vec<Vec<[u32; SP]>>,
    /// Constraint entries (in emission order of all items) → entry index.
    item_map: Vec<usize>,
    /// Per clamp: entry index of each packed pair of its 7 variables
    /// (x_a, x_{a+1}, θ_a of the clamped edge a).
    clamps: Vec<[u32; CP]>,
    /// Entries from here on were created by constraint items ...
    item_start: usize,
    /// ... unless a rod or clamp registered after them (then clearing the
    /// items rebuilds the pattern).
    mixed: bool,
}

/// Clamp variables (6 positions, 1 angle) → packed lower-triangle size.
const C: usize = 7;
const CP: usize = C * (C + 1) / 2;

impl Pattern {
    fn index(&mut self, i: usize, j: usize) -> usize {
        let key = if i >= j { (i, j) } else { (j, i) };
        let n = self.rows.len();
        *self.lookup.entry(key).or_insert_with(|| {
            self.rows.push(key.0);
            self.cols.push(key.1);
            n
        })
    }
}

/// Each stencil variable as a combination of the local (e⁰, θ⁰, e¹, θ¹):
/// ∂/∂x_{i−1} = −∂/∂e⁰, ∂/∂x_i = ∂/∂e⁰ − ∂/∂e¹, ∂/∂x_{i+1} = ∂/∂e¹.
/// Inverted: the stencil variables each local one enters, with their weights.
#[cfg(test)]
fn stencil_uses(p: usize) -> [(usize, f64); 2] {
    match p {
        0..=2 => [(p, -1.0), (p + 3, 1.0)],
        3 => [(9, 1.0), (9, 0.0)],
        4..=6 => [(p - 1, -1.0), (p + 2, 1.0)],
        _ => [(10, 1.0), (10, 0.0)],
    }
}

/// The congruence of `stencil_map` (the tests' table) written out block by block (no table,
/// no index loads): with A = H(e⁰, e⁰), B = H(e¹, e⁰), D = H(e¹, e¹) the position
/// blocks are A; B − A; A − B − Bᵀ + D; −B; B − D; D, and each angle's row
/// against (x_{i−1}, x_i, x_{i+1}) is (−u, u − v, v) for its (e⁰, e¹) parts (u, v).
#[inline(always)]
fn to_stencil(h: &[f64; 36]) -> [f64; SP] {
    let l = |i: usize, j: usize| {
        if i >= j {
            h[i * (i + 1) / 2 + j]
        } else {
            h[j * (j + 1) / 2 + i]
        }
    };
    // local indices of e⁰ and e¹'s components; θ⁰ = 3, θ¹ = 7
    let (e0, e1) = ([0, 1, 2], [4, 5, 6]);
    let mut s = [0.0; SP];
    let mut put = |a: usize, b: usize, v: f64| s[a * (a + 1) / 2 + b] = v;
    for r in 0..3 {
        for c in 0..3 {
            let (a, b, bt, d) = (
                l(e0[r], e0[c]),
                l(e1[r], e0[c]),
                l(e1[c], e0[r]),
                l(e1[r], e1[c]),
            );
            if c <= r {
                put(r, c, a);
                put(3 + r, 3 + c, a - b - bt + d);
                put(6 + r, 6 + c, d);
            }
            put(3 + r, c, b - a);
            put(6 + r, c, -b);
            put(6 + r, 3 + c, b - d);
        }
    }
    for (row, th) in [(9, 3), (10, 7)] {
        for c in 0..3 {
            let (u, v) = (l(th, e0[c]), l(th, e1[c]));
            put(row, c, -u);
            put(row, 3 + c, u - v);
            put(row, 6 + c, v);
        }
    }
    put(9, 9, l(3, 3));
    put(10, 9, l(7, 3));
    put(10, 10, l(7, 7));
    s
}

/// The map of the local packed 8×8 Hessian onto the packed 11×11 stencil
/// one, H_s = T H Tᵀ with T's ±1 entries, as (local entry, stencil entry,
/// weight) triples: the reference [`to_stencil`] is tested against.
#[cfg(test)]
fn stencil_map() -> Vec<(u8, u8, f64)> {
    let mut map = Vec::new();
    for p in 0..8 {
        for q in 0..8 {
            let k = if p >= q {
                p * (p + 1) / 2 + q
            } else {
                q * (q + 1) / 2 + p
            };
            for &(a, wa) in &stencil_uses(p) {
                for &(b, wb) in &stencil_uses(q) {
                    // Each ordered (p, q) once, into the lower stencil triangle only.
                    if wa != 0.0 && wb != 0.0 && a >= b {
                        map.push((k as u8, (a * (a + 1) / 2 + b) as u8, wa * wb));
                    }
                }
            }
        }
    }
    map
}

impl System {
    /// The whole pattern from scratch: rods, clamps, constraint items.
    pub(crate) fn rebuild_hessian_pattern(&mut self) {
        self.hess = Pattern::default();
        for r in 0..self.rods.len() {
            self.register_rod_hessian(r);
        }
        for k in 0..self.clamps.len() {
            self.register_clamp_hessian(k);
        }
        let items = std::mem::take(&mut self.items);
        for item in &items {
            self.register_item_hessian(item);
        }
        self.items = items;
    }

    /// Drops the constraint items' entries (all items were removed): the
    /// entries they created are the pattern's tail unless a rod or clamp was
    /// registered after them, which needs a rebuild.
    pub(crate) fn clear_item_hessian(&mut self) {
        debug_assert!(self.items.is_empty());
        if self.hess.item_map.is_empty() {
            return; // no item created an entry (item_start is stale)
        }
        if self.hess.mixed {
            self.rebuild_hessian_pattern();
            return;
        }
        let p = &mut self.hess;
        for k in p.item_start..p.rows.len() {
            p.lookup.remove(&(p.rows[k], p.cols[k]));
        }
        p.rows.truncate(p.item_start);
        p.cols.truncate(p.item_start);
        p.item_map.clear();
    }

    /// Marks a rod's or clamp's entries registered after constraint items.
    fn note_non_item(&mut self) {
        if !self.hess.item_map.is_empty() {
            self.hess.mixed = true;
        }
    }

    /// Adds rod `r`'s stencil entries (the rods before it registered already).
    pub(crate) fn register_rod_hessian(&mut self, r: usize) {
        debug_assert_eq!(self.hess.stencils.len(), r);
        self.note_non_item();
        let (n, offset) = (self.rods[r].n, self.rods[r].offset);
        let np = 3 * (n + 1);
        let mut per = Vec::with_capacity(n.saturating_sub(1));
        for i in 1..n {
            let glob: [usize; S] = std::array::from_fn(|a| match a {
                0..=8 => offset + 3 * (i - 1) + a,
                9 => offset + np + i - 1,
                _ => offset + np + i,
            });
            let mut idx = [0u32; SP];
            let mut k = 0;
            for a in 0..S {
                for b in 0..=a {
                    idx[k] = self.hess.index(glob[a], glob[b]) as u32;
                    k += 1;
                }
            }
            per.push(idx);
        }
        self.hess.stencils.push(per);
    }

    /// Adds clamp `k`'s entries (the clamps before it registered already):
    /// a new clamp extends the pattern instead of rebuilding it.
    pub(crate) fn register_clamp_hessian(&mut self, k: usize) {
        debug_assert_eq!(self.hess.clamps.len(), k);
        self.note_non_item();
        let c = &self.clamps[k];
        let j = self.clamp_edge(k);
        let (pa, th) = (self.position_index(c.rod, j), self.theta_index(c.rod, j));
        let glob: [usize; C] = std::array::from_fn(|a| if a < 6 { pa + a } else { th });
        let mut idx = [0u32; CP];
        let mut q = 0;
        for a in 0..C {
            for b in 0..=a {
                idx[q] = self.hess.index(glob[a], glob[b]) as u32;
                q += 1;
            }
        }
        self.hess.clamps.push(idx);
    }

    pub(crate) fn register_item_hessian(&mut self, item: &crate::constraints::Item) {
        let mut raw = Vec::new();
        item.hess_cols(self, &mut |i, j| raw.push((i, j)));
        if self.hess.item_map.is_empty() {
            self.hess.item_start = self.hess.rows.len();
        }
        for (i, j) in raw {
            let k = self.hess.index(i, j);
            self.hess.item_map.push(k);
        }
    }

    /// (rows, cols) of the Lagrangian Hessian's lower triangle (row ≥ col);
    /// fixed once the rods and constraint rows are added.
    pub fn hessian_structure(&self) -> (Vec<usize>, Vec<usize>) {
        (self.hess.rows.clone(), self.hess.cols.clone())
    }

    /// Number of Hessian nonzeros (lower triangle).
    pub fn hessian_nnz(&self) -> usize {
        self.hess.rows.len()
    }

    /// Values of the Hessian of `obj_factor`·E + Σ λᵣ gᵣ at x, in the order of
    /// [`hessian_structure`](Self::hessian_structure).
    pub fn hessian_values(
        &self,
        x: &[f64],
        obj_factor: f64,
        multipliers: &[f64],
        out: &mut [f64],
    ) -> Result<(), RodError> {
        self.check_x(x)?;
        if multipliers.len() != self.n_constraints() {
            return Err(RodError::WrongVectorLength {
                what: "multipliers",
                expected: self.n_constraints(),
                got: multipliers.len(),
            });
        }
        if out.len() != self.hess.rows.len() {
            return Err(RodError::WrongVectorLength {
                what: "Hessian buffer",
                expected: self.hess.rows.len(),
                got: out.len(),
            });
        }
        out.fill(0.0);
        if obj_factor != 0.0 {
            for r in 0..self.rods.len() {
                self.energy_hessian(r, x, obj_factor, out)?;
            }
            for k in 0..self.clamps.len() {
                self.clamp_hessian(k, x, obj_factor, out)?;
            }
        }
        let mut k = 0;
        let mut row = 0;
        for item in &self.items {
            let rows = item.n_rows();
            item.hess_values(self, x, &multipliers[row..row + rows], &mut |v| {
                out[self.hess.item_map[k]] += v;
                k += 1;
            })?;
            row += rows;
        }
        Ok(())
    }

    /// A clamp's 4×4 Hessian over its edge's (e, θ), mapped onto (x_a, x_{a+1}, θ_a):
    /// ∂/∂x_a = −∂/∂e, ∂/∂x_{a+1} = ∂/∂e.
    fn clamp_hessian(
        &self,
        k: usize,
        x: &[f64],
        scale: f64,
        out: &mut [f64],
    ) -> Result<(), RodError> {
        let (b, t) = self.clamp_energy::<D2<4, 10>>(k, x)?;
        let local = |a: usize| match a {
            0..=2 => (a, -1.0),
            3..=5 => (a - 3, 1.0),
            _ => (3, 1.0),
        };
        let idx = &self.hess.clamps[k];
        let mut q = 0;
        for a in 0..C {
            let (pa, wa) = local(a);
            for c in 0..=a {
                let (pc, wc) = local(c);
                out[idx[q] as usize] += scale * wa * wc * (b.hess(pa, pc) + t.hess(pa, pc));
                q += 1;
            }
        }
        Ok(())
    }

    fn energy_hessian(
        &self,
        r: usize,
        x: &[f64],
        scale: f64,
        out: &mut [f64],
    ) -> Result<(), RodError> {
        let rod = &self.rods[r];
        let n = rod.n;
        let xr = &x[rod.offset..rod.offset + 4 * n + 3];
        let np = 3 * (n + 1);
        let zero4 = [0.0; 4];
        let edge = |j: usize| rod.edge_rot(xr, j).map_err(|f| edge_error(r, j, f));
        let mut j1 = edge(0)?;
        for i in 1..n {
            let j0 = j1;
            j1 = edge(i)?;
            let (j0, j1) = (&j0, &j1);
            let opc = 1.0 + j0.f.t.dot(&j1.f.t);
            if opc.is_nan() || opc <= frame::FOLD_TOLERANCE {
                return Err(RodError::FoldedBack { rod: r, vertex: i });
            }
            let c = StencilConsts {
                rest_len: [rod.rest_len[i - 1], rod.rest_len[i]],
                rest_curvature: rod.rest_curvature.as_ref().map_or(&zero4, |v| &v[i - 1]),
                rest_twist: rod.rest_twist.as_ref().map_or(0.0, |v| v[i - 1]),
                inv_lbar: rod.inv_lbar[i - 1],
                twist_shift: 0.0, // (the dual oracle's; `unwrap` below here)
                stretch_first: i == 1,
                stiffness: rod.stiffness,
            };
            // atan2(S, C) ≡ θ¹ − θ⁰ + the reference twist (mod 2π): the latter
            // unwrapped near its stored reference, as in the energy pass.
            let dth = xr[np + i] - xr[np + i - 1];
            let reference = rod.twist_ref[i - 1];
            let unwrap = |raw: f64| dth + frame::unwrap_near(raw - dth, reference);
            let e = vertex_derivatives(j0, j1, unwrap, &c);
            let idx = &self.hess.stencils[r][i - 1];
            let hs = to_stencil(&e.hess);
            for (&j, &h) in idx.iter().zip(&hs) {
                out[j as usize] += scale * h;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // index loops read like the formulas
mod tests {
    use super::*;

    /// T H Tᵀ of a dense 8×8 H, with T from [`stencil_uses`], as packed 11×11.
    fn dense_map(h: &[[f64; 8]; 8]) -> [f64; SP] {
        let mut t = [[0.0; 8]; S];
        for p in 0..8 {
            for (a, w) in stencil_uses(p) {
                t[a][p] += w;
            }
        }
        let mut out = [0.0; SP];
        let mut k = 0;
        for a in 0..S {
            for b in 0..=a {
                for p in 0..8 {
                    for q in 0..8 {
                        out[k] += t[a][p] * h[p][q] * t[b][q];
                    }
                }
                k += 1;
            }
        }
        out
    }

    fn apply(map: &[(u8, u8, f64)], h: &[[f64; 8]; 8]) -> [f64; SP] {
        let mut packed = [0.0; 36];
        for p in 0..8 {
            for q in 0..=p {
                packed[p * (p + 1) / 2 + q] = h[p][q];
            }
        }
        let mut out = [0.0; SP];
        for &(k, m, w) in map {
            out[m as usize] += w * packed[k as usize];
        }
        out
    }

    /// The table gives the dense congruence T H Tᵀ (∂x_i = ∂e⁰ − ∂e¹ counted
    /// on both diagonals), and a flipped weight is seen.
    #[test]
    fn stencil_table_is_the_congruence() {
        let mut h = [[0.0; 8]; 8];
        for p in 0..8 {
            for q in 0..=p {
                let v = ((p * 7 + q * 3) as f64 * 0.37).sin() + 0.1 * (p + q) as f64;
                h[p][q] = v;
                h[q][p] = v;
            }
        }
        let map = stencil_map();
        let (want, got) = (dense_map(&h), apply(&map, &h));
        for k in 0..SP {
            assert!((want[k] - got[k]).abs() < 1e-14, "entry {k}");
        }
        let mut wrong = map.clone();
        wrong[5].2 = -wrong[5].2;
        let bad = apply(&wrong, &h);
        assert!((0..SP).any(|k| (want[k] - bad[k]).abs() > 1e-3));
    }

    /// The written-out congruence the kernel uses is the table's, entry for
    /// entry, and sees a changed local entry.
    #[test]
    fn written_out_congruence_equals_the_table() {
        let mut packed = [0.0; 36];
        for (k, v) in packed.iter_mut().enumerate() {
            *v = (k as f64 * 0.61).sin() + 0.05 * k as f64;
        }
        let mut h = [[0.0; 8]; 8];
        for p in 0..8 {
            for q in 0..=p {
                h[p][q] = packed[p * (p + 1) / 2 + q];
                h[q][p] = h[p][q];
            }
        }
        let (want, got) = (dense_map(&h), to_stencil(&packed));
        for k in 0..SP {
            assert!((want[k] - got[k]).abs() < 1e-14, "entry {k}");
        }
        for k in 0..36 {
            let mut other = packed;
            other[k] += 1.0;
            let moved = to_stencil(&other);
            assert!(
                (0..SP).any(|m| (moved[m] - got[m]).abs() > 0.5),
                "local {k}"
            );
        }
    }
}
