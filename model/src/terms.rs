//! The terms a torque controller needs each cycle, `M(q)`, `g(q)` and `C(q, dq) dq`, in one
//! forward and one backward pass over the tree, with every spatial quantity in the universe
//! frame (as Pinocchio's world-convention CRBA): the backward pass then needs no change of
//! frame, only sums, and the mass matrix is a dot product per entry.

use crate::algorithms::{forward_kinematics, Data};
use crate::model::Model;
use crate::spatial::MassMoments;

/// Fills `data.mass_matrix` (both triangles), `data.gravity_torque` and
/// `data.coriolis_torque` (`C(q, dq) dq`) for `q`, `dq`; also leaves the forward kinematics
/// (`o_m_i`), so that [`crate::algorithms::frame_jacobian`] and
/// [`crate::algorithms::frame_placement`] can follow without recomputing it. Allocates nothing.
pub fn compute_all_terms(model: &Model, data: &mut Data, q: &[f64], dq: &[f64]) {
    debug_assert_eq!(dq.len(), model.nv());
    forward_kinematics(model, data, q);
    for i in 1..model.joints.len() {
        let jt = &model.joints[i];
        let qd = dq[model.idx_v(i)];
        let s = data.o_s[i];
        let v = data.o_v[jt.parent].add(&s.scale(qd));
        let a = data.o_a[jt.parent].add(&v.cross_motion(&s).scale(qd));
        let y = MassMoments::of(&data.o_m_i[i], &jt.inertia);
        data.o_f[i] = y.mul_motion(&a).add(&v.cross_force(&y.mul_motion(&v)));
        data.o_v[i] = v;
        data.o_a[i] = a;
        data.o_ycrb[i] = y;
    }
    for i in (1..model.joints.len()).rev() {
        let ci = model.idx_v(i);
        let s = data.o_s[i];
        let yc = data.o_ycrb[i];
        data.coriolis_torque[ci] = s.dot(&data.o_f[i]);
        // The weight of the subtree and its moment about the origin: yc * (-gravity, 0).
        let lift = -model.gravity;
        data.gravity_torque[ci] = s.linear.dot(&(lift * yc.mass)) + s.angular.dot(&yc.first.cross(&lift));
        let f = yc.mul_motion(&s);
        data.mass_matrix[(ci, ci)] = s.dot(&f);
        let mut j = model.joints[i].parent;
        while j != 0 {
            let cj = model.idx_v(j);
            let mij = data.o_s[j].dot(&f);
            data.mass_matrix[(ci, cj)] = mij;
            data.mass_matrix[(cj, ci)] = mij;
            j = model.joints[j].parent;
        }
        let parent = model.joints[i].parent;
        if parent != 0 {
            data.o_ycrb[parent] = data.o_ycrb[parent].add(&yc);
            data.o_f[parent] = data.o_f[parent].add(&data.o_f[i]);
        }
    }
}
