//! Material of a panel and the mapping from (E, ν, t, ρ) to the discrete
//! stiffnesses. Everything in SI.

use crate::error::ShellError;

/// Homogeneous isotropic plate material. Timber in the case studies:
/// E = 8000 MPa, ν = 0.3, ρ = 500 kg/m³.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// Young's modulus E (Pa).
    pub young: f64,
    /// Poisson's ratio ν (−1 < ν < ½ for the plane-stress map used here).
    pub poisson: f64,
    /// Thickness t (m).
    pub thickness: f64,
    /// Density ρ (kg/m³).
    pub density: f64,
}

impl Material {
    /// Timber of the case studies with a given thickness.
    pub fn timber(thickness: f64) -> Self {
        Material {
            young: 8.0e9,
            poisson: 0.3,
            thickness,
            density: 500.0,
        }
    }

    /// Checks that every field is finite and in range.
    pub fn validate(&self) -> Result<(), ShellError> {
        let ok = self.young.is_finite()
            && self.young > 0.0
            && self.poisson.is_finite()
            && self.poisson > -1.0
            && self.poisson < 0.5
            && self.thickness.is_finite()
            && self.thickness > 0.0
            && self.density.is_finite()
            && self.density >= 0.0;
        if ok {
            Ok(())
        } else {
            Err(ShellError::InvalidInput(format!(
                "material needs E > 0, -1 < nu < 0.5, t > 0, rho >= 0 (got {self:?})"
            )))
        }
    }

    /// Plane-stress Lamé λ = Eν/(1−ν²) (Pa). A thin plate has σ_zz = 0;
    /// eliminating ε_zz from 3-D Hooke's law turns the 3-D λ = Eν/((1+ν)(1−2ν))
    /// into this value, while μ is unchanged.
    pub fn lame_lambda(&self) -> f64 {
        self.young * self.poisson / (1.0 - self.poisson * self.poisson)
    }

    /// Shear modulus μ = G = E/(2(1+ν)) (Pa).
    pub fn lame_mu(&self) -> f64 {
        self.young / (2.0 * (1.0 + self.poisson))
    }

    /// Flexural rigidity D = E t³/(12(1−ν²)) (N·m): the plate's moment per
    /// unit width per unit curvature.
    pub fn flexural_rigidity(&self) -> f64 {
        self.young * self.thickness.powi(3) / (12.0 * (1.0 - self.poisson * self.poisson))
    }

    /// Hinge stiffness k_B = D/6 for the weight 3|ē|²/(A₁+A₂): on a flat
    /// equilateral mesh bent onto a cylinder of radius R, Σₑ θₑ² 3|ē|²/(A₁+A₂)
    /// ≈ 3·A/R², whatever the orientation of the mesh on the cylinder, so
    /// E_B = k_B·3A/R² equals the plate value D·A/(2R²) for k_B = D/6.
    /// Its Gaussian modulus is then that of ν = −1/3, which the term of
    /// energy/gauss.rs corrects. Pinned by the cylinder calibration test.
    pub fn hinge_stiffness(&self) -> f64 {
        self.flexural_rigidity() / 6.0
    }

    /// Mass per unit area ρ t (kg/m²), used for the lumped masses.
    pub fn areal_density(&self) -> f64 {
        self.density * self.thickness
    }

    /// Edge-spring coefficient k_L (N) that alone, on an equilateral mesh of
    /// edge h, gives the membrane E·t (triangular spring lattice: E₂D = 2k/√3
    /// with k = 2k_L/h, Poisson ratio fixed at 1/3). Only for use *instead of*
    /// the StVK membrane; on top of it, it double counts.
    pub fn lattice_edge_coefficient(&self, h: f64) -> f64 {
        3f64.sqrt() / 4.0 * self.young * self.thickness * h
    }

    /// Area coefficient k_A (N/m) that alone reproduces the plane-stress bulk
    /// modulus K = E t/(2(1−ν)): a dilatation ε gives A/Ā = 1+2ε, so
    /// k_A·4ε² = 2Kε², k_A = K/2. Like the edge term it double counts on top
    /// of the StVK membrane.
    pub fn area_coefficient(&self) -> f64 {
        self.young * self.thickness / (4.0 * (1.0 - self.poisson))
    }
}
