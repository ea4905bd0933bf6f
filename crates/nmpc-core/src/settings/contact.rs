//! [`ContactConstraints`]: the optional contact-force constraint groups of
//! the OCP (scenario `controller.contact`, OCP JSON `contact`), each `Hard`
//! or `Soft(l1, l2)` like the joint limits ([`Softness`]):
//!
//! ```text
//! normal force        F_y ≥ f_min                       (every supporting foot)
//! friction cone       |F_x| ≤ μ_c F_y                   (two half-planes, every supporting foot)
//! centre of pressure  −toe·F_y ≤ τ1 ≤ heel·F_y          (stance foot: −heel ≤ p = −τ1/F_y ≤ toe)
//! ```
//!
//! The rows themselves (forces of the nominal model at each stage's start)
//! are in [`crate::ocp::contact`]. All groups off is the default, and then
//! the problem is exactly the one without this section.

use super::problem::{invalid, validate_soft, SettingsError, Softness};
use serde::{Deserialize, Serialize};

/// Unilateral normal force `F_y ≥ f_min` of every supporting foot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NormalForceGroup {
    /// Smallest normal force [N], finite and ≥ 0.
    pub f_min: f64,
    /// Hard (default) or soft (l1 in 1/N, l2 in 1/N²).
    #[serde(default)]
    pub soft: Softness,
}

/// Linearized friction cone `|F_x| ≤ μ_c F_y` of every supporting foot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionGroup {
    /// The controller's friction coefficient `μ_c` (a margin below the
    /// plant's μ), finite and > 0.
    pub mu: f64,
    /// Hard (default) or soft (l1 in 1/N, l2 in 1/N²).
    #[serde(default)]
    pub soft: Softness,
}

/// Centre of pressure of the stance foot within a flat foot,
/// `−heel ≤ p = −τ1/F_y ≤ toe`, written linearly as
/// `−toe·F_y ≤ τ1 ≤ heel·F_y`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CopGroup {
    /// Length of the foot behind the ankle [m], finite.
    pub heel: f64,
    /// Length of the foot ahead of the ankle [m], finite; `heel + toe > 0`.
    pub toe: f64,
    /// Hard (default) or soft (l1 in 1/(N m), l2 in 1/(N m)²).
    #[serde(default)]
    pub soft: Softness,
}

/// The contact-force constraint groups (all off by default).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactConstraints {
    /// Unilateral normal force.
    #[serde(default)]
    pub normal: Option<NormalForceGroup>,
    /// Friction cone.
    #[serde(default)]
    pub friction: Option<FrictionGroup>,
    /// Centre of pressure (flat foot only).
    #[serde(default)]
    pub cop: Option<CopGroup>,
}

impl ContactConstraints {
    /// Every group on with one softness: `F_y ≥ f_min`, `|F_x| ≤ μ_c F_y`
    /// and the centre of pressure in `[−heel, toe]`.
    pub fn all(f_min: f64, mu: f64, heel: f64, toe: f64, soft: Softness) -> Self {
        ContactConstraints {
            normal: Some(NormalForceGroup { f_min, soft }),
            friction: Some(FrictionGroup { mu, soft }),
            cop: Some(CopGroup { heel, toe, soft }),
        }
    }

    /// Are all groups off (the default)?
    pub fn is_off(&self) -> bool {
        self.normal.is_none() && self.friction.is_none() && self.cop.is_none()
    }

    /// The softness of group `g` (0 normal, 1 friction, 2 centre of
    /// pressure), `None` when the group is off.
    pub fn group(&self, g: usize) -> Option<Softness> {
        match g {
            0 => self.normal.map(|n| n.soft),
            1 => self.friction.map(|f| f.soft),
            2 => self.cop.map(|c| c.soft),
            _ => None,
        }
    }

    /// Check every group: `f_min` finite and ≥ 0, `mu` finite and > 0,
    /// `heel`, `toe` finite with `heel + toe > 0`, soft penalties finite,
    /// ≥ 0 and not both zero.
    ///
    /// # Errors
    /// [`SettingsError`] naming the field, e.g. `contact.friction.mu`.
    pub fn validate(&self, prefix: &str) -> Result<(), SettingsError> {
        if let Some(n) = &self.normal {
            if !(n.f_min.is_finite() && n.f_min >= 0.0) {
                return Err(invalid(
                    format!("{prefix}.normal.f_min"),
                    format!("must be a finite number >= 0 [N], got {}", n.f_min),
                ));
            }
            validate_soft(&format!("{prefix}.normal.soft"), &n.soft, "constraint")?;
        }
        if let Some(f) = &self.friction {
            if !(f.mu.is_finite() && f.mu > 0.0) {
                return Err(invalid(
                    format!("{prefix}.friction.mu"),
                    format!("must be a finite number > 0, got {}", f.mu),
                ));
            }
            validate_soft(&format!("{prefix}.friction.soft"), &f.soft, "constraint")?;
        }
        if let Some(c) = &self.cop {
            if !(c.heel.is_finite() && c.toe.is_finite()) {
                return Err(invalid(
                    format!("{prefix}.cop.heel/toe"),
                    "must be finite [m]",
                ));
            }
            if !(c.heel + c.toe > 0.0) {
                return Err(invalid(
                    format!("{prefix}.cop"),
                    format!(
                        "heel + toe must be > 0 (the foot must have a length), got heel = {}, toe = {}",
                        c.heel, c.toe
                    ),
                ));
            }
            validate_soft(&format!("{prefix}.cop.soft"), &c.soft, "constraint")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(e: SettingsError) -> String {
        match e {
            SettingsError::Invalid { field, .. } => field,
        }
    }

    #[test]
    fn bad_groups_are_refused_with_the_field_named() {
        let mut c = ContactConstraints {
            normal: Some(NormalForceGroup {
                f_min: -1.0,
                soft: Softness::Hard,
            }),
            ..Default::default()
        };
        assert_eq!(
            field(c.validate("contact").unwrap_err()),
            "contact.normal.f_min"
        );
        c.normal = Some(NormalForceGroup {
            f_min: f64::NAN,
            soft: Softness::Hard,
        });
        assert_eq!(
            field(c.validate("contact").unwrap_err()),
            "contact.normal.f_min"
        );
        c.normal = None;
        c.friction = Some(FrictionGroup {
            mu: 0.0,
            soft: Softness::Hard,
        });
        assert_eq!(field(c.validate("c").unwrap_err()), "c.friction.mu");
        c.friction = Some(FrictionGroup {
            mu: 0.5,
            soft: Softness::Soft { l1: 0.0, l2: 0.0 },
        });
        assert_eq!(field(c.validate("c").unwrap_err()), "c.friction.soft");
        c.friction = None;
        c.cop = Some(CopGroup {
            heel: 0.05,
            toe: -0.05,
            soft: Softness::Hard,
        });
        assert_eq!(field(c.validate("c").unwrap_err()), "c.cop");
        c.cop = Some(CopGroup {
            heel: 0.05,
            toe: 0.12,
            soft: Softness::Hard,
        });
        assert!(c.validate("c").is_ok());
    }

    #[test]
    fn soft_penalties_are_checked_alike_for_limits_and_contact_groups() {
        use crate::settings::problem::Limits;
        for (l1, l2, why) in [
            (f64::NAN, 1.0, "penalties must be finite and >= 0"),
            (1.0, f64::INFINITY, "penalties must be finite and >= 0"),
            (-1.0, 0.0, "penalties must be finite and >= 0"),
            (0.0, 0.0, "l1 = l2 = 0 would leave the"),
        ] {
            let soft = Softness::Soft { l1, l2 };
            let mut lim = Limits::spec_defaults();
            lim.q_soft[3] = soft;
            let e = lim.validate("limits").unwrap_err().to_string();
            assert!(e.contains("`limits.q_soft[3]`") && e.contains(why), "{e}");
            let c = ContactConstraints {
                cop: Some(CopGroup {
                    heel: 0.05,
                    toe: 0.12,
                    soft,
                }),
                ..Default::default()
            };
            let e = c.validate("contact").unwrap_err().to_string();
            assert!(e.contains("`contact.cop.soft`") && e.contains(why), "{e}");
        }
        let soft = Softness::Soft { l1: 0.0, l2: 2.0 };
        let mut lim = Limits::spec_defaults();
        lim.q_soft[3] = soft;
        assert!(lim.validate("limits").is_ok());
        let c = ContactConstraints {
            normal: Some(NormalForceGroup { f_min: 5.0, soft }),
            ..Default::default()
        };
        assert!(c.validate("contact").is_ok());
    }
}
