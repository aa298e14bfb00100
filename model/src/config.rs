//! The robot description beside the URDF: where the arm sits on the mobile base, the base's
//! own inertia and its speed limits (`config/robots/mobile_base.toml`), validated into a
//! [`MobileBase`].

use crate::model::MobileBase;
use crate::spatial::{Inertia, Se3};
use nalgebra::{Matrix3, Vector3};
use serde::Deserialize;

/// The project's Panda with hand and TCP frame (`config/robots/panda.urdf`, built in).
pub const PANDA_URDF: &str = include_str!("../../config/robots/panda.urdf");

/// The project's mobile-base description (the file's text, built into the binary).
pub const DEFAULT_MOBILE_BASE: &str = include_str!("../../config/robots/mobile_base.toml");

/// `mobile_base.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MobileBaseConfig {
    /// Placement of the arm's root link in the base frame.
    pub mount: Pose,
    /// The base body.
    pub body: Body,
    /// Speed limits of the virtual joints `[x, y, yaw]` (m/s, m/s, rad/s).
    pub velocity_limits: [f64; 3],
}

/// A placement as URDF writes one.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    /// Translation (m).
    pub xyz: [f64; 3],
    /// Roll, pitch, yaw about fixed axes (rad).
    pub rpy: [f64; 3],
}

/// A rigid body's inertia in the base frame.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Body {
    /// Mass (kg); 0 models the arm on a massless base.
    pub mass: f64,
    /// Centre of mass (m).
    pub com: [f64; 3],
    /// Rotational inertia about the centre of mass, `[ixx, ixy, ixz, iyy, iyz, izz]` (kg m^2).
    pub inertia: [f64; 6],
}

/// A description that cannot become a base; names the key.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Not TOML, or not this shape.
    #[error(transparent)]
    Parse(#[from] toml::de::Error),
    /// A number that is not finite (`nan`, `inf`).
    #[error(transparent)]
    NotFinite(#[from] crate::values::NotFinite),
    /// A value out of its range.
    #[error("`{key}` = {value}: {reason}")]
    Range {
        /// Dotted key.
        key: &'static str,
        /// The value as written.
        value: String,
        /// What it must be.
        reason: &'static str,
    },
}

impl MobileBaseConfig {
    /// Parses and validates a description.
    pub fn parse(text: &str) -> Result<MobileBaseConfig, ConfigError> {
        let cfg: MobileBaseConfig = toml::from_str(text)?;
        if let Some(e) = crate::values::first_not_finite(text) {
            return Err(e.into());
        }
        cfg.validate()?;
        Ok(cfg)
    }

    fn validate(&self) -> Result<(), ConfigError> {
        let range = |key, value: String, reason| Err(ConfigError::Range { key, value, reason });
        if !self.mount.xyz.iter().chain(&self.mount.rpy).all(|v| v.is_finite()) {
            return range("mount", format!("{:?}", self.mount), "every number must be finite");
        }
        if !(self.body.mass.is_finite() && self.body.mass >= 0.0) {
            return range("body.mass", self.body.mass.to_string(), "must be finite and >= 0");
        }
        if !self.body.com.iter().chain(&self.body.inertia).all(|v| v.is_finite()) {
            return range("body", format!("{:?}", self.body), "every number must be finite");
        }
        let i = self.inertia_matrix();
        let eig = i.symmetric_eigen().eigenvalues;
        let (a, b, c) = (eig[0], eig[1], eig[2]);
        let tol = 1e-12 * (1.0 + a.abs() + b.abs() + c.abs());
        if eig.min() < -tol || a + b < c - tol || b + c < a - tol || a + c < b - tol {
            return range(
                "body.inertia",
                format!("{:?}", self.body.inertia),
                "must be positive semi-definite and satisfy the triangle inequality of principal moments",
            );
        }
        if !self.velocity_limits.iter().all(|v| v.is_finite() && *v > 0.0) {
            return range(
                "velocity_limits",
                format!("{:?}", self.velocity_limits),
                "must be three finite numbers > 0",
            );
        }
        Ok(())
    }

    fn inertia_matrix(&self) -> Matrix3<f64> {
        let [xx, xy, xz, yy, yz, zz] = self.body.inertia;
        Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz)
    }

    /// The model's view of it.
    pub fn mobile_base(&self) -> MobileBase {
        MobileBase {
            mount: Se3::from_xyz_rpy(self.mount.xyz, self.mount.rpy),
            inertia: Inertia {
                mass: self.body.mass,
                com: Vector3::from(self.body.com),
                inertia: self.inertia_matrix(),
            },
            velocity_limits: self.velocity_limits,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_project_description_is_valid() {
        let cfg = MobileBaseConfig::parse(DEFAULT_MOBILE_BASE).unwrap();
        assert!(cfg.mobile_base().mount.translation.z > 0.0);
    }

    #[test]
    fn errors_name_the_key() {
        let bad = DEFAULT_MOBILE_BASE.replace("velocity_limits = [1.5, 1.5, 3.0]", "velocity_limits = [1.5, 0.0, 3.0]");
        let e = MobileBaseConfig::parse(&bad).unwrap_err().to_string();
        assert!(e.contains("velocity_limits"), "{e}");
        let e = MobileBaseConfig::parse(&format!("{DEFAULT_MOBILE_BASE}\nwheels = 4\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("wheels"), "{e}");
        let bad = DEFAULT_MOBILE_BASE.replace("mass = 0.0", "mass = -1.0");
        let e = MobileBaseConfig::parse(&bad).unwrap_err().to_string();
        assert!(e.contains("body.mass"), "{e}");
    }
}
