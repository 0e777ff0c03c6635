//! Edge length rows |eⱼ|² − |ēⱼ|² = 0 (squared, so smooth everywhere).

use crate::System;

#[derive(Clone, Debug)]
pub(crate) struct EdgeLength {
    pub rod: usize,
    pub edge: usize,
    pub rest_sq: f64,
}

impl EdgeLength {
    fn e(&self, sys: &System, x: &[f64]) -> crate::frame::V3 {
        sys.pos(x, self.rod, self.edge + 1) - sys.pos(x, self.rod, self.edge)
    }

    pub fn value(&self, sys: &System, x: &[f64]) -> f64 {
        self.e(sys, x).norm_squared() - self.rest_sq
    }

    /// Order: x_{j+1} (3), x_j (3).
    pub fn jac_cols(&self, sys: &System, push: &mut impl FnMut(usize, usize)) {
        let b = sys.position_index(self.rod, self.edge + 1);
        let a = sys.position_index(self.rod, self.edge);
        for c in 0..3 {
            push(0, b + c);
        }
        for c in 0..3 {
            push(0, a + c);
        }
    }

    pub fn jac_values(&self, sys: &System, x: &[f64], push: &mut impl FnMut(f64)) {
        let e = self.e(sys, x) * 2.0;
        for c in 0..3 {
            push(e[c]);
        }
        for c in 0..3 {
            push(-e[c]);
        }
    }

    /// ∂²(|e|²) = 2 [[I, −I], [−I, I]] over (x_{j+1}, x_j): per component
    /// (b, b), (a, a), (b, a).
    pub fn hess_cols(&self, sys: &System, push: &mut impl FnMut(usize, usize)) {
        let b = sys.position_index(self.rod, self.edge + 1);
        let a = sys.position_index(self.rod, self.edge);
        crate::constraints::difference_square_cols(b, a, push);
    }

    pub fn hess_values(&self, lambda: f64, push: &mut impl FnMut(f64)) {
        crate::constraints::difference_square_values(lambda, push);
    }
}
