//! The localization node, 100 Hz: the localization task (`moca_tasks::localization`) on the
//! base's odometry and laser scans and the people the vision tracks; the base's pose on the map
//! out every step with fresh odometry, as the map's pose of the odometry's frame (the
//! correction) that every other node places its own odometry with. Each scan is matched at the
//! odometry of its own time, interpolated between the odometry's samples, so that a scan
//! matched while the base moves does not shift the correction by the motion since the scan.
//! Without fresh odometry it publishes nothing, and its readers take their safe output.

use super::{wire, Edge, Node, Read};
use crate::config::MocaConfig;
use crate::graph;
use anyhow::Result;
use moca_msgs::{HumanPose, LaserScan, LocalizedPose, Odometry, MAX_TRACKED_PEOPLE};
use moca_runtime::port::{Bus, Input, LatestRead, LatestWrite};
use moca_tasks::localization::field::LikelihoodField;
use moca_tasks::localization::filter::wrap;
use moca_tasks::localization::{compose, LocalizationInput, Localizer};

/// What the localization node reads each step.
#[derive(Debug, Clone, Default)]
pub struct LocalizationIn {
    /// The base's odometry, when fresh.
    pub odometry: Option<Odometry>,
    /// A new, fresh scan ...
    pub scan: Box<LaserScan>,
    /// ... when true.
    pub new_scan: bool,
    /// The people the vision tracks (world, m), `people_count` of them.
    pub people: [[f64; 2]; MAX_TRACKED_PEOPLE],
    /// See `people`.
    pub people_count: usize,
}

/// What the localization node decides each step.
#[derive(Debug, Clone, Copy, Default)]
pub struct LocalizationOut {
    /// The base's pose on the map, when there was fresh odometry.
    pub pose: Option<LocalizedPose>,
}

/// The odometry's recent samples, to read it at a scan's time.
#[derive(Debug, Clone)]
struct OdometryHistory {
    samples: [(u64, [f64; 3]); Self::LEN],
    len: usize,
    next: usize,
}

impl OdometryHistory {
    /// 320 ms of a 100 Hz odometry.
    const LEN: usize = 32;

    fn new() -> Self {
        Self {
            samples: [(0, [0.0; 3]); Self::LEN],
            len: 0,
            next: 0,
        }
    }

    fn newest(&self) -> Option<(u64, [f64; 3])> {
        (self.len > 0).then(|| self.samples[(self.next + Self::LEN - 1) % Self::LEN])
    }

    /// Keeps a sample newer than the newest.
    fn push(&mut self, stamp_ns: u64, pose: [f64; 3]) {
        if self.newest().is_some_and(|(t, _)| t >= stamp_ns) {
            return;
        }
        self.samples[self.next] = (stamp_ns, pose);
        self.next = (self.next + 1) % Self::LEN;
        self.len = (self.len + 1).min(Self::LEN);
    }

    /// The pose at `t_ns`: interpolated between the samples around it, the oldest before them,
    /// the newest after them.
    fn at(&self, t_ns: u64) -> Option<[f64; 3]> {
        let (newest_t, newest) = self.newest()?;
        if t_ns >= newest_t {
            return Some(newest);
        }
        let mut later = (newest_t, newest);
        for k in 2..=self.len {
            let s = self.samples[(self.next + Self::LEN - k) % Self::LEN];
            if s.0 <= t_ns {
                let f = (t_ns - s.0) as f64 / (later.0 - s.0) as f64;
                let (a, b) = (s.1, later.1);
                return Some([
                    a[0] + f * (b[0] - a[0]),
                    a[1] + f * (b[1] - a[1]),
                    wrap(a[2] + f * wrap(b[2] - a[2])),
                ]);
            }
            later = s;
        }
        Some(later.1)
    }
}

/// The localization node.
pub struct LocalizationNode {
    localizer: Localizer,
    mount: [f64; 3],
    history: OdometryHistory,
    updates: u32,
    scan_stamp_ns: u64,
}

impl LocalizationNode {
    /// With `config`'s parameters on `field`, the base starting at `start` on the map, or,
    /// resumed, where the correction `resume` places the odometry; its particles drawn from
    /// `seed`.
    pub fn new(
        config: &MocaConfig,
        field: LikelihoodField,
        start: [f64; 3],
        resume: Option<[f64; 3]>,
        seed: u64,
    ) -> Result<Self> {
        config.localization.validate()?;
        let cfg = config.localization;
        Ok(Self {
            localizer: match resume {
                Some(c) => Localizer::resume(cfg, field, c, seed),
                None => Localizer::new(cfg, field, start, seed),
            },
            mount: config.laser.mount,
            history: OdometryHistory::new(),
            updates: 0,
            scan_stamp_ns: 0,
        })
    }
}

impl Node for LocalizationNode {
    type Input = LocalizationIn;
    type Output = LocalizationOut;

    fn step(&mut self, _now_ns: u64, input: &LocalizationIn, out: &mut LocalizationOut) {
        out.pose = None;
        let Some(odometry) = input.odometry else {
            return;
        };
        self.history.push(odometry.header.stamp_ns, odometry.pose);
        let people = &input.people[..input.people_count.min(MAX_TRACKED_PEOPLE)];
        // A malformed scan (a count past the beams it holds) is not matched.
        if let (true, Some(scan)) = (input.new_scan, wire::scan_of(&input.scan)) {
            let stamp = input.scan.header.stamp_ns;
            let o = self.localizer.step(&LocalizationInput {
                odometry: self.history.at(stamp).unwrap_or(odometry.pose),
                scan: Some((scan, self.mount)),
                people,
            });
            self.updates += u32::from(o.updated);
            self.scan_stamp_ns = stamp;
        }
        let o = self.localizer.step(&LocalizationInput {
            odometry: odometry.pose,
            scan: None,
            people,
        });
        out.pose = Some(LocalizedPose {
            scan_stamp_ns: self.scan_stamp_ns,
            pose: o.pose,
            covariance: o.covariance,
            position_sigma: o.position_sigma,
            correction: o.correction,
            recovering: o.recovering,
            updates: self.updates,
            beams: o.beams as u32,
            ..LocalizedPose::default()
        });
    }
}

/// The localization node's edge: its topics (it owns no device).
pub struct LocalizationEdge<B: Bus> {
    odometry: B::Reader<Odometry>,
    scan: B::Reader<LaserScan>,
    human: B::Reader<HumanPose>,
    pose_out: B::Writer<LocalizedPose>,
}

impl<B: Bus> LocalizationEdge<B> {
    /// On `bus`.
    pub fn open(bus: &B) -> Result<Self> {
        Ok(Self {
            odometry: bus.reader(&graph::ODOMETRY)?,
            scan: bus.reader(&graph::SCAN)?,
            human: bus.reader(&graph::HUMAN)?,
            pose_out: bus.writer(&graph::LOCALIZED)?,
        })
    }
}

impl<B: Bus> Edge for LocalizationEdge<B> {
    type Input = LocalizationIn;
    type Output = LocalizationOut;

    fn read(&mut self, now_ns: u64, input: &mut LocalizationIn) -> Read {
        input.odometry = self.odometry.read(now_ns).fresh().map(|s| s.msg);
        input.new_scan = match self.scan.read_ref(now_ns) {
            Input::Fresh(s) if s.is_new => {
                *input.scan = *s.msg;
                true
            }
            _ => false,
        };
        // People the vision no longer reports are not left out of the match.
        input.people_count = 0;
        if let Some(people) = self.human.read_ref(now_ns).fresh().and_then(|s| s.msg.tracked_people()) {
            input.people[..people.len()].copy_from_slice(people);
            input.people_count = people.len();
        }
        Read::Ready
    }

    fn write(&mut self, now_ns: u64, out: &LocalizationOut) {
        if let Some(mut pose) = out.pose {
            self.pose_out.publish(now_ns, &mut pose);
        }
    }
}

/// The localization's correction as its readers take it: the map's pose of the odometry's
/// frame, fresh or not; the identity when the localization does not run (the odometry is the
/// map's pose).
pub struct Correction<B: Bus> {
    localized: Option<B::Reader<LocalizedPose>>,
    last: [f64; 3],
    sigma: Option<f64>,
}

impl<B: Bus> Correction<B> {
    /// On `bus`, reading the localization's pose when `config` runs it.
    pub fn open(bus: &B, config: &MocaConfig) -> Result<Self> {
        Ok(Self {
            localized: config
                .localization
                .enabled
                .then(|| bus.reader(&graph::LOCALIZED))
                .transpose()?,
            last: [0.0; 3],
            sigma: None,
        })
    }

    /// The newest correction, and whether it is fresh (always, with the localization off;
    /// never before its first pose).
    pub fn read(&mut self, now_ns: u64) -> ([f64; 3], bool) {
        let Some(r) = &mut self.localized else {
            return ([0.0; 3], true);
        };
        let read = r.read(now_ns);
        if let Some(s) = read.sample() {
            self.last = s.msg.correction;
            self.sigma = Some(s.msg.position_sigma);
        }
        (self.last, read.fresh().is_some())
    }

    /// The standard deviation of the base's position on the map along its worst axis at the
    /// localization's last update (m); none with the localization off or before its first.
    pub fn position_sigma(&self) -> Option<f64> {
        self.sigma
    }

    /// `pose` of the odometry on the map, when the correction is fresh.
    pub fn place(&mut self, now_ns: u64, pose: [f64; 3]) -> Option<[f64; 3]> {
        let (c, fresh) = self.read(now_ns);
        fresh.then(|| compose(c, pose))
    }
}

/// The base's odometry as every node but the localization reads it: its pose on the map.
pub struct MapOdometry<B: Bus> {
    odometry: B::Reader<Odometry>,
    correction: Correction<B>,
}

impl<B: Bus> MapOdometry<B> {
    /// On `bus`, with the localization when `config` runs it.
    pub fn open(bus: &B, config: &MocaConfig) -> Result<Self> {
        Ok(Self {
            odometry: bus.reader(&graph::ODOMETRY)?,
            correction: Correction::open(bus, config)?,
        })
    }

    /// The newest odometry, its pose placed on the map with the newest correction, and whether
    /// both are fresh.
    pub fn read(&mut self, now_ns: u64) -> (Option<Odometry>, bool) {
        let odometry = self.odometry.read(now_ns);
        let (c, correction_fresh) = self.correction.read(now_ns);
        let fresh = odometry.fresh().is_some() && correction_fresh;
        let placed = odometry.sample().map(|s| Odometry {
            pose: compose(c, s.msg.pose),
            ..s.msg
        });
        (placed, fresh)
    }

    /// The odometry on the map, when it and the correction are fresh.
    pub fn fresh(&mut self, now_ns: u64) -> Option<Odometry> {
        let (o, fresh) = self.read(now_ns);
        o.filter(|_| fresh)
    }

    /// See [`Correction::position_sigma`].
    pub fn position_sigma(&self) -> Option<f64> {
        self.correction.position_sigma()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_odometry_is_read_at_a_scans_time_between_its_samples() {
        let mut h = OdometryHistory::new();
        assert_eq!(h.at(5), None);
        for k in 0..40u64 {
            // Along x at 1 m/s, turning at 1 rad/s across the yaw's wrap.
            let t = k * 10_000_000;
            h.push(t, [k as f64 * 0.01, 0.0, wrap(3.1 + k as f64 * 0.01)]);
        }
        h.push(5, [9.0; 3]);
        let p = h.at(385_000_000).unwrap();
        assert!((p[0] - 0.385).abs() < 1e-12, "{p:?}");
        assert!((wrap(p[2] - (3.1 + 0.385))).abs() < 1e-12, "{p:?}");
        // Older than the history holds: its oldest; newer: its newest.
        assert_eq!(h.at(0).unwrap()[0], 0.08);
        assert_eq!(h.at(u64::MAX).unwrap()[0], 0.39);
    }
}
