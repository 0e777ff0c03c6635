//! Section stiffnesses of a rectangular panel w × t (physics.md §1).

use crate::RodError;

/// Which torsion constant J to use for the w × t section.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum TorsionModel {
    /// β = G w t³/3, the paper's thin-strip value (default, so case studies compare).
    #[default]
    ThinStrip,
    /// β = G (w t³/3)(1 − 0.630 t/w), Saint-Venant's finite-width correction.
    SaintVenant,
}

/// Stiffnesses of one rod.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stiffness {
    /// Strong axis, pairs with ω₁ (in-plane bending): E t w³/12 (N m²).
    pub b11: f64,
    /// Weak axis, pairs with ω₂ (out-of-plane bending): E w t³/12 (N m²).
    pub b22: f64,
    /// Torsion G J (N m²).
    pub beta: f64,
    /// Axial EA of the optional stretching energy; 0 switches the term off (N).
    pub stretch: f64,
}

fn check(
    quantity: &'static str,
    value: f64,
    ok: bool,
    requirement: &'static str,
) -> Result<(), RodError> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(RodError::InvalidMaterial {
            quantity,
            value,
            requirement,
        })
    }
}

impl Stiffness {
    /// Stiffnesses of a w × t panel of an isotropic material, G = E/(2(1+ν)).
    /// `with_stretch` sets `stretch = E w t`, otherwise 0.
    /// Saint-Venant's formula needs t ≤ w (t is the thin dimension).
    pub fn from_section(
        young: f64,
        poisson: f64,
        width: f64,
        thickness: f64,
        torsion: TorsionModel,
        with_stretch: bool,
    ) -> Result<Self, RodError> {
        check(
            "Young's modulus E",
            young,
            young > 0.0,
            "must be finite and > 0 (Pa)",
        )?;
        check(
            "Poisson's ratio ν",
            poisson,
            poisson > -1.0 && poisson < 0.5,
            "must be finite with -1 < ν < 0.5",
        )?;
        check("width w", width, width > 0.0, "must be finite and > 0 (m)")?;
        check(
            "thickness t",
            thickness,
            thickness > 0.0,
            "must be finite and > 0 (m)",
        )?;
        let (e, w, t) = (young, width, thickness);
        let g = e / (2.0 * (1.0 + poisson));
        let thin = w * t.powi(3) / 3.0;
        let j = match torsion {
            TorsionModel::ThinStrip => thin,
            TorsionModel::SaintVenant => {
                check(
                    "thickness t",
                    t,
                    t <= w,
                    "must not exceed the width w for the Saint-Venant torsion model",
                )?;
                thin * (1.0 - 0.630 * t / w)
            }
        };
        Ok(Self {
            b11: e * t * w.powi(3) / 12.0,
            b22: e * w * t.powi(3) / 12.0,
            beta: g * j,
            stretch: if with_stretch { e * w * t } else { 0.0 },
        })
    }

    pub(crate) fn validate(&self, rod: usize) -> Result<(), RodError> {
        for (field, value) in [
            ("b11", self.b11),
            ("b22", self.b22),
            ("beta", self.beta),
            ("stretch", self.stretch),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(RodError::InvalidStiffness { rod, field, value });
            }
        }
        Ok(())
    }
}
