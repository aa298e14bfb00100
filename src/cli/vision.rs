//! `moca vision replay`: the vision task offline on OpenPose output, writing the partner's
//! 3D track as CSV so that a user can check a recording.

use anyhow::{Context as _, Result};
use moca_hal::calibration::read_calibration;
use moca_hal::devices::StereoCamera;
use moca_hal::replay::OpenPoseReplay;
use moca_msgs::{StereoFrame, View};
use moca_tasks::vision::{VisionConfig, VisionInput, VisionTask, KEYPOINTS};
use std::io::Write;
use std::path::PathBuf;

/// `moca vision ...`.
#[derive(Debug, clap::Subcommand)]
pub enum VisionCommand {
    /// Run the pipeline on OpenPose `--write_json` output of both views.
    Replay(ReplayArgs),
}

/// Arguments of `moca vision replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// Calibration: a KITTI calib_cam_to_cam.txt (P_rect_00, P_rect_01), or the left camera's
    /// ROS camera_info YAML (with --calib-right).
    #[arg(long)]
    calib: PathBuf,
    /// The right camera's ROS camera_info YAML.
    #[arg(long)]
    calib_right: Option<PathBuf>,
    /// Directory of the left view's JSON files.
    #[arg(long)]
    left: PathBuf,
    /// Directory of the right view's JSON files.
    #[arg(long)]
    right: PathBuf,
    /// Frame rate of the recording (Hz).
    #[arg(long, default_value_t = 25.0)]
    rate: f64,
    /// Write the track here: time_s, person, keypoint, x, y, z, valid.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Write where the partner stands here, one row per estimate: time_s, partner, state, x,
    /// y (their track on the floor, m; empty when none), sigma (m, along its worst axis), seen
    /// (1 when the camera saw them in that frame), people (seen in that frame).
    #[arg(long)]
    track_csv: Option<PathBuf>,
}

/// Runs `moca vision ...`.
pub fn run(cmd: VisionCommand) -> Result<()> {
    let VisionCommand::Replay(args) = cmd;
    if !(args.rate.is_finite() && args.rate > 0.0) {
        anyhow::bail!("--rate {}: must be a positive frame rate", args.rate);
    }
    let cal = read_calibration(&args.calib, args.calib_right.as_deref(), [0, 0])?;
    let implausible = moca_hal::calibration::implausible_baseline(&cal);
    if let Some(why) = &implausible {
        eprintln!("warning: calibration {}: {why}", args.calib.display());
    }
    let mut replay = OpenPoseReplay::new(cal, &args.left, &args.right, args.rate)?;
    let mut task = VisionTask::new(VisionConfig::default(), cal.p_left, cal.p_right)?;
    let create = |path: &Option<PathBuf>, header: &str| -> Result<Option<std::io::BufWriter<std::fs::File>>> {
        let Some(p) = path else { return Ok(None) };
        let f = std::fs::File::create(p).with_context(|| format!("cannot create {}", p.display()))?;
        let mut w = std::io::BufWriter::new(f);
        writeln!(w, "{header}")?;
        Ok(Some(w))
    };
    let mut csv = create(&args.csv, "time_s,person,keypoint,x,y,z,valid")?;
    let mut track_csv = create(&args.track_csv, "time_s,partner,state,x,y,sigma,seen,people")?;
    let (mut frames, mut bad_frames, mut published, mut with_position) = (0u64, 0u64, 0u64, 0u64);
    let mut last_state = None;
    let mut frame = Box::<StereoFrame>::default();
    loop {
        match replay.read_frame(&mut frame) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => {
                bad_frames += 1;
                eprintln!("skipped frame: {e}");
                continue;
            }
        }
        frames += 1;
        let (Some(left), Some(right)) = (frame.people(View::Left), frame.people(View::Right)) else {
            bad_frames += 1;
            continue;
        };
        let input = VisionInput {
            left,
            right,
            stamp_ns: frame.header.stamp_ns,
            base_pose: [0.0; 3],
        };
        if let Some(est) = task.step(&input) {
            published += 1;
            with_position += u64::from(est.position.is_some());
            last_state = Some(est.state);
            if let Some(w) = track_csv.as_mut() {
                let (x, y) = est.position.map_or((String::new(), String::new()), |p| {
                    (format!("{:.6}", p[0]), format!("{:.6}", p[1]))
                });
                writeln!(
                    w,
                    "{:.3},{},{},{x},{y},{:.6},{},{}",
                    est.stamp_ns as f64 * 1e-9,
                    est.partner_id,
                    est.state.label(),
                    est.position_sigma,
                    u8::from(est.seen_ns == est.stamp_ns),
                    est.people_seen
                )?;
            }
            if let Some(w) = csv.as_mut() {
                for k in 0..KEYPOINTS {
                    let p = est.keypoints[k];
                    writeln!(
                        w,
                        "{:.3},{},{},{:.6},{:.6},{:.6},{}",
                        est.stamp_ns as f64 * 1e-9,
                        est.partner_id,
                        k,
                        p[0],
                        p[1],
                        p[2],
                        u8::from(est.valid[k])
                    )?;
                }
            }
        }
    }
    for mut w in [csv, track_csv].into_iter().flatten() {
        w.flush()?;
    }
    let s = task.skips();
    println!(
        "{frames} frames read, {bad_frames} unreadable; {published} estimates published, {with_position} with a position; \
         partner {}; skipped: {} non-finite, {} unpaired people, {} inconsistent keypoints",
        last_state.map_or("never published", |s| s.label()),
        s.non_finite,
        s.unpaired,
        s.inconsistent_keypoints
    );
    let mut wrong = Vec::new();
    if bad_frames > 0 {
        wrong.push(format!("{bad_frames} frame(s) unreadable"));
    }
    if let Some(why) = implausible {
        wrong.push(format!("an implausible calibration ({why})"));
    }
    if wrong.is_empty() {
        return Ok(());
    }
    Err(super::Failed {
        code: super::EXIT_CHECK_FAILED,
        message: format!("moca vision replay: {}", wrong.join("; ")),
    }
    .into())
}
