//! Constraint families, one per file. Each family emits its Jacobian
//! entries in a fixed order (`jac_cols` and `jac_values` must agree); the
//! [`System`](crate::System) merges duplicate entries once, when the rows
//! are added, so the sparsity structure never changes.

pub mod edge_length;
pub mod overlap;
pub mod plane;

use crate::{RodError, System};

#[derive(Clone, Debug)]
pub(crate) enum Item {
    EdgeLength(edge_length::EdgeLength),
    Plane(plane::Plane),
    Overlap(overlap::Overlap),
}

impl Item {
    pub fn n_rows(&self) -> usize {
        match self {
            Item::EdgeLength(_) | Item::Plane(_) => 1,
            Item::Overlap(o) => o.n_rows(),
        }
    }

    /// Emits (row within the item, column) of every raw Jacobian entry.
    pub fn jac_cols(&self, sys: &System, push: &mut impl FnMut(usize, usize)) {
        match self {
            Item::EdgeLength(c) => c.jac_cols(sys, push),
            Item::Plane(c) => c.jac_cols(sys, push),
            Item::Overlap(c) => c.jac_cols(sys, push),
        }
    }

    pub fn values(&self, sys: &System, x: &[f64], out: &mut [f64]) -> Result<(), RodError> {
        match self {
            Item::EdgeLength(c) => {
                out[0] = c.value(sys, x);
                Ok(())
            }
            Item::Plane(c) => {
                out[0] = c.value(sys, x);
                Ok(())
            }
            Item::Overlap(c) => c.values(sys, x, out),
        }
    }

    /// Emits raw Jacobian values in the order of `jac_cols`.
    pub fn jac_values(
        &self,
        sys: &System,
        x: &[f64],
        push: &mut impl FnMut(f64),
    ) -> Result<(), RodError> {
        match self {
            Item::EdgeLength(c) => {
                c.jac_values(sys, x, push);
                Ok(())
            }
            Item::Plane(c) => {
                c.jac_values(push);
                Ok(())
            }
            Item::Overlap(c) => c.jac_values(sys, x, push),
        }
    }

    /// Emits (variable, variable) of every raw entry of the rows' second
    /// derivatives (each unordered pair once; the pattern sorts them into the
    /// lower triangle). Linear families (plane, vertical) emit none.
    pub fn hess_cols(&self, sys: &System, push: &mut impl FnMut(usize, usize)) {
        match self {
            Item::EdgeLength(c) => c.hess_cols(sys, push),
            Item::Plane(_) => {}
            Item::Overlap(c) => c.hess_cols(sys, push),
        }
    }

    /// Emits Σᵣ λᵣ ∂²gᵣ in the order of `hess_cols`; `lambda` holds the
    /// item's own rows.
    pub fn hess_values(
        &self,
        sys: &System,
        x: &[f64],
        lambda: &[f64],
        push: &mut impl FnMut(f64),
    ) -> Result<(), RodError> {
        match self {
            Item::EdgeLength(c) => {
                c.hess_values(lambda[0], push);
                Ok(())
            }
            Item::Plane(_) => Ok(()),
            Item::Overlap(c) => c.hess_values(sys, x, lambda, push),
        }
    }
}

/// Entries of the Hessian of |x_b − x_a|² (edge lengths, proximity): per
/// component c, (b+c, b+c) and (a+c, a+c) carry 2, (b+c, a+c) carries −2.
pub(crate) fn difference_square_cols(b: usize, a: usize, push: &mut impl FnMut(usize, usize)) {
    for c in 0..3 {
        push(b + c, b + c);
        push(a + c, a + c);
        push(b + c, a + c);
    }
}

/// λ times the values of [`difference_square_cols`].
pub(crate) fn difference_square_values(lambda: f64, push: &mut impl FnMut(f64)) {
    for _ in 0..3 {
        push(2.0 * lambda);
        push(2.0 * lambda);
        push(-2.0 * lambda);
    }
}
