//! The elimination order: AMD, with zero-diagonal rows after a neighbour.
//!
//! Without pivoting, a row eliminated while its diagonal is still zero (a
//! constraint row before any of its variables, which minimum degree prefers:
//! an edge-length row touches 6 variables, a vertex coordinate ~20) meets a
//! zero pivot. Held back until a neighbour not yet paired with another
//! held-back row is eliminated, it follows that neighbour: its pivot becomes
//! the Schur complement `−Σ J²/h` of what was eliminated, every leading block
//! has as many variables as constraint rows matched into it (Bridson's
//! condition for saddle-point matrices), and the order otherwise stays AMD's.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::amd;
use faer::sparse::SymbolicSparseColMatRef;

use crate::KktError;

/// A row whose diagonal is at most this times its largest off-diagonal entry
/// waits for a neighbour (covers δ_c > 0, which is tiny next to the Jacobian).
pub const WEAK_DIAGONAL: f64 = 1e-8;

/// A weak row pairs only with a neighbour whose entry is at least this times
/// the row's largest (the threshold of threshold pivoting).
pub const PAIRING: f64 = 0.9;

/// Elimination order `fwd` (`fwd[k]` = the original row eliminated k-th) for
/// the upper triangle in compressed rows (`row_ptr`, `col_idx`, `values`,
/// already validated), and how many rows were held back. Weak rows marked
/// `late` do not pair: each follows the last of its neighbours.
pub fn order(
    n: usize,
    row_ptr: &[usize],
    col_idx: &[usize],
    values: &[f64],
    late: &[bool],
) -> Result<(Vec<usize>, usize), KktError> {
    let amd_fwd = amd_order(n, row_ptr, col_idx)?;

    // Both triangles' neighbours, and each row's largest off-diagonal entry.
    let mut degree = vec![0usize; n + 1];
    let mut diag = vec![0.0f64; n];
    let mut max_off = vec![0.0f64; n];
    for r in 0..n {
        for p in row_ptr[r]..row_ptr[r + 1] {
            let c = col_idx[p];
            if c == r {
                diag[r] = values[p].abs();
            } else {
                degree[r + 1] += 1;
                degree[c + 1] += 1;
                max_off[r] = max_off[r].max(values[p].abs());
                max_off[c] = max_off[c].max(values[p].abs());
            }
        }
    }
    for r in 0..n {
        degree[r + 1] += degree[r];
    }
    let mut next = degree.clone();
    let mut adj = vec![0usize; degree[n]];
    let mut adj_val = vec![0.0f64; degree[n]];
    for r in 0..n {
        for p in row_ptr[r]..row_ptr[r + 1] {
            let c = col_idx[p];
            if c != r {
                adj[next[r]] = c;
                adj_val[next[r]] = values[p].abs();
                next[r] += 1;
                adj[next[c]] = r;
                adj_val[next[c]] = values[p].abs();
                next[c] += 1;
            }
        }
    }
    let weak: Vec<bool> = (0..n)
        .map(|r| max_off[r] > 0.0 && diag[r] <= WEAK_DIAGONAL * max_off[r])
        .collect();

    // Each placed row pairs with at most one weak row after it: two weak rows
    // after one variable would make the leading block [h j₁ j₂; j₁ 0 0; j₂ 0 0],
    // singular (the weak rows need a matching into the rows before them).
    let mut placed = vec![false; n];
    let mut matched = vec![false; n];
    let mut waiting = vec![false; n];
    let mut fwd = Vec::with_capacity(n);
    let mut held = 0usize;
    // A late weak row's neighbours still to be placed.
    let mut remaining: Vec<usize> = (0..n)
        .map(|v| {
            if weak[v] && late[v] {
                degree[v + 1] - degree[v]
            } else {
                0
            }
        })
        .collect();
    // A pair needs a coupling of weight: a structural entry that is zero (the
    // planar Stage I's out-of-plane Jacobian entries) would leave the weak
    // row's pivot at zero, and two nearly parallel constraint rows (a
    // straight rod's consecutive edges) paired with two coordinates of one
    // vertex make a singular leading block: each pairs with a dominant entry.
    let strong = |v: usize, k: usize| adj_val[k] >= PAIRING * max_off[v];
    let mut place = |u: usize, placed: &mut [bool], fwd: &mut Vec<usize>| {
        placed[u] = true;
        fwd.push(u);
        for &w in &adj[degree[u]..degree[u + 1]] {
            if remaining[w] > 0 {
                remaining[w] -= 1;
                if remaining[w] == 0 && !placed[w] {
                    placed[w] = true;
                    fwd.push(w);
                }
            }
        }
    };
    for &v in &amd_fwd {
        if placed[v] {
            continue;
        }
        let (lo, hi) = (degree[v], degree[v + 1]);
        if weak[v] {
            if late[v] {
                held += 1;
                continue;
            }
            match (lo..hi)
                .find(|&k| strong(v, k) && placed[adj[k]] && !matched[adj[k]] && !weak[adj[k]])
            {
                Some(k) => {
                    matched[adj[k]] = true;
                    place(v, &mut placed, &mut fwd);
                }
                None => {
                    waiting[v] = true;
                    held += 1;
                }
            }
            continue;
        }
        place(v, &mut placed, &mut fwd);
        if let Some(w) = (lo..hi)
            .map(|k| adj[k])
            .find(|&w| waiting[w] && !placed[w] && strong(w, entry_index(&adj, &degree, w, v)))
        {
            waiting[w] = false;
            matched[v] = true;
            place(w, &mut placed, &mut fwd);
        }
    }
    // Rows with only weak neighbours (none in a KKT matrix): in AMD's order.
    for &v in &amd_fwd {
        if !placed[v] {
            placed[v] = true;
            fwd.push(v);
        }
    }
    Ok((fwd, held))
}

/// Position of `u` in `v`'s neighbour list.
fn entry_index(adj: &[usize], degree: &[usize], v: usize, u: usize) -> usize {
    degree[v]
        + adj[degree[v]..degree[v + 1]]
            .iter()
            .position(|&w| w == u)
            .unwrap_or(0)
}

/// faer's AMD of the pattern (the upper triangle by rows is the lower one by
/// columns: the same `A + Aᵀ`).
fn amd_order(n: usize, row_ptr: &[usize], col_idx: &[usize]) -> Result<Vec<usize>, KktError> {
    let pattern = SymbolicSparseColMatRef::new_checked(n, n, row_ptr, None, col_idx);
    let mut fwd = vec![0usize; n];
    let mut inv = vec![0usize; n];
    let mut mem = MemBuffer::new(amd::order_scratch::<usize>(n, col_idx.len()));
    amd::order(
        &mut fwd,
        &mut inv,
        pattern,
        amd::Control::default(),
        MemStack::new(&mut mem),
    )
    .map_err(|e| KktError::Pattern(format!("AMD ordering failed: {e:?}")))?;
    Ok(fwd)
}
