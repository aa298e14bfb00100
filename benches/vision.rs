//! One vision frame: one person, 25 keypoints in both views of the sim's stereo pair, with
//! the paper's 3x3 neighbour averaging (225 triangulations), through the whole task (pairing,
//! consistency, tracking, median filter); and the 225 triangulations alone.
//! `benches/opencv/triangulate.py` times cv2.triangulatePoints on the same points.

use criterion::{criterion_group, criterion_main, Criterion};
use moca::config::MocaConfig;
use moca_hal::sim::camera::{CameraModel, CameraModelConfig};
use moca_hal::sim::world::skeleton;
use moca_msgs::View;
use moca_tasks::vision::triangulate::triangulate_averaged;
use moca_tasks::vision::{VisionConfig, VisionInput, VisionTask};
use std::hint::black_box;

fn benches(c: &mut Criterion) {
    let mut cam = CameraModel::new(
        CameraModelConfig {
            dropout: 0.0,
            false_positive_rate: 0.0,
            // Every keypoint above the 0.65 threshold: all 25 are triangulated.
            confidence: [0.7, 0.95],
            ..CameraModelConfig::default()
        },
        MocaConfig::builtin().expect("config").calibration,
        1,
    )
    .expect("the shipped calibration");
    let cal = cam.calibration();
    cam.capture(0, &[skeleton([3.5, 0.3], 3.0, 1.75)], &[0.0; 3]);
    let frame = *cam.take_frame().expect("a frame at 0");
    let (l, r) = (
        frame.people(View::Left).unwrap()[0],
        frame.people(View::Right).unwrap()[0],
    );
    // The points, for the OpenCV script.
    if std::env::var("MOCA_DUMP_POINTS").is_ok() {
        let pts: Vec<String> = (0..25)
            .map(|k| format!("[{},{},{},{}]", l[k][0], l[k][1], r[k][0], r[k][1]))
            .collect();
        println!(
            "{{\"p_left\":{:?},\"p_right\":{:?},\"points\":[{}]}}",
            cal.p_left,
            cal.p_right,
            pts.join(",")
        );
    }
    let mut task = VisionTask::new(VisionConfig::default(), cal.p_left, cal.p_right).expect("task");
    let mut stamp = 0u64;
    c.bench_function("vision frame: 1 person, 25 keypoints, 3x3 averaging", |b| {
        b.iter(|| {
            stamp += 40_000_000;
            let input = VisionInput {
                left: std::slice::from_ref(&l),
                right: std::slice::from_ref(&r),
                stamp_ns: stamp,
                base_pose: [0.0; 3],
            };
            black_box(task.step(black_box(&input)))
        })
    });
    c.bench_function("225 DLT triangulations (25 keypoints x 3x3)", |b| {
        b.iter(|| {
            let mut sum = 0.0;
            for k in 0..25 {
                if let Some(x) =
                    triangulate_averaged(&cal.p_left, &cal.p_right, (l[k][0], l[k][1]), (r[k][0], r[k][1]), 1)
                {
                    sum += x.x;
                }
            }
            black_box(sum)
        })
    });
}

criterion_group!(vision_benches, benches);
criterion_main!(vision_benches);
