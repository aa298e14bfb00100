//! The per-cycle bundle (FK, frame Jacobian, M, g, C dq) allocates nothing after `Data` is
//! built, for the arm and for the whole body; nor does the Coriolis matrix.

use moca_model::algorithms::{coriolis_matrix, frame_jacobian, frame_placement, ReferenceFrame};
use moca_model::spatial::{Inertia, Se3};
use moca_model::terms::compute_all_terms;
use moca_model::{Data, MobileBase, Model};
use moca_testkit::{allocations_in, CountingAllocator};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

fn check(model: &Model) {
    let mut data = Data::new(model);
    let tcp = model.frame_id("panda_hand_tcp").unwrap();
    let mut q = vec![0.1; model.nv()];
    let dq = vec![0.2; model.nv()];
    let mut checksum = 0.0;
    let n = allocations_in(|| {
        for k in 0..1000 {
            q[0] = k as f64 * 1e-3;
            compute_all_terms(model, &mut data, &q, &dq);
            let tcp_pose = frame_placement(model, &data, tcp);
            frame_jacobian(model, &mut data, tcp, ReferenceFrame::WorldAligned);
            coriolis_matrix(model, &mut data, &q, &dq);
            checksum += tcp_pose.translation.x + data.jacobian[(0, 0)] + data.mass_matrix[(0, 0)];
        }
    });
    assert!(checksum.is_finite());
    assert_eq!(n, 0, "{}: allocations in 1000 cycles", model.name);
}

#[test]
fn the_bundle_allocates_nothing() {
    let arm = Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/robots/panda.urdf")).unwrap();
    check(&arm);
    let base = MobileBase {
        mount: Se3::identity(),
        inertia: Inertia::zero(),
        velocity_limits: [1.5, 1.5, 3.0],
    };
    check(&arm.on_mobile_base(&base).unwrap());
}
