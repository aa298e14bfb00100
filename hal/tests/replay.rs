//! Reading what users have: real OpenPose BODY_25 output, ROS camera_info and KITTI
//! calibrations, replayed directories; and the errors for files that are wrong.

use moca_hal::calibration::{parse_kitti, parse_ros_camera_info, read_calibration};
use moca_hal::devices::StereoCamera;
use moca_hal::replay::{parse_openpose, OpenPoseReplay};
use moca_msgs::{Skeleton2d, StereoFrame, View};
use std::path::Path;

const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/openpose");

/// The fixture `name`, read and parsed.
fn fixture(name: &str) -> Vec<Skeleton2d> {
    let path = Path::new(FIXTURES).join(name);
    parse_openpose(&std::fs::read_to_string(&path).unwrap(), &path).unwrap()
}

#[test]
fn a_real_openpose_file_is_read_into_its_keypoints() {
    // Real OpenPose 1.2 output from trettenbrein/OpenPoseR (demo/data/du_wohn_wo, frame 0);
    // see tests/fixtures/openpose/README.md.
    let view = fixture("du_wohn_wo_000000000000_keypoints.json");
    assert_eq!(view.len(), 1);
    let p = &view[0];
    assert_eq!(p[0], [442.879, 123.171, 0.903744], "nose");
    assert_eq!(p[1], [441.652, 240.612, 0.728131], "neck");
    assert_eq!(p[4][2], 0.164075, "right wrist, low confidence");
    assert_eq!(p[10], [0.0, 0.0, 0.0], "right knee, not detected");
    assert_eq!(p[24], [0.0, 0.0, 0.0], "right heel, not detected");
    let detected = p.iter().filter(|k| k[2] > 0.0).count();
    assert_eq!(detected, 15);
}

#[test]
fn a_real_two_person_openpose_file_is_read_person_by_person() {
    // Real OpenPose 1.3 `--write_json` output with two people, from perfanalytics/pose2sim
    // (Pose2Sim/Demo/.../S00_P00_T01_BalancingTrial/pose/cam01_json/cam01.0028.json,
    // commit a4d38da980be); its model is BODY_25B (25 keypoints, another order), see
    // tests/fixtures/openpose/README.md. The reader keeps each person's 25 triplets as written.
    let view = fixture("pose2sim_cam01.0028.json");
    assert_eq!(view.len(), 2);
    let (first, second) = (&view[0], &view[1]);
    assert_eq!(first[0], [694.51, 526.373, 0.695784]);
    assert_eq!(first[3], [0.0, 0.0, 0.0], "not detected");
    assert_eq!(first[24], [210.797, 1073.01, 0.546467]);
    assert_eq!(second[0], [79.4037, 336.935, 0.474612]);
    assert_eq!(second[6], [0.0, 0.0, 0.0], "not detected");
    assert_eq!(second[12], [0.0, 0.0, 0.0], "not detected");
    assert_eq!(second[24], [0.0, 0.0, 0.0], "not detected");
    assert_eq!(second[22][2], 0.298729, "low confidence");
    let detected = |p: &[[f64; 3]; 25]| p.iter().filter(|k| k[2] > 0.0).count();
    assert_eq!((detected(first), detected(second)), (24, 22));
    // The bystander at the frame's edge is below the paper's p_th = 0.65 at every keypoint.
    let confident = |p: &[[f64; 3]; 25]| p.iter().filter(|k| k[2] >= 0.65).count();
    assert_eq!((confident(first), confident(second)), (14, 0));
}

#[test]
fn a_real_two_person_body_25_file_is_read_into_its_people_and_keypoints() {
    // Real OpenPose 1.3 `--write_json` BODY_25 output with two people, from
    // KameKingdom/ResionBasedLearning (kabeposter/kabeposter_000000000000_keypoints.json,
    // commit 9fc8b7a077a3); see tests/fixtures/openpose/README.md.
    let view = fixture("kabeposter_000000000000_keypoints.json");
    assert_eq!(view.len(), 2);
    let (first, second) = (&view[0], &view[1]);
    assert_eq!(first[0], [1042.44, 341.911, 0.920342], "nose");
    assert_eq!(first[1], [1119.09, 477.305, 0.832621], "neck");
    assert_eq!(first[8], [1142.45, 930.56, 0.437276], "mid hip");
    assert_eq!(first[10], [0.0, 0.0, 0.0], "right knee, not detected");
    assert_eq!(first[17], [0.0, 0.0, 0.0], "right ear, not detected");
    assert_eq!(first[18], [1139.61, 315.262, 0.945184], "left ear");
    assert_eq!(second[1], [692.148, 374.294, 0.851024], "neck");
    assert_eq!(second[10], [644.951, 1074.85, 0.127179], "right knee, low confidence");
    assert_eq!(second[11], [0.0, 0.0, 0.0], "right ankle, not detected");
    assert_eq!(second[13][2], 0.128874, "left knee, low confidence");
    // The BODY_25 layout: the neck between the shoulders, the mid hip between the hips.
    for p in [first, second] {
        assert!(
            p[2][0] < p[1][0] && p[1][0] < p[5][0],
            "neck between the shoulders: {p:?}"
        );
        assert!(
            p[9][0] < p[8][0] && p[8][0] < p[12][0],
            "mid hip between the hips: {p:?}"
        );
    }
    for (k, p) in [first, second].iter().enumerate() {
        assert!(p[19..].iter().all(|f| *f == [0.0; 3]), "person {k}: feet not detected");
    }
    let detected = |p: &[[f64; 3]; 25]| p.iter().filter(|k| k[2] > 0.0).count();
    assert_eq!((detected(first), detected(second)), (14, 17));
    // At the paper's p_th = 0.65, the hips and knees of both drop out.
    let confident = |p: &[[f64; 3]; 25]| p.iter().filter(|k| k[2] >= 0.65).count();
    assert_eq!((confident(first), confident(second)), (9, 12));
}

#[test]
fn several_people_and_the_v13_format_are_read() {
    // OpenPose 1.3 adds person_id; two people, the second with most keypoints missing.
    let mut a = vec![0.0f64; 75];
    let mut b = vec![0.0f64; 75];
    for k in 0..25 {
        a[3 * k] = 100.0 + k as f64;
        a[3 * k + 1] = 200.0 + k as f64;
        a[3 * k + 2] = 0.8;
    }
    b[3] = 500.0;
    b[4] = 300.0;
    b[5] = 0.7;
    let text = format!(
        "{{\"version\":1.3,\"people\":[{{\"person_id\":[-1],\"pose_keypoints_2d\":{a:?}}},{{\"person_id\":[-1],\"pose_keypoints_2d\":{b:?}}}]}}"
    );
    let view = parse_openpose(&text, Path::new("two.json")).unwrap();
    assert_eq!(view.len(), 2);
    assert_eq!(view[0][24], [124.0, 224.0, 0.8]);
    assert_eq!(view[1][1], [500.0, 300.0, 0.7]);
    assert_eq!(view[1][0], [0.0, 0.0, 0.0]);
    let empty = parse_openpose("{\"version\":1.3,\"people\":[]}", Path::new("e.json")).unwrap();
    assert_eq!(empty.len(), 0);
}

#[test]
fn wrong_openpose_files_are_named() {
    let p = Path::new("f.json");
    for (text, want) in [
        ("{\"people\":[{\"pose_keypoints_2d\":[1,2", "not JSON"),
        ("{\"version\":1.3}", "no `people`"),
        (
            "{\"people\":[{\"pose_keypoints_2d\":[1,2,0.5]}]}",
            "has 3 numbers; BODY_25 has 75",
        ),
        (
            "{\"people\":[{\"face_keypoints_2d\":[]}]}",
            "people[0] has no `pose_keypoints_2d`",
        ),
    ] {
        let e = parse_openpose(text, p).unwrap_err().to_string();
        assert!(e.contains(want) && e.contains("f.json"), "{e}");
    }
    let mut v = vec!["0".to_string(); 75];
    v[5] = "1.5".into();
    let text = format!("{{\"people\":[{{\"pose_keypoints_2d\":[{}]}}]}}", v.join(","));
    let e = parse_openpose(&text, p).unwrap_err().to_string();
    assert!(e.contains("confidence 1.5"), "{e}");
}

const ROS_LEFT: &str = "image_width: 1280
image_height: 960
camera_name: left
camera_matrix:
  rows: 3
  cols: 3
  data: [1085, 0, 640, 0, 1085, 480, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0, 0, 0, 0, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [1085.0, 0.0, 640.0, 0.0, 0.0, 1085.0, 480.0, 0.0, 0.0, 0.0, 1.0, 0.0]
";

#[test]
fn ros_and_kitti_calibrations_are_read() {
    let p = parse_ros_camera_info(ROS_LEFT, Path::new("left.yaml")).unwrap();
    assert_eq!(p[0], [1085.0, 0.0, 640.0, 0.0]);
    assert_eq!(p[2], [0.0, 0.0, 1.0, 0.0]);
    let bad = ROS_LEFT.replace("cols: 4", "cols: 3");
    let e = parse_ros_camera_info(&bad, Path::new("left.yaml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("not 3 x 4"), "{e}");
    let bad = ROS_LEFT.replace("480.0, 0.0, 0.0, 0.0, 1.0, 0.0]", "480.0, 0.0, 0.0, 0.0, 1.0]");
    assert!(parse_ros_camera_info(&bad, Path::new("l.yaml"))
        .unwrap_err()
        .to_string()
        .contains("11 numbers"));
    // The layout of KITTI's calib_cam_to_cam.txt, with KITTI-like rectified projections.
    let kitti = "calib_time: 09-Jan-2012 13:57:47
corner_dist: 9.950000e-02
P_rect_00: 7.215377e+02 0.000000e+00 6.095593e+02 0.000000e+00 0.000000e+00 7.215377e+02 1.728540e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00
P_rect_01: 7.215377e+02 0.000000e+00 6.095593e+02 -3.875744e+02 0.000000e+00 7.215377e+02 1.728540e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00
";
    let [l, r] = parse_kitti(kitti, Path::new("calib.txt"), "P_rect_00", "P_rect_01").unwrap();
    assert_eq!(l[0][0], 721.5377);
    assert_eq!(r[0][3], -387.5744);
    let e = parse_kitti(kitti, Path::new("calib.txt"), "P_rect_02", "P_rect_03")
        .unwrap_err()
        .to_string();
    assert!(e.contains("no `P_rect_02:` line"), "{e}");
    let e = parse_kitti(
        &kitti.replace("-3.875744e+02", "nan"),
        Path::new("c.txt"),
        "P_rect_00",
        "P_rect_01",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("P_rect_01") && e.contains("finite"), "{e}");
}

#[test]
fn a_directory_pair_is_replayed_in_order() {
    let root = std::env::temp_dir().join(format!("moca-replay-{}", std::process::id()));
    let (l, r) = (root.join("left"), root.join("right"));
    std::fs::create_dir_all(&l).unwrap();
    std::fs::create_dir_all(&r).unwrap();
    let real = std::fs::read_to_string(Path::new(FIXTURES).join("du_wohn_wo_000000000000_keypoints.json")).unwrap();
    for k in 0..3 {
        std::fs::write(l.join(format!("f_{k:012}_keypoints.json")), &real).unwrap();
        std::fs::write(r.join(format!("f_{k:012}_keypoints.json")), &real).unwrap();
    }
    std::fs::write(r.join("f_000000000001_keypoints.json"), "{broken").unwrap();
    let kitti = root.join("calib.txt");
    std::fs::write(
        &kitti,
        "P_rect_00: 1 0 0 0 0 1 0 0 0 0 1 0\nP_rect_01: 1 0 0 -0.1 0 1 0 0 0 0 1 0\n",
    )
    .unwrap();
    let cal = read_calibration(&kitti, None, [640, 480]).unwrap();
    let mut replay = OpenPoseReplay::new(cal, &l, &r, 25.0).unwrap();
    assert_eq!(replay.len(), 3);
    let mut f = StereoFrame::default();
    assert!(replay.read_frame(&mut f).unwrap());
    assert_eq!((f.header.stamp_ns, f.people(View::Left).unwrap().len()), (0, 1));
    let e = replay.read_frame(&mut f).unwrap_err().to_string();
    assert!(
        e.contains("f_000000000001_keypoints.json") && e.contains("not JSON"),
        "{e}"
    );
    assert!(replay.read_frame(&mut f).unwrap());
    assert_eq!(f.header.stamp_ns, 80_000_000);
    assert!(!replay.read_frame(&mut f).unwrap());
    // On a clock, a frame every 40 ms from the first read, stamped with its time.
    let clock = moca_runtime::clock::VirtualClock::new(5_000_000);
    let mut paced = OpenPoseReplay::new(cal, &l, &r, 25.0)
        .unwrap()
        .on_clock(Box::new(clock.clone()));
    assert!(paced.read_frame(&mut f).unwrap());
    assert_eq!(f.header.stamp_ns, 5_000_000);
    clock.advance_to_ns(40_000_000);
    assert!(!paced.read_frame(&mut f).unwrap(), "frame 1 is due at 45 ms");
    clock.advance_to_ns(45_000_000);
    assert!(paced.read_frame(&mut f).is_err(), "frame 1 is the broken one");
    std::fs::remove_file(r.join("f_000000000002_keypoints.json")).unwrap();
    let e = OpenPoseReplay::new(cal, &l, &r, 25.0).err().unwrap().to_string();
    assert!(e.contains("2 JSON files here, 3 in"), "{e}");
    std::fs::remove_dir_all(&root).unwrap();
}
