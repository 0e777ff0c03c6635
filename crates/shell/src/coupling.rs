//! Coupling springs between vertex pairs: the Stage III overlap couplings
//! kept in the shell stage (without them the panels spring apart).

use crate::mesh::V3;
use crate::real::{element_hessian, Real};
type S1 = crate::real::Dual<6>;
use crate::vec3::{cst3, norm, norm2, scale, sub, P3};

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

    /// E and ∂E/∂x_a (∂E/∂x_b is its negative) with stiffness `k`, the
    /// points as plain arrays.
    #[inline(always)]
    fn gradient_raw<S: Real>(&self, xa: [S; 3], xb: [S; 3], k: f64) -> (S, [S; 3]) {
        let v = sub(xa, xb);
        match self.kind {
            CouplingKind::Vector(r) => {
                let d = sub(v, cst3([r.x, r.y, r.z]));
                (norm2(d) * (0.5 * k), scale(d, S::cst(k)))
            }
            CouplingKind::Distance(d) => {
                let l = norm(v);
                let s = l - d;
                let g = if l.val() > 0.0 {
                    scale(v, s * k / l)
                } else {
                    [S::cst(0.0); 3]
                };
                (s * s * (0.5 * k), g)
            }
        }
    }

    /// Energy with stiffness `k`.
    pub fn energy(&self, x: &[V3], k: f64) -> f64 {
        let (a, b) = (x[self.a], x[self.b]);
        self.gradient_raw([a.x, a.y, a.z], [b.x, b.y, b.z], k).0
    }

    /// Adds ∂E/∂x with stiffness `k`; returns E.
    pub fn add_gradient(&self, x: &[V3], k: f64, grad: &mut [V3]) -> f64 {
        let (a, b) = (x[self.a], x[self.b]);
        let (e, g) = self.gradient_raw([a.x, a.y, a.z], [b.x, b.y, b.z], k);
        let g = V3::new(g[0], g[1], g[2]);
        grad[self.a] += g;
        grad[self.b] -= g;
        e
    }

    /// Hessian of E over (x_a, x_b) with stiffness `k` (6 × 6); `None` for
    /// a distance coupling at zero length.
    pub fn hessian(&self, x: &[V3], k: f64) -> Option<[[f64; 6]; 6]> {
        let p = |v: V3| -> P3 { [v.x, v.y, v.z] };
        if matches!(self.kind, CouplingKind::Distance(_)) && (x[self.a] - x[self.b]).norm() == 0.0 {
            return None;
        }
        element_hessian::<2, 6>(&[p(x[self.a]), p(x[self.b])], |y| {
            let (_, g) = self.gradient_raw(y[0], y[1], k);
            Some([g, scale(g, S1::cst(-1.0))])
        })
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
