//! The rigid-body algorithms over [`Model`] + [`Data`], each one function with its contract.
//! None allocates: every result lands in the preallocated [`Data`].
//!
//! Conventions: joint-space vectors are in the model's joint order; spatial quantities of a
//! joint are in that joint's frame (Pinocchio's `data.v`, `data.a`, `data.f`); `oMi` places
//! joint frames in the universe.

use crate::model::{JointKind, Model};
use crate::spatial::{Force, Inertia, Motion, Se3};
use nalgebra::{DMatrix, DVector, Vector3};

/// The workspace of the algorithms, sized once for a model.
#[derive(Debug, Clone)]
pub struct Data {
    /// Joint placement relative to its parent at the current q.
    pub li_m_i: Vec<Se3>,
    /// Joint placement in the universe.
    pub o_m_i: Vec<Se3>,
    /// Frame placements in the universe (after [`update_frame_placements`]).
    pub o_m_f: Vec<Se3>,
    /// Spatial velocity of each joint, in its frame.
    pub v: Vec<Motion>,
    /// Spatial acceleration (with gravity as a base acceleration, for RNEA), in the joint frame.
    pub a: Vec<Motion>,
    /// Spatial force transmitted by each joint, in its frame.
    pub f: Vec<Force>,
    /// Motion subspace of each joint (its unit twist), in its frame.
    pub s: Vec<Motion>,
    /// Composite inertias (CRBA).
    pub ycrb: Vec<Inertia>,
    /// Joint torques from [`rnea`].
    pub tau: DVector<f64>,
    /// Joint-space inertia matrix from [`crba`] (both triangles filled).
    pub mass_matrix: DMatrix<f64>,
    /// Frame Jacobian from [`frame_jacobian`] (6 x nv, linear rows first).
    pub jacobian: DMatrix<f64>,
}

impl Data {
    /// A workspace for `model`.
    pub fn new(model: &Model) -> Self {
        let nj = model.joints.len();
        let nv = model.nv();
        Self {
            li_m_i: vec![Se3::identity(); nj],
            o_m_i: vec![Se3::identity(); nj],
            o_m_f: vec![Se3::identity(); model.frames.len()],
            v: vec![Motion::zero(); nj],
            a: vec![Motion::zero(); nj],
            f: vec![Force::zero(); nj],
            s: vec![Motion::zero(); nj],
            ycrb: vec![Inertia::zero(); nj],
            tau: DVector::zeros(nv),
            mass_matrix: DMatrix::zeros(nv, nv),
            jacobian: DMatrix::zeros(6, nv),
        }
    }
}

/// Unit twist of a joint in its own frame.
fn subspace(kind: &JointKind) -> Motion {
    match kind {
        JointKind::Revolute(axis) => Motion::new(Vector3::zeros(), axis.into_inner()),
        JointKind::Prismatic(axis) => Motion::new(axis.into_inner(), Vector3::zeros()),
    }
}

/// The joint's own motion at position `qi`.
fn joint_transform(kind: &JointKind, qi: f64) -> Se3 {
    match kind {
        JointKind::Revolute(axis) => Se3::rotation_about(axis, qi),
        JointKind::Prismatic(axis) => Se3::translation(axis.into_inner() * qi),
    }
}

/// Forward kinematics: `li_m_i`, `o_m_i` and the motion subspaces for configuration `q`.
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &[f64]) {
    debug_assert_eq!(q.len(), model.nv());
    for i in 1..model.joints.len() {
        let j = &model.joints[i];
        data.li_m_i[i] = j.placement.compose(&joint_transform(&j.kind, q[model.idx_v(i)]));
        data.o_m_i[i] = data.o_m_i[j.parent].compose(&data.li_m_i[i]);
        data.s[i] = subspace(&j.kind);
    }
}

/// Places every frame in the universe; needs [`forward_kinematics`] first.
pub fn update_frame_placements(model: &Model, data: &mut Data) {
    for (k, f) in model.frames.iter().enumerate() {
        data.o_m_f[k] = data.o_m_i[f.joint].compose(&f.placement);
    }
}

/// Placement of frame `frame` in the universe; needs [`forward_kinematics`] first.
pub fn frame_placement(model: &Model, data: &Data, frame: usize) -> Se3 {
    let f = &model.frames[frame];
    data.o_m_i[f.joint].compose(&f.placement)
}

/// In which frame a Jacobian's rows are expressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReferenceFrame {
    /// Velocity of the frame's origin and angular velocity, in the universe's axes
    /// (Pinocchio `LOCAL_WORLD_ALIGNED`).
    WorldAligned,
    /// The same in the frame's own axes (Pinocchio `LOCAL`).
    Local,
}

/// The geometric Jacobian of frame `frame` into `data.jacobian` (6 x nv, linear rows first):
/// `[v; w] = J dq`. Needs [`forward_kinematics`] first.
pub fn frame_jacobian(model: &Model, data: &mut Data, frame: usize, rf: ReferenceFrame) {
    let o_m_f = frame_placement(model, data, frame);
    let p = o_m_f.translation;
    data.jacobian.fill(0.0);
    let mut j = model.frames[frame].joint;
    while j != 0 {
        let col = model.idx_v(j);
        let o = &data.o_m_i[j];
        let (mut lin, mut ang) = match &model.joints[j].kind {
            JointKind::Revolute(axis) => {
                let w = o.rotation * axis.into_inner();
                (w.cross(&(p - o.translation)), w)
            }
            JointKind::Prismatic(axis) => (o.rotation * axis.into_inner(), Vector3::zeros()),
        };
        if rf == ReferenceFrame::Local {
            let rt = o_m_f.rotation.transpose();
            lin = rt * lin;
            ang = rt * ang;
        }
        for r in 0..3 {
            data.jacobian[(r, col)] = lin[r];
            data.jacobian[(r + 3, col)] = ang[r];
        }
        j = model.joints[j].parent;
    }
}

/// Recursive Newton-Euler: `data.tau = M(q) ddq + C(q, dq) dq + g(q)`, with the model's gravity.
pub fn rnea(model: &Model, data: &mut Data, q: &[f64], dq: &[f64], ddq: &[f64]) {
    forward_kinematics(model, data, q);
    // Gravity enters as an upward acceleration of the universe.
    data.v[0] = Motion::zero();
    data.a[0] = Motion::new(-model.gravity, Vector3::zeros());
    for i in 1..model.joints.len() {
        let jt = &model.joints[i];
        let k = model.idx_v(i);
        let vj = data.s[i].scale(dq[k]);
        let m = data.li_m_i[i];
        data.v[i] = m.act_inv_motion(&data.v[jt.parent]).add(&vj);
        data.a[i] = m
            .act_inv_motion(&data.a[jt.parent])
            .add(&data.s[i].scale(ddq[k]))
            .add(&data.v[i].cross_motion(&vj));
        let y = &jt.inertia;
        data.f[i] = y
            .mul_motion(&data.a[i])
            .add(&data.v[i].cross_force(&y.mul_motion(&data.v[i])));
    }
    for i in (1..model.joints.len()).rev() {
        data.tau[model.idx_v(i)] = data.s[i].dot(&data.f[i]);
        let parent = model.joints[i].parent;
        if parent != 0 {
            let fp = data.li_m_i[i].act_force(&data.f[i]);
            data.f[parent] = data.f[parent].add(&fp);
        }
    }
}

/// Composite-rigid-body algorithm: `data.mass_matrix = M(q)`, symmetric, both triangles.
pub fn crba(model: &Model, data: &mut Data, q: &[f64]) {
    forward_kinematics(model, data, q);
    for i in 1..model.joints.len() {
        data.ycrb[i] = model.joints[i].inertia;
    }
    for i in (1..model.joints.len()).rev() {
        let mut f = data.ycrb[i].mul_motion(&data.s[i]);
        let ci = model.idx_v(i);
        data.mass_matrix[(ci, ci)] = data.s[i].dot(&f);
        let mut j = i;
        while model.joints[j].parent != 0 {
            f = data.li_m_i[j].act_force(&f);
            j = model.joints[j].parent;
            let cj = model.idx_v(j);
            let mij = data.s[j].dot(&f);
            data.mass_matrix[(ci, cj)] = mij;
            data.mass_matrix[(cj, ci)] = mij;
        }
        let parent = model.joints[i].parent;
        if parent != 0 {
            let carried = data.li_m_i[i].act_inertia(&data.ycrb[i]);
            data.ycrb[parent] = data.ycrb[parent].add(&carried);
        }
    }
}

/// The gravity torques `g(q)` into `data.tau`.
pub fn gravity(model: &Model, data: &mut Data, q: &[f64], zeros: &[f64]) {
    rnea(model, data, q, zeros, zeros);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Model;

    fn arm() -> Model {
        Model::from_urdf_str(include_str!("../../config/robots/panda_arm.urdf")).unwrap()
    }

    const READY: [f64; 7] = [
        0.0,
        -std::f64::consts::FRAC_PI_4,
        0.0,
        -3.0 * std::f64::consts::FRAC_PI_4,
        0.0,
        std::f64::consts::FRAC_PI_2,
        std::f64::consts::FRAC_PI_4,
    ];

    /// REFERENCE.md's spot values (two independent implementations agreed to 1e-6).
    #[test]
    fn reference_spot_values() {
        let m = arm();
        let mut d = Data::new(&m);
        let flange = m.frame_id("panda_link8").unwrap();
        let zeros = [0.0; 7];
        forward_kinematics(&m, &mut d, &zeros);
        let p = frame_placement(&m, &d, flange).translation;
        assert!((p - Vector3::new(0.088, 0.0, 0.926)).norm() < 1e-9, "{p}");
        gravity(&m, &mut d, &zeros, &zeros);
        let want = [0.0, -3.4333, 0.0, -3.2561, 0.0, 1.6936, 0.0];
        for k in 0..7 {
            assert!(
                (d.tau[k] - want[k]).abs() < 1e-4,
                "g[{k}] = {} want {}",
                d.tau[k],
                want[k]
            );
        }
        forward_kinematics(&m, &mut d, &READY);
        let p = frame_placement(&m, &d, flange).translation;
        assert!((p - Vector3::new(0.30689, 0.0, 0.59028)).norm() < 1e-5, "{p}");
    }

    #[test]
    fn crba_matches_rnea_columns() {
        let m = arm();
        let mut d = Data::new(&m);
        let q = [0.3, -0.7, 0.2, -2.0, 0.4, 1.8, -0.6];
        let zeros = [0.0; 7];
        crba(&m, &mut d, &q);
        let mm = d.mass_matrix.clone();
        assert!((&mm - mm.transpose()).norm() < 1e-14);
        gravity(&m, &mut d, &q, &zeros);
        let g = d.tau.clone();
        for i in 0..7 {
            let mut e = [0.0; 7];
            e[i] = 1.0;
            rnea(&m, &mut d, &q, &zeros, &e);
            for r in 0..7 {
                assert!((d.tau[r] - g[r] - mm[(r, i)]).abs() < 1e-12, "M[{r},{i}]");
            }
        }
        assert!(mm.clone().cholesky().is_some(), "M must be positive definite");
    }

    #[test]
    fn jacobian_matches_finite_differences_of_fk() {
        let m = Model::from_urdf_str(include_str!("../../config/robots/panda.urdf")).unwrap();
        let mut d = Data::new(&m);
        let tcp = m.frame_id("panda_hand_tcp").unwrap();
        let q = [0.1, -0.5, 0.3, -1.9, -0.2, 1.4, 0.7];
        forward_kinematics(&m, &mut d, &q);
        frame_jacobian(&m, &mut d, tcp, ReferenceFrame::WorldAligned);
        let jac = d.jacobian.clone();
        let h = 1e-6;
        for k in 0..7 {
            let mut qp = q;
            let mut qm = q;
            qp[k] += h;
            qm[k] -= h;
            forward_kinematics(&m, &mut d, &qp);
            let tp = frame_placement(&m, &d, tcp);
            forward_kinematics(&m, &mut d, &qm);
            let tm = frame_placement(&m, &d, tcp);
            let dp = (tp.translation - tm.translation) / (2.0 * h);
            // Angular velocity from dR R^T (skew part).
            let dr = (tp.rotation - tm.rotation) / (2.0 * h);
            let w = dr * ((tp.rotation + tm.rotation) * 0.5).transpose();
            let wv = Vector3::new(w[(2, 1)] - w[(1, 2)], w[(0, 2)] - w[(2, 0)], w[(1, 0)] - w[(0, 1)]) * 0.5;
            for r in 0..3 {
                assert!((jac[(r, k)] - dp[r]).abs() < 1e-8, "J lin [{r},{k}]");
                assert!((jac[(r + 3, k)] - wv[r]).abs() < 1e-8, "J ang [{r},{k}]");
            }
        }
    }
}
