//! Coupling springs between vertex pairs: the Stage III overlap couplings
//! kept in the shell stage (without them the panels spring apart).

use crate::mesh::V3;

/// What a coupling holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CouplingKind {
    /// x_a − x_b = v (a fixed world vector, e.g. d·m₂ of the Stage III
    /// result for a *stacked* overlap or d·ẑ for a *vertical* one):
    /// E = ½ k |x_a − x_b − v|².
    Vector(V3),
    /// |x_a − x_b| = d (*proximity*): E = ½ k (|x_a − x_b| − d)².
    Distance(f64),
}

/// A stiff spring between vertices `a` and `b` (global ids).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coupling {
    pub a: usize,
    pub b: usize,
    pub kind: CouplingKind,
    /// Spring stiffness k (N/m); `None` = the simulation's default.
    pub stiffness: Option<f64>,
}

impl Coupling {
    /// A coupling holding the vector x_a − x_b = v.
    pub fn vector(a: usize, b: usize, v: V3) -> Self {
        Coupling {
            a,
            b,
            kind: CouplingKind::Vector(v),
            stiffness: None,
        }
    }

    /// A coupling holding the distance |x_a − x_b| = d.
    pub fn distance(a: usize, b: usize, d: f64) -> Self {
        Coupling {
            a,
            b,
            kind: CouplingKind::Distance(d),
            stiffness: None,
        }
    }

    /// Energy with stiffness `k`.
    pub fn energy(&self, x: &[V3], k: f64) -> f64 {
        let v = x[self.a] - x[self.b];
        match self.kind {
            CouplingKind::Vector(r) => 0.5 * k * (v - r).norm_squared(),
            CouplingKind::Distance(d) => {
                let s = v.norm() - d;
                0.5 * k * s * s
            }
        }
    }

    /// Adds ∂E/∂x with stiffness `k`; returns E.
    pub fn add_gradient(&self, x: &[V3], k: f64, grad: &mut [V3]) -> f64 {
        let v = x[self.a] - x[self.b];
        let (g, e) = match self.kind {
            CouplingKind::Vector(r) => {
                let d = v - r;
                (d * k, 0.5 * k * d.norm_squared())
            }
            CouplingKind::Distance(d) => {
                let l = v.norm();
                let s = l - d;
                let g = if l > 0.0 {
                    v * (k * s / l)
                } else {
                    V3::zeros()
                };
                (g, 0.5 * k * s * s)
            }
        };
        grad[self.a] += g;
        grad[self.b] -= g;
        e
    }

    /// Constraint violation (m): |x_a − x_b − v| or ||x_a − x_b| − d|.
    pub fn violation(&self, x: &[V3]) -> f64 {
        let v = x[self.a] - x[self.b];
        match self.kind {
            CouplingKind::Vector(r) => (v - r).norm(),
            CouplingKind::Distance(d) => (v.norm() - d).abs(),
        }
    }
}
