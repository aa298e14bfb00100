//! The vision process: the stereo camera's 2D skeletons in (25 Hz, queued: each frame
//! counts), triangulation, filters and partner tracking (`moca_tasks::vision`), the partner's
//! pose out at 10 Hz; a partner released by the follow-me machine is searched for again
//! where it says.

use crate::followme::REACQUIRE_RADIUS;
use crate::node::{run_loop, NodeOptions};
use crate::topics::*;
use moca_hal::devices::StereoCamera;
use moca_hal::sim::camera::SimCamera;
use moca_runtime::msg::{BaseState, FollowMeMsg, HumanPose, StereoFrameMsg};
use moca_runtime::periodic::Tick;
use moca_runtime::topic::{Context, LatestReader, LatestWriter, QueueReceiver, TopicError};
use moca_tasks::vision::{VisionInput, VisionTask};
use std::ops::ControlFlow;

struct VisionProcess {
    task: VisionTask,
    frames: QueueReceiver<StereoFrameMsg>,
    odometry: LatestReader<BaseState>,
    followme: LatestReader<FollowMeMsg>,
    human: LatestWriter<HumanPose>,
    /// Frames dropped: a malformed message, or a receive error.
    bad_frames: u64,
}

impl VisionProcess {
    fn step(&mut self, tick: &Tick) {
        let now_ns = tick.deadline_ns;
        if let Some(fm) = self.followme.latest(now_ns).map(|s| s.msg) {
            if fm.release != 0 && fm.release_near.iter().all(|v| v.is_finite()) {
                self.task.release_partner_near(fm.release_near, REACQUIRE_RADIUS);
            }
        }
        let base_pose = self.odometry.latest(now_ns).map_or([0.0; 3], |s| s.msg.pose);
        loop {
            let m = match self.frames.receive() {
                Ok(Some(m)) => m,
                Ok(None) => break,
                Err(_) => {
                    self.bad_frames += 1;
                    break;
                }
            };
            let Some(frame) = crate::wire::frame_from_msg(&m) else {
                self.bad_frames += 1;
                continue;
            };
            // The robot's belief of where it is, at the frame's time: the latest odometry.
            let input = VisionInput {
                left: frame.left.people(),
                right: frame.right.people(),
                stamp_ns: frame.stamp_ns,
                base_pose,
            };
            if let Some(est) = self.task.step(&input) {
                let mut pose = crate::wire::human_pose_of(&est);
                self.human.publish(est.stamp_ns, &mut pose);
            }
        }
    }
}

/// The vision process: frames drained at 100 Hz.
pub fn run_process(opts: &NodeOptions) -> anyhow::Result<()> {
    // The sim camera's calibration; a real camera's comes from its calibration file.
    let calibration = SimCamera::new(opts.scenario.camera, opts.seed).calibration();
    let task = VisionTask::new(opts.config.vision, calibration.p_left, calibration.p_right)?;
    let setup = move |ctx: &Context| -> Result<VisionProcess, TopicError> {
        let mut human = ctx.latest_writer(HUMAN.0, HUMAN.1)?;
        // No partner yet: says the vision is up.
        human.publish(moca_runtime::clock::monotonic_now_ns(), &mut HumanPose::default());
        Ok(VisionProcess {
            task,
            frames: ctx.queue_receiver(STEREO.0, STEREO.1)?,
            odometry: ctx.latest_reader(ODOMETRY.0, ODOMETRY.1, NEVER_STALE)?,
            followme: ctx.latest_reader(FOLLOWME.0, FOLLOWME.1, NEVER_STALE)?,
            human,
            bad_frames: 0,
        })
    };
    // The frame counts come back with the stop.
    let dropped = run_loop(
        opts,
        100.0,
        None,
        move |ctx| setup(ctx).map_err(|e| format!("{e:#}")),
        |s: &mut VisionProcess, tick| {
            s.step(tick);
            ControlFlow::<(u64, u64)>::Continue(())
        },
        |s| Some((s.bad_frames, s.frames.lost())),
    )?;
    if let Some((bad, lost)) = dropped.filter(|(bad, lost)| bad + lost > 0) {
        tracing::warn!(
            "stereo frames dropped: {bad} malformed or unreadable, {lost} overwritten before they were read"
        );
    }
    Ok(())
}
