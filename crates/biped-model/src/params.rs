//! Physical parameters of the five-link biped (spec Section 2).

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Mass properties and geometry of one rigid link.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkParams {
    /// Mass `m` [kg], > 0.
    pub mass: f64,
    /// Length `l` [m], > 0.
    pub length: f64,
    /// Distance `d` [m] of the centre of mass from the link's *lower* end
    /// (ankle/foot for a shank, knee for a thigh, hip for the trunk), in `[0, l]`.
    pub com: f64,
    /// Moment of inertia about the centre of mass [kg m²], ≥ 0.
    pub inertia: f64,
}

impl LinkParams {
    /// A uniform slender rod: CoM at `d`, inertia `m l² / 12`.
    pub fn rod(mass: f64, length: f64, com: f64) -> Self {
        Self {
            mass,
            length,
            com,
            inertia: mass * length * length / 12.0,
        }
    }
}

/// Parameters of the planar five-link biped.
///
/// The two legs are identical by construction (one `shank`, one `thigh`):
/// the leg switch (spec Section 10) relabels the legs, so a model whose stance
/// and swing legs differed would change its physics at every step. Link
/// indices of spec Section 1 map as: 1 and 5 = `shank`, 2 and 4 = `thigh`,
/// 3 = `trunk`. The default is the table of spec Section 2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelParams {
    /// Shank (links 1 and 5); `com` measured from the foot.
    pub shank: LinkParams,
    /// Thigh (links 2 and 4); `com` measured from the knee.
    pub thigh: LinkParams,
    /// Trunk (link 3); `com` measured from the hip.
    pub trunk: LinkParams,
    /// Gravitational acceleration g [m/s²], > 0.
    pub gravity: f64,
}

impl Default for ModelParams {
    fn default() -> Self {
        Self {
            // Inertias are exactly m l² / 12 (the spec table prints them rounded
            // to 6 decimals; its golden values are computed with the exact form).
            shank: LinkParams::rod(2.23, 0.332, 0.189),
            thigh: LinkParams::rod(5.28, 0.302, 0.236),
            trunk: LinkParams::rod(14.79, 0.486, 0.243),
            gravity: 9.81,
        }
    }
}

/// An invalid model parameter. The message names the field.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ParamError {
    /// A value that must be strictly positive is not (or is not finite).
    #[error("`{field}` must be a finite number > 0, got {value}")]
    NotPositive {
        /// Dotted field path, e.g. `trunk.mass`.
        field: String,
        /// The offending value.
        value: f64,
    },
    /// A value that must be non-negative is negative (or not finite).
    #[error("`{field}` must be a finite number >= 0, got {value}")]
    Negative {
        /// Dotted field path.
        field: String,
        /// The offending value.
        value: f64,
    },
    /// The centre of mass lies outside its link.
    #[error("`{field}.com` = {com} m lies outside its link of length {length} m (must be in [0, length])")]
    ComOutsideLink {
        /// Link name.
        field: String,
        /// CoM distance.
        com: f64,
        /// Link length.
        length: f64,
    },
}

impl ModelParams {
    /// Check every field; the error names the first bad one.
    ///
    /// # Errors
    /// [`ParamError`] for a non-positive mass, length or gravity, a negative
    /// inertia, a CoM outside its link, or any non-finite value.
    pub fn validate(&self) -> Result<(), ParamError> {
        for (name, link) in [
            ("shank", &self.shank),
            ("thigh", &self.thigh),
            ("trunk", &self.trunk),
        ] {
            positive(&format!("{name}.mass"), link.mass)?;
            positive(&format!("{name}.length"), link.length)?;
            non_negative(&format!("{name}.inertia"), link.inertia)?;
            non_negative(&format!("{name}.com"), link.com)?;
            if link.com > link.length {
                return Err(ParamError::ComOutsideLink {
                    field: name.to_string(),
                    com: link.com,
                    length: link.length,
                });
            }
        }
        positive("gravity", self.gravity)
    }

    /// The five links in the order of spec Section 1 (stance shank, stance
    /// thigh, trunk, swing thigh, swing shank).
    pub fn links(&self) -> [LinkParams; 5] {
        [self.shank, self.thigh, self.trunk, self.thigh, self.shank]
    }

    /// Total mass [kg].
    pub fn total_mass(&self) -> f64 {
        2.0 * (self.shank.mass + self.thigh.mass) + self.trunk.mass
    }

    /// A copy with every mass and every inertia scaled (parameter mismatch).
    pub fn scaled(&self, trunk_mass: f64, leg_mass: f64, inertia: f64) -> Self {
        let mut p = *self;
        p.trunk.mass *= trunk_mass;
        p.shank.mass *= leg_mass;
        p.thigh.mass *= leg_mass;
        p.trunk.inertia *= inertia;
        p.shank.inertia *= inertia;
        p.thigh.inertia *= inertia;
        p
    }
}

fn positive(field: &str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ParamError::NotPositive {
            field: field.to_string(),
            value,
        })
    }
}

fn non_negative(field: &str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ParamError::Negative {
            field: field.to_string(),
            value,
        })
    }
}
