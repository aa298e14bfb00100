//! The rigid-body algorithms over [`Model`] + [`Data`], each one function with its contract.
//! None allocates: every result lands in the preallocated [`Data`].
//!
//! Conventions: joint-space vectors are in the model's joint order; spatial quantities of a
//! joint are in that joint's frame (Pinocchio's `data.v`, `data.a`, `data.f`); `oMi` places
//! joint frames in the universe.

use crate::model::{JointKind, Model};
use crate::spatial::{skew, Force, Inertia, MassMoments, Motion, Se3};
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, Vector3};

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
    /// Motion subspace of each joint in the universe frame (world-frame algorithms).
    pub o_s: Vec<Motion>,
    /// Spatial velocity of each joint's body in the universe frame.
    pub o_v: Vec<Motion>,
    /// Spatial bias acceleration (that of `dq` at `ddq = 0`) in the universe frame.
    pub o_a: Vec<Motion>,
    /// Spatial force of each body, then of its subtree, in the universe frame.
    pub o_f: Vec<Force>,
    /// Mass moments of each body, then of its subtree, about the universe origin.
    pub o_ycrb: Vec<MassMoments>,
    /// Gravity torques `g(q)` from [`crate::terms::compute_all_terms`].
    pub gravity_torque: DVector<f64>,
    /// Coriolis and centrifugal torques `C(q, dq) dq` from [`crate::terms::compute_all_terms`].
    pub coriolis_torque: DVector<f64>,
    /// The Coriolis matrix from [`coriolis_matrix`].
    pub coriolis_matrix: DMatrix<f64>,
    /// Per-subtree sums of the Coriolis factor `B_i` ([`coriolis_matrix`]).
    pub o_bcrb: Vec<Matrix6<f64>>,
    /// Per-subtree spatial inertia matrices ([`coriolis_matrix`]).
    pub o_icrb: Vec<Matrix6<f64>>,
    /// Per joint, `(P, P K, P K^2)` with `P` the placement's rotation and `K` the cross-product
    /// matrix of a revolute axis: Rodrigues' formula then gives the joint's rotation in its
    /// parent as `P + sin(q) P K + (1 - cos(q)) P K^2`, with no product of matrices.
    rotation_basis: Vec<[Matrix3<f64>; 3]>,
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
            o_s: vec![Motion::zero(); nj],
            o_v: vec![Motion::zero(); nj],
            o_a: vec![Motion::zero(); nj],
            o_f: vec![Force::zero(); nj],
            o_ycrb: vec![MassMoments::zero(); nj],
            gravity_torque: DVector::zeros(nv),
            coriolis_torque: DVector::zeros(nv),
            coriolis_matrix: DMatrix::zeros(nv, nv),
            o_bcrb: vec![Matrix6::zeros(); nj],
            o_icrb: vec![Matrix6::zeros(); nj],
            rotation_basis: model
                .joints
                .iter()
                .map(|j| {
                    let p = j.placement.rotation;
                    match j.kind {
                        JointKind::Revolute(axis) => {
                            let k = skew(&axis);
                            [p, p * k, p * k * k]
                        }
                        JointKind::Prismatic(_) => [p, Matrix3::zeros(), Matrix3::zeros()],
                    }
                })
                .collect(),
        }
    }
}

/// Unit twist of a joint in its own frame.
pub(crate) fn subspace(kind: &JointKind) -> Motion {
    match kind {
        JointKind::Revolute(axis) => Motion::new(Vector3::zeros(), axis.into_inner()),
        JointKind::Prismatic(axis) => Motion::new(axis.into_inner(), Vector3::zeros()),
    }
}

/// Forward kinematics: `li_m_i`, `o_m_i` and the motion subspaces, in the joint frames (`s`)
/// and in the universe (`o_s`), for configuration `q`.
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &[f64]) {
    debug_assert_eq!(q.len(), model.nv());
    for i in 1..model.joints.len() {
        let j = &model.joints[i];
        let qi = q[model.idx_v(i)];
        let [p, pk, pk2] = &data.rotation_basis[i];
        data.li_m_i[i] = match j.kind {
            JointKind::Revolute(_) => {
                let (sin, cos) = qi.sin_cos();
                Se3 {
                    rotation: p + pk * sin + pk2 * (1.0 - cos),
                    translation: j.placement.translation,
                }
            }
            JointKind::Prismatic(axis) => Se3 {
                rotation: *p,
                translation: j.placement.translation + p * (axis.into_inner() * qi),
            },
        };
        data.o_m_i[i] = data.o_m_i[j.parent].compose(&data.li_m_i[i]);
        data.s[i] = subspace(&j.kind);
        data.o_s[i] = data.o_m_i[i].act_motion(&data.s[i]);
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
    let rt = o_m_f.rotation.transpose();
    data.jacobian.fill(0.0);
    let mut j = model.frames[frame].joint;
    while j != 0 {
        let col = model.idx_v(j);
        // The joint's unit twist at the universe origin, moved to the frame's origin.
        let s = &data.o_s[j];
        let (lin, ang) = match rf {
            ReferenceFrame::WorldAligned => (s.linear + s.angular.cross(&p), s.angular),
            ReferenceFrame::Local => (rt * (s.linear + s.angular.cross(&p)), rt * s.angular),
        };
        data.jacobian.fixed_view_mut::<3, 1>(0, col).copy_from(&lin);
        data.jacobian.fixed_view_mut::<3, 1>(3, col).copy_from(&ang);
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

/// The Coriolis matrix `C(q, dq)` into `data.coriolis_matrix`, factorised so that
/// `dM/dt - 2 C` is skew-symmetric (Echeandia and Wensing, "Numerical Methods to Compute the
/// Coriolis Matrix and Christoffel Symbols for Rigid-Body Systems", 2021): with world-frame
/// body Jacobians `J_i`, `C = sum_i J_i^T (I_i dJ_i + B_i J_i)` and
/// `B_i = 1/2 ((v_i x*) I_i + (I_i v_i) x-bar* - I_i (v_i x))`, summed over subtrees so that
/// each entry is one product. `C dq` equals the Coriolis vector of [`rnea`].
pub fn coriolis_matrix(model: &Model, data: &mut Data, q: &[f64], dq: &[f64]) {
    forward_kinematics(model, data, q);
    for i in 1..model.joints.len() {
        let jt = &model.joints[i];
        let s = data.o_s[i];
        let v = data.o_v[jt.parent].add(&s.scale(dq[model.idx_v(i)]));
        data.o_v[i] = v;
        // dS_i/dt = v_i x S_i, kept in o_a for this algorithm.
        data.o_a[i] = v.cross_motion(&s);
        let inertia = MassMoments::of(&data.o_m_i[i], &jt.inertia);
        let i6 = inertia.matrix();
        let momentum = inertia.mul_motion(&v);
        data.o_bcrb[i] =
            (v.cross_force_matrix() * i6 + momentum.cross_bar_matrix() - i6 * v.cross_motion_matrix()) * 0.5;
        data.o_icrb[i] = i6;
    }
    for i in (1..model.joints.len()).rev() {
        let ci = model.idx_v(i);
        let si = data.o_s[i].vector();
        let dsi = data.o_a[i].vector();
        let (ic, bc) = (data.o_icrb[i], data.o_bcrb[i]);
        // Column i, rows of i and its ancestors: S_j^T (Ic_i dS_i + Bc_i S_i).
        let col = ic * dsi + bc * si;
        // Row i, columns of its ancestors: S_i^T (Ic_i dS_j + Bc_i S_j) = (Ic_i^T S_i).dS_j + (Bc_i^T S_i).S_j.
        let ict_si = ic.transpose() * si;
        let bct_si = bc.transpose() * si;
        let mut j = i;
        while j != 0 {
            let cj = model.idx_v(j);
            let sj = data.o_s[j].vector();
            data.coriolis_matrix[(cj, ci)] = sj.dot(&col);
            if j != i {
                data.coriolis_matrix[(ci, cj)] = ict_si.dot(&data.o_a[j].vector()) + bct_si.dot(&sj);
            }
            j = model.joints[j].parent;
        }
        let parent = model.joints[i].parent;
        if parent != 0 {
            data.o_icrb[parent] += ic;
            data.o_bcrb[parent] += bc;
        }
    }
    // Entries of joints on different branches stay zero: no body moves with both.
}

/// Kinetic energy `1/2 sum_i v_i . I_i v_i`, from the bodies' velocities (independent of
/// [`crba`], so that it can check it).
pub fn kinetic_energy(model: &Model, data: &mut Data, q: &[f64], dq: &[f64]) -> f64 {
    forward_kinematics(model, data, q);
    let mut energy = 0.0;
    for i in 1..model.joints.len() {
        let jt = &model.joints[i];
        let v = data.li_m_i[i]
            .act_inv_motion(&data.v[jt.parent])
            .add(&data.s[i].scale(dq[model.idx_v(i)]));
        data.v[i] = v;
        energy += 0.5 * v.dot(&jt.inertia.mul_motion(&v));
    }
    energy
}

/// Potential energy in the model's gravity, zero at the universe origin:
/// `-sum_i m_i g . c_i`. Needs [`forward_kinematics`] first.
pub fn potential_energy(model: &Model, data: &Data) -> f64 {
    (1..model.joints.len())
        .map(|i| {
            let y = &model.joints[i].inertia;
            -y.mass * model.gravity.dot(&data.o_m_i[i].act_point(&y.com))
        })
        .sum()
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
    #[allow(clippy::needless_range_loop)] // parallel arrays, indexed alike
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
}
