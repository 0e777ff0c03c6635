//! Plane rows normal·(x_b − x_a) = 0: keep the segment a–b of one rod in a
//! plane of the given normal (Stage I end edges) without fixing its angle.

use crate::{RodError, System};

#[derive(Clone, Debug)]
pub(crate) struct Plane {
    rod: usize,
    a: usize,
    b: usize,
    normal: [f64; 3],
}

impl Plane {
    pub fn new(
        sys: &System,
        rod: usize,
        a: usize,
        b: usize,
        normal: [f64; 3],
    ) -> Result<Self, RodError> {
        let n = sys.check_rod(rod)?.n;
        for v in [a, b] {
            if v > n {
                return Err(RodError::VertexOutOfRange {
                    rod,
                    vertex: v,
                    n_vertices: n + 1,
                });
            }
        }
        if a == b {
            return Err(RodError::InvalidConstraint {
                message: format!(
                    "plane constraint on rod {rod} needs two different vertices, got {a} twice"
                ),
            });
        }
        let len = normal.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(len.is_finite() && len > 1e-300) {
            return Err(RodError::InvalidConstraint {
                message: format!(
                    "plane constraint on rod {rod}: normal {normal:?} is zero or not finite"
                ),
            });
        }
        Ok(Self {
            rod,
            a,
            b,
            normal: normal.map(|v| v / len),
        })
    }

    pub fn value(&self, sys: &System, x: &[f64]) -> f64 {
        let d = sys.pos(x, self.rod, self.b) - sys.pos(x, self.rod, self.a);
        d.x * self.normal[0] + d.y * self.normal[1] + d.z * self.normal[2]
    }

    /// Order: x_b (3), x_a (3).
    pub fn jac_cols(&self, sys: &System, push: &mut impl FnMut(usize, usize)) {
        let b = sys.position_index(self.rod, self.b);
        let a = sys.position_index(self.rod, self.a);
        for c in 0..3 {
            push(0, b + c);
        }
        for c in 0..3 {
            push(0, a + c);
        }
    }

    pub fn jac_values(&self, push: &mut impl FnMut(f64)) {
        for c in 0..3 {
            push(self.normal[c]);
        }
        for c in 0..3 {
            push(-self.normal[c]);
        }
    }
}
