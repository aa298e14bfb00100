//! The vision task's behaviour: confidence threshold, the median filter's robustness, the
//! left/right consistency check, and the partner's identity when a bystander crosses between
//! the camera and the partner.

use moca_tasks::vision::tracker::PartnerState;
use moca_tasks::vision::triangulate::{project, Projection};
use moca_tasks::vision::{Skeleton2d, VisionConfig, VisionInput, VisionTask, KEYPOINTS, NECK};
use nalgebra::Vector3;

/// A stereo pair looking along the base's x axis from 1 m up: f = 1085 px, 0.16 m baseline,
/// 1280 x 960 (as the sim's camera).
fn rig() -> (Projection, Projection) {
    // Optical frame: z = base x, x = -base y, y = -base z.
    let k = [[1085.0, 0.0, 640.0], [0.0, 1085.0, 480.0], [0.0, 0.0, 1.0]];
    let r = [[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]];
    let p = |centre: [f64; 3]| {
        let mut rt = [[0.0; 4]; 3];
        for i in 0..3 {
            for j in 0..3 {
                rt[i][j] = r[i][j];
            }
            rt[i][3] = -(r[i][0] * centre[0] + r[i][1] * centre[1] + r[i][2] * centre[2]);
        }
        let mut out = [[0.0; 4]; 3];
        for i in 0..3 {
            for j in 0..4 {
                out[i][j] = (0..3).map(|m| k[i][m] * rt[m][j]).sum();
            }
        }
        out
    };
    (p([0.0, 0.0, 1.0]), p([0.0, -0.16, 1.0]))
}

/// A standing person's 25 keypoints at floor position `at` (base frame = world here).
fn body(at: [f64; 2]) -> [[f64; 3]; KEYPOINTS] {
    let mut s = [[0.0; 3]; KEYPOINTS];
    for (k, p) in s.iter_mut().enumerate() {
        let t = k as f64 / 24.0;
        *p = [
            at[0] + 0.05 * (t * 9.0).sin(),
            at[1] + 0.2 * (t * 13.0).cos(),
            0.1 + 1.5 * t,
        ];
    }
    s[NECK] = [at[0], at[1], 1.5];
    s
}

fn view(p: &Projection, b: &[[f64; 3]; KEYPOINTS], confidence: f64) -> Skeleton2d {
    let mut out = [[0.0; 3]; KEYPOINTS];
    for k in 0..KEYPOINTS {
        if let Some((u, v)) = project(p, &Vector3::from(b[k])) {
            out[k] = [u, v, confidence];
        }
    }
    out
}

fn task(cfg: VisionConfig) -> VisionTask {
    let (l, r) = rig();
    VisionTask::new(cfg, l, r).unwrap()
}

#[test]
fn confidence_064_is_rejected_and_066_kept() {
    let (pl, pr) = rig();
    for (confidence, seen) in [(0.64, false), (0.66, true)] {
        let mut t = task(VisionConfig {
            tracking: moca_tasks::vision::tracker::TrackerConfig {
                confirm_hits: 1,
                ..Default::default()
            },
            ..VisionConfig::default()
        });
        let b = body([3.0, 0.2]);
        let (l, r) = ([view(&pl, &b, confidence)], [view(&pr, &b, confidence)]);
        let out = t
            .step(&VisionInput {
                left: &l,
                right: &r,
                stamp_ns: 0,
                base_pose: [0.0; 3],
            })
            .unwrap();
        assert_eq!(out.people_seen > 0, seen, "confidence {confidence}");
        assert_eq!(out.position.is_some(), seen);
        if seen {
            let p = out.position.unwrap();
            assert!((p[0] - 3.0).abs() < 0.02 && (p[1] - 0.2).abs() < 0.02, "{p:?}");
        }
    }
}

#[test]
fn one_outlier_frame_does_not_move_the_keypoint_and_a_mismatch_does_not_update() {
    let (pl, pr) = rig();
    let mut t = task(VisionConfig {
        neighbour_radius: 0,
        ..VisionConfig::default()
    });
    let b = body([3.0, 0.0]);
    let mut last = None;
    for frame in 0..10u64 {
        let mut l = view(&pl, &b, 0.9);
        let r = view(&pr, &b, 0.9);
        if frame == 6 {
            // The neck 40 px off in the left view only: a left/right mismatch.
            l[NECK][1] -= 40.0;
        }
        if frame == 7 {
            // A consistent outlier: the neck 0.5 m higher in both views.
            let mut up = b;
            up[NECK][2] += 0.5;
            let (l2, r2) = (view(&pl, &up, 0.9), view(&pr, &up, 0.9));
            let out = t.step(&VisionInput {
                left: &[l2],
                right: &[r2],
                stamp_ns: frame * 40_000_000,
                base_pose: [0.0; 3],
            });
            last = out.or(last);
            continue;
        }
        let out = t.step(&VisionInput {
            left: &[l],
            right: &[r],
            stamp_ns: frame * 40_000_000,
            base_pose: [0.0; 3],
        });
        last = out.or(last);
    }
    let out = last.unwrap();
    let neck = out.keypoints[NECK];
    assert!(
        (neck[2] - 1.5).abs() < 1e-6,
        "the median ignores the one outlier frame: {neck:?}"
    );
    assert!(
        t.skips().inconsistent_keypoints >= 1,
        "the mismatch was dropped, not used"
    );
}

#[test]
fn a_bystander_crossing_in_front_never_takes_the_partners_identity() {
    let (pl, pr) = rig();
    let mut t = task(VisionConfig::default());
    let mut partner_id = None;
    let mut coasted = 0;
    let dt = 0.04;
    for frame in 0..250u64 {
        let time = frame as f64 * dt;
        let partner = [4.0, 0.3 * (time * 0.5).sin()];
        // The bystander walks across at 1.2 m/s, 0.7 m in front of the partner (inside the gate
        // of a partner unseen for a while), entering the
        // view from outside it (the partner was there first).
        let bystander = [3.3, -6.0 + 1.2 * time];
        let mut left = Vec::new();
        let mut right = Vec::new();
        // Occlusion: the partner is hidden while the bystander is within 0.5 m of the line of
        // sight (same bearing from the camera).
        let bearing = |p: [f64; 2]| p[1].atan2(p[0]);
        let hidden = (bearing(partner) - bearing(bystander)).abs() < 0.2;
        for (who, at) in [("bystander", bystander), ("partner", partner)] {
            if who == "partner" && hidden {
                continue;
            }
            let b = body(at);
            left.push(view(&pl, &b, 0.9));
            right.push(view(&pr, &b, 0.9));
        }
        // Views list people in different orders, as a detector would.
        right.reverse();
        if let Some(out) = t.step(&VisionInput {
            left: &left,
            right: &right,
            stamp_ns: (time * 1e9) as u64,
            base_pose: [0.0; 3],
        }) {
            if out.state == PartnerState::Coasting {
                coasted += 1;
            }
            if out.partner_id != 0 {
                let id = *partner_id.get_or_insert(out.partner_id);
                assert_eq!(out.partner_id, id, "identity switched at t = {time:.2} s");
                if out.state == PartnerState::Tracked {
                    let p = out.position.unwrap();
                    assert!(
                        (p[0] - 4.0).abs() < 0.1,
                        "published a position that is not the partner's: {p:?}"
                    );
                }
            }
        }
    }
    assert!(partner_id.is_some());
    assert!(coasted > 0, "the scene must really hide the partner for a while");
}

#[test]
fn bad_input_is_skipped_and_counted() {
    let (pl, pr) = rig();
    let mut t = task(VisionConfig::default());
    let b = body([3.0, 0.0]);
    let mut l = view(&pl, &b, 0.9);
    l[3][0] = f64::NAN;
    let r = view(&pr, &b, 0.9);
    let _ = t.step(&VisionInput {
        left: &[l],
        right: &[r],
        stamp_ns: 0,
        base_pose: [0.0; 3],
    });
    assert_eq!(t.skips().non_finite, 1);
    let singular = [[0.0; 4]; 3];
    let e = VisionTask::new(VisionConfig::default(), singular, pr)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("left") && e.contains("singular"), "{e}");
}

#[test]
fn triangulation_agrees_with_opencv() {
    use moca_tasks::vision::triangulate::triangulate;
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/opencv_triangulation.json"
    ))
    .unwrap();
    let fx: serde_json::Value = serde_json::from_str(&text).unwrap();
    let m = |v: &serde_json::Value| -> Projection {
        let mut p = [[0.0; 4]; 3];
        for r in 0..3 {
            for c in 0..4 {
                p[r][c] = v[r][c].as_f64().unwrap();
            }
        }
        p
    };
    let xy = |v: &serde_json::Value| (v[0].as_f64().unwrap(), v[1].as_f64().unwrap());
    let (mut worst_exact, mut worst_noisy) = (0.0f64, 0.0f64);
    let cases = fx["cases"].as_array().unwrap();
    assert!(cases.len() >= 200);
    for (k, c) in cases.iter().enumerate() {
        let ours = triangulate(&m(&c["p_left"]), &m(&c["p_right"]), xy(&c["left"]), xy(&c["right"])).unwrap();
        let cv = Vector3::new(
            c["opencv"][0].as_f64().unwrap(),
            c["opencv"][1].as_f64().unwrap(),
            c["opencv"][2].as_f64().unwrap(),
        );
        let err = (ours - cv).norm() / cv.norm().max(1.0);
        if c["kind"] == "exact" {
            worst_exact = worst_exact.max(err);
            assert!(err < 1e-9, "case {k}: ours {ours} OpenCV {cv}");
        } else {
            // Noisy pixels: both solve the same homogeneous DLT, so they agree too (to
            // OpenCV's SVD tolerance on far, ill-conditioned points).
            worst_noisy = worst_noisy.max(err);
            assert!(err < 1e-6, "case {k} (noisy): ours {ours} OpenCV {cv}");
        }
    }
    eprintln!("worst relative difference against OpenCV: exact {worst_exact:.2e}, noisy {worst_noisy:.2e}");
}

/// People seen at these floor positions, each within 5 cm.
fn seen(points: &[[f64; 2]]) -> Vec<moca_tasks::vision::tracker::Observation> {
    points
        .iter()
        .map(|p| moca_tasks::vision::tracker::Observation::at(*p, 0.05))
        .collect()
}

#[test]
fn a_lost_partner_is_not_inherited_by_whoever_appears_next() {
    use moca_tasks::vision::tracker::{Tracker, TrackerConfig};
    let mut t = Tracker::new(TrackerConfig::default());
    let mut ids = [0u32; 1];
    let step = 40_000_000u64;
    for k in 0..10 {
        t.update(k * step, &seen(&[[4.0, 0.0]]), [0.0, 0.0], &mut ids);
    }
    let partner = t.partner_id().unwrap();
    // The partner leaves the view; 3 s later someone appears 1 m from where they were.
    let mut state = PartnerState::Tracked;
    for k in 10..85 {
        state = t.update(k * step, &[], [0.0, 0.0], &mut ids);
    }
    assert_eq!(state, PartnerState::Lost);
    let state = t.update(85 * step, &seen(&[[4.5, 0.8]]), [0.0, 0.0], &mut ids);
    assert_eq!(state, PartnerState::Lost, "still lost: the newcomer is not the partner");
    assert_ne!(ids[0], partner);
    assert_eq!(
        t.partner_id(),
        Some(partner),
        "the identity is reported, not silently moved"
    );
    t.release_partner();
    for k in 86..90 {
        t.update(k * step, &seen(&[[4.5, 0.8]]), [0.0, 0.0], &mut ids);
    }
    assert_eq!(t.partner_id(), Some(ids[0]), "after release, the next confirmed person");
}

#[test]
fn a_partner_released_near_the_hand_is_not_a_far_bystander() {
    use moca_tasks::vision::tracker::{Tracker, TrackerConfig};
    let mut t = Tracker::new(TrackerConfig::default());
    let mut ids = [0u32; 3];
    // The hand is at (1, 1); the robot at the origin.
    t.release_partner_near([1.0, 1.0], 2.0);
    // A bystander 2.5 m from the hand is confirmed first; the worker appears near the hand
    // later, with a second bystander closer to the robot than the worker but farther from the
    // hand.
    for k in 0..5 {
        t.update(k * 40_000_000, &seen(&[[3.0, -0.5]]), [0.0, 0.0], &mut ids);
    }
    assert_eq!(t.partner_id(), None, "nobody within 2 m of the hand yet");
    for k in 5..10 {
        t.update(
            k * 40_000_000,
            &seen(&[[3.0, -0.4], [1.8, 1.9], [0.9, -0.8]]),
            [0.0, 0.0],
            &mut ids,
        );
    }
    assert_eq!(t.partner_id(), Some(ids[1]), "the worker near the hand");
    // Released again: a bystander walking up to the hand from afar is not taken, though
    // closer to it when both are confirmed; the worker who appears beside the hand and walks
    // off is.
    t.release_partner_near([1.0, 1.0], 2.0);
    for k in 10..40 {
        let bystander = [4.5 - 0.1 * (k - 10) as f64, 1.0];
        if k < 30 {
            t.update(k * 40_000_000, &seen(&[bystander]), [0.0, 0.0], &mut ids);
        } else {
            let worker = [2.4 + 0.05 * (k - 30) as f64, 0.4];
            t.update(k * 40_000_000, &seen(&[bystander, worker]), [0.0, 0.0], &mut ids);
        }
    }
    let worker = t.partner_id().and_then(|id| t.track(id)).map(|tr| tr.position);
    assert!(
        worker.is_some_and(|p| (p[0] - 2.85).abs() < 0.1 && (p[1] - 0.4).abs() < 0.1),
        "the worker who appeared beside the hand: {worker:?}"
    );
}
