//! Two-view triangulation by the linear DLT (as OpenCV's `triangulatePoints`): for each view
//! the rows `u P3 - P1` and `v P3 - P2`, and the point is the right singular vector of the
//! smallest singular value of that 4x4 system. Computed as the eigenvector of the smallest
//! eigenvalue of `A^T A` by inverse iteration started from the inhomogeneous least-squares
//! solution, which converges in a couple of steps because triangulation is well separated
//! (the smallest eigenvalue is near 0, the next is not); no SVD, no allocation.

use nalgebra::{Matrix3, Matrix3x4, Vector3, Vector4};

/// A 3x4 projection matrix, row-major.
pub type Projection = [[f64; 4]; 3];

/// A projection that cannot be used, and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProjectionError {
    /// A non-finite entry.
    #[error("projection matrix has a non-finite entry")]
    NonFinite,
    /// The left 3x3 block is singular: not a camera.
    #[error("projection matrix is singular (its left 3x3 block has no inverse)")]
    Singular,
}

/// Checks that `p` is a camera: finite, with an invertible left 3x3 block.
pub fn validate(p: &Projection) -> Result<(), ProjectionError> {
    if !p.iter().flatten().all(|v| v.is_finite()) {
        return Err(ProjectionError::NonFinite);
    }
    let m = Matrix3::from_fn(|r, c| p[r][c]);
    let scale = m.norm();
    if scale == 0.0 || m.determinant().abs() <= 1e-12 * scale.powi(3) {
        return Err(ProjectionError::Singular);
    }
    Ok(())
}

/// `P X` for a point, as pixel coordinates; `None` behind the camera.
pub fn project(p: &Projection, x: &Vector3<f64>) -> Option<(f64, f64)> {
    let m = Matrix3x4::from_fn(|r, c| p[r][c]);
    let h = m * Vector4::new(x.x, x.y, x.z, 1.0);
    (h.z > 0.0).then(|| (h.x / h.z, h.y / h.z))
}

/// The DLT point of the pixel `a` in view `p1` and `b` in view `p2`; `None` when the rays
/// are degenerate (the point at infinity, or no solution).
pub fn triangulate(p1: &Projection, p2: &Projection, a: (f64, f64), b: (f64, f64)) -> Option<Vector3<f64>> {
    let row = |p: &Projection, x: f64, r: usize| {
        Vector4::new(
            x * p[2][0] - p[r][0],
            x * p[2][1] - p[r][1],
            x * p[2][2] - p[r][2],
            x * p[2][3] - p[r][3],
        )
    };
    let rows = [row(p1, a.0, 0), row(p1, a.1, 1), row(p2, b.0, 0), row(p2, b.1, 1)];
    let mut ata = [[0.0f64; 4]; 4];
    for r in &rows {
        for i in 0..4 {
            for j in i..4 {
                ata[i][j] += r[i] * r[j];
            }
        }
    }
    for i in 1..4 {
        let (upper, lower) = ata.split_at_mut(i);
        for (j, row) in upper.iter().enumerate() {
            lower[0][j] = row[i];
        }
    }
    // Inverse iteration on A^T A + eps I (eps keeps it positive definite when the data are
    // exact and the smallest eigenvalue is 0).
    let trace = ata[0][0] + ata[1][1] + ata[2][2] + ata[3][3];
    let eps = 1e-14 * trace.max(f64::MIN_POSITIVE);
    for (i, row) in ata.iter_mut().enumerate() {
        row[i] += eps;
    }
    let l = cholesky::<4>(&ata)?;
    // Start: the inhomogeneous solution (X, 1), from the 3x3 normal equations, whose
    // Cholesky factor is the 4x4 one's leading block.
    let l3 = [
        [l[0][0], 0.0, 0.0],
        [l[1][0], l[1][1], 0.0],
        [l[2][0], l[2][1], l[2][2]],
    ];
    let x = solve::<3>(&l3, &[-ata[0][3], -ata[1][3], -ata[2][3]]);
    let mut v = [x[0], x[1], x[2], 1.0];
    // Each solve scales the vector by up to 1 / eps; it is rescaled by its largest entry
    // (the direction is what converges).
    for _ in 0..3 {
        v = solve::<4>(&l, &v);
        let largest = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        if !(largest.is_finite() && largest > 0.0) {
            return None;
        }
        let inv = 1.0 / largest;
        v.iter_mut().for_each(|x| *x *= inv);
    }
    let v = Vector4::from(v);
    if v.w.abs() < 1e-12 {
        return None;
    }
    let x = Vector3::new(v.x / v.w, v.y / v.w, v.z / v.w);
    x.iter().all(|c| c.is_finite()).then_some(x)
}

/// The lower Cholesky factor of a small SPD matrix, with its diagonal inverted (so that
/// solves multiply instead of divide); `None` if it is not positive definite.
#[inline]
fn cholesky<const N: usize>(a: &[[f64; N]; N]) -> Option<[[f64; N]; N]> {
    let mut l = [[0.0; N]; N];
    for i in 0..N {
        for j in 0..=i {
            let s = a[i][j] - l[i][..j].iter().zip(&l[j][..j]).map(|(x, y)| x * y).sum::<f64>();
            if i == j {
                if s <= 0.0 || !s.is_finite() {
                    return None;
                }
                l[i][i] = 1.0 / s.sqrt();
            } else {
                l[i][j] = s * l[j][j];
            }
        }
    }
    Some(l)
}

/// Solves `L L^T x = b` with the factor of [`cholesky`] (inverted diagonal).
#[inline]
fn solve<const N: usize>(l: &[[f64; N]; N], b: &[f64; N]) -> [f64; N] {
    let mut y = *b;
    for i in 0..N {
        for k in 0..i {
            y[i] -= l[i][k] * y[k];
        }
        y[i] *= l[i][i];
    }
    for i in (0..N).rev() {
        for k in i + 1..N {
            y[i] -= l[k][i] * y[k];
        }
        y[i] *= l[i][i];
    }
    y
}

/// The sum of the squared reprojection errors (px^2) of `x` against `a` and `b`: for a
/// rectified pair its mean over many points is the pixel noise's variance (the rows disagree
/// by the two views' noise; the point splits the difference).
pub fn reprojection_sq(p1: &Projection, p2: &Projection, x: &Vector3<f64>, a: (f64, f64), b: (f64, f64)) -> f64 {
    match (project(p1, x), project(p2, x)) {
        (Some(pa), Some(pb)) => {
            (pa.0 - a.0).powi(2) + (pa.1 - a.1).powi(2) + (pb.0 - b.0).powi(2) + (pb.1 - b.1).powi(2)
        }
        _ => f64::INFINITY,
    }
}

/// What a stereo pair's triangulation error depends on: the left camera's optical centre,
/// its focal length and the baseline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoGeometry {
    /// The left camera's optical centre in the frame the projections map from (m).
    pub centre: Vector3<f64>,
    /// The left camera's horizontal focal length (px).
    pub focal_px: f64,
    /// The distance between the two optical centres (m).
    pub baseline: f64,
}

impl StereoGeometry {
    /// Of a validated pair; `None` when the optical centres coincide.
    pub fn of(p1: &Projection, p2: &Projection) -> Option<Self> {
        let centre = |p: &Projection| {
            let m = Matrix3::from_fn(|r, c| p[r][c]);
            Some(m.try_inverse()? * -Vector3::new(p[0][3], p[1][3], p[2][3]))
        };
        let (c1, c2) = (centre(p1)?, centre(p2)?);
        // M M^T = K K^T for M = K R, scaled so that its last entry is 1: f_x^2 + c_x^2 (no skew).
        let m = Matrix3::from_fn(|r, c| p1[r][c]);
        let mmt = m * m.transpose();
        let scale = mmt[(2, 2)];
        let focal_px = (mmt[(0, 0)] / scale - (mmt[(0, 2)] / scale).powi(2)).sqrt();
        let baseline = (c2 - c1).norm();
        (baseline > 0.0 && focal_px.is_finite() && focal_px > 0.0).then_some(Self {
            centre: c1,
            focal_px,
            baseline,
        })
    }

    /// The standard deviations (m) of a point triangulated at `range` (m, from the left
    /// camera) with pixel noise `sigma_px` in every coordinate: along the line of sight
    /// (the disparity's error, `range^2 sqrt(2) sigma / (f b)`) and across it.
    pub fn point_sigmas(&self, range: f64, sigma_px: f64) -> (f64, f64) {
        let along = range * range * std::f64::consts::SQRT_2 * sigma_px / (self.focal_px * self.baseline);
        (along, range * sigma_px / self.focal_px)
    }
}

/// The larger of the two reprojection errors (px) of `x` against `a` and `b`.
pub fn reprojection_error(p1: &Projection, p2: &Projection, x: &Vector3<f64>, a: (f64, f64), b: (f64, f64)) -> f64 {
    match (project(p1, x), project(p2, x)) {
        (Some(pa), Some(pb)) => ((pa.0 - a.0).hypot(pa.1 - a.1)).max((pb.0 - b.0).hypot(pb.1 - b.1)),
        _ => f64::INFINITY,
    }
}

/// The paper's neighbour averaging: the detection and its neighbours in a `(2 r + 1)^2`
/// pixel square (the same offset in both views) triangulated and averaged. `r = 0` is the
/// plain DLT.
pub fn triangulate_averaged(
    p1: &Projection,
    p2: &Projection,
    a: (f64, f64),
    b: (f64, f64),
    radius: i32,
) -> Option<Vector3<f64>> {
    let mut sum = Vector3::zeros();
    let mut n = 0.0;
    for du in -radius..=radius {
        for dv in -radius..=radius {
            let (du, dv) = (f64::from(du), f64::from(dv));
            if let Some(x) = triangulate(p1, p2, (a.0 + du, a.1 + dv), (b.0 + du, b.1 + dv)) {
                sum += x;
                n += 1.0;
            }
        }
    }
    (n > 0.0).then(|| sum / n)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cameras() -> (Projection, Projection) {
        // f = 800, c = (320, 240); the right camera 0.16 m to the right.
        let k = [[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]];
        let p = |tx: f64| {
            let mut m = [[0.0; 4]; 3];
            for r in 0..3 {
                for c in 0..3 {
                    m[r][c] = k[r][c];
                }
                m[r][3] = k[r][0] * tx;
            }
            m
        };
        (p(0.0), p(-0.16))
    }

    #[test]
    fn exact_projections_come_back() {
        let (p1, p2) = cameras();
        let x = Vector3::new(0.3, -0.2, 3.5);
        let (a, b) = (project(&p1, &x).unwrap(), project(&p2, &x).unwrap());
        let y = triangulate(&p1, &p2, a, b).unwrap();
        assert!((y - x).norm() < 1e-10, "{y}");
        assert!(reprojection_error(&p1, &p2, &y, a, b) < 1e-8);
        let avg = triangulate_averaged(&p1, &p2, a, b, 1).unwrap();
        assert!((avg - x).norm() < 0.01, "neighbour averaging stays near: {avg}");
    }

    #[test]
    fn bad_cameras_are_named() {
        let (mut p, _) = cameras();
        p[1][1] = f64::NAN;
        assert_eq!(validate(&p), Err(ProjectionError::NonFinite));
        let zero = [[0.0; 4]; 3];
        assert_eq!(validate(&zero), Err(ProjectionError::Singular));
        assert!(validate(&cameras().0).is_ok());
    }
}
