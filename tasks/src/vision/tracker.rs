//! Tracking people on the floor and keeping the partner's identity.
//!
//! Each track is a constant-velocity Kalman filter on the floor (x, y, vx, vy, white
//! acceleration noise), with the person's appearance (neck height, shoulder width) averaged
//! over the frames that measured it. An observation carries its own covariance (the stereo
//! depth error grows with the square of the range, along the line of sight), so the gate
//! (Mahalanobis, `gate_sigmas`, never narrower than `gate`) grows with range and with the time
//! a track went unseen. Observations go to tracks by global nearest neighbour on the
//! Mahalanobis distance plus the appearance mismatch; the rest start tracks.
//!
//! The partner is the first confirmed track (seen `confirm_hits` times) closest to the robot,
//! and stays that track: a bystander has its own track, with its own motion and appearance,
//! so passing in front of the partner does not take the identity. A partner unseen for less
//! than `lost_after` coasts on its prediction; unseen longer, it is lost: its track takes no
//! more observations (nobody who appears later inherits the identity), and only
//! [`Tracker::release_partner`] (the follow-me machine's decision) starts a new search, which
//! prefers the track whose appearance matches the partner's.
//!
//! The laser's people ([`Tracker::update_ranged`]) update the tracks too: the partner keeps
//! their place out of the camera's view (the laser sees 270 degrees), coasting by the
//! camera's account but not lost while the laser has them.

use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector2, Vector4};
use serde::Deserialize;

/// Tracks kept at most.
pub const MAX_TRACKS: usize = 16;
/// Observations per frame at most.
pub const MAX_OBSERVATIONS: usize = MAX_TRACKS * 8;
/// A track seen again after this long unseen has appeared anew where it is seen (ns).
pub const REAPPEAR_NS: u64 = 500_000_000;
/// Frames of an appearance averaged at most (older ones fade).
const APPEARANCE_FRAMES: f64 = 50.0;
/// Appearance samples before an appearance counts.
const APPEARANCE_MIN: f64 = 3.0;
/// The laser updates a track only with a person this close to its prediction (m), whatever
/// the track's uncertainty: it keeps a person placed, but cannot tell who a person is, so it
/// does not take a track to someone across the room once its uncertainty has grown.
pub const LASER_MAX_GATE: f64 = 1.5;
/// Laser runs closer together than this may be one person (two legs) (m).
const ONE_PERSON: f64 = 0.5;
/// A track the laser alone has becomes a partner only once it has walked this far from where
/// it appeared (m): people walk, furniture does not.
const LASER_WALKED: f64 = 0.3;

/// The tracker's parameters (`[vision.tracking]`); a key left out takes its default.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerConfig {
    /// The smallest gate radius (m): an observation this close to a track's prediction may go
    /// to it whatever the covariances say.
    pub gate: f64,
    /// The gate in standard deviations of the innovation (Mahalanobis distance).
    pub gate_sigmas: f64,
    /// White acceleration noise of a walking person (m^2/s^3): how fast a track's
    /// uncertainty grows unseen.
    pub acceleration_noise: f64,
    /// Walking speed bound: a track's estimated speed is clamped to it (m/s).
    pub max_speed: f64,
    /// Detections before a track can become the partner.
    pub confirm_hits: u32,
    /// A track unseen for this long is dropped; the partner's is lost (s).
    pub lost_after: f64,
    /// How much two people of the same build differ in measured neck height and shoulder
    /// width (m, one standard deviation): the scale of the appearance mismatch.
    pub appearance_sigma: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            gate: 0.5,
            gate_sigmas: 3.0,
            acceleration_noise: 1.0,
            max_speed: 1.5,
            confirm_hits: 3,
            lost_after: 2.0,
            appearance_sigma: 0.04,
        }
    }
}

impl TrackerConfig {
    /// Checks every range; the error names the key and what it must be.
    pub fn validate(&self) -> Result<(), (&'static str, &'static str)> {
        let positive = |key, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err((key, "must be a finite number > 0"))
            }
        };
        positive("tracking.gate", self.gate)?;
        positive("tracking.gate_sigmas", self.gate_sigmas)?;
        positive("tracking.acceleration_noise", self.acceleration_noise)?;
        positive("tracking.max_speed", self.max_speed)?;
        positive("tracking.lost_after", self.lost_after)?;
        positive("tracking.appearance_sigma", self.appearance_sigma)?;
        if self.confirm_hits == 0 {
            return Err(("tracking.confirm_hits", "must be at least 1"));
        }
        Ok(())
    }
}

/// One person seen in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Where they stand on the floor (world, m).
    pub position: [f64; 2],
    /// The position's covariance (world, m^2).
    pub covariance: [[f64; 2]; 2],
    /// Their neck's height, when seen (m).
    pub height: Option<f64>,
    /// The distance between their shoulders, when both were seen precisely enough (m).
    pub shoulder_width: Option<f64>,
}

impl Observation {
    /// At `position` with an isotropic standard deviation `sigma` (m), appearance unknown.
    pub fn at(position: [f64; 2], sigma: f64) -> Self {
        let v = sigma * sigma;
        Self {
            position,
            covariance: [[v, 0.0], [0.0, v]],
            height: None,
            shoulder_width: None,
        }
    }
}

/// A running mean of one appearance feature.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Feature {
    /// The mean (m).
    pub mean: f64,
    /// Samples in it (fading past `APPEARANCE_FRAMES`).
    pub weight: f64,
}

impl Feature {
    fn push(&mut self, value: Option<f64>) {
        if let Some(v) = value.filter(|v| v.is_finite()) {
            self.weight = (self.weight + 1.0).min(APPEARANCE_FRAMES);
            self.mean += (v - self.mean) / self.weight;
        }
    }

    /// The mean, once enough samples count.
    pub fn known(&self) -> Option<f64> {
        (self.weight >= APPEARANCE_MIN).then_some(self.mean)
    }
}

/// How a person looks, averaged over the frames that measured it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Appearance {
    /// Neck height.
    pub height: Feature,
    /// Shoulder width.
    pub shoulder_width: Feature,
}

impl Appearance {
    /// The squared mismatch of `other` against this, in units of `sigma`, over the features
    /// both know (0 when none).
    pub fn mismatch(&self, other: &Appearance, sigma: f64) -> f64 {
        let term = |a: &Feature, b: &Feature| match (a.known(), b.known()) {
            (Some(a), Some(b)) => ((a - b) / sigma).powi(2),
            _ => 0.0,
        };
        term(&self.height, &other.height) + term(&self.shoulder_width, &other.shoulder_width)
    }

    /// The squared mismatch of one observation against this.
    fn mismatch_of(&self, o: &Observation, sigma: f64) -> f64 {
        let term = |a: &Feature, b: Option<f64>| match (a.known(), b) {
            (Some(a), Some(b)) => ((a - b) / sigma).powi(2),
            _ => 0.0,
        };
        term(&self.height, o.height) + term(&self.shoulder_width, o.shoulder_width)
    }
}

/// One person's track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Track {
    /// Identity, never reused.
    pub id: u32,
    /// Position on the floor when last updated (world, m).
    pub position: [f64; 2],
    /// Velocity (m/s).
    pub velocity: [f64; 2],
    /// State covariance (x, y, vx, vy) when last updated.
    pub covariance: Matrix4<f64>,
    /// When the filter was last updated, by either sensor (ns).
    pub updated_ns: u64,
    /// When the camera last saw them (ns).
    pub last_seen_ns: u64,
    /// When the laser last ranged them (ns; 0: never).
    pub last_ranged_ns: u64,
    /// Times the camera saw them.
    pub hits: u32,
    /// Times the laser ranged them.
    pub ranged_hits: u32,
    /// Where it appeared: where it was first seen, or seen again after `REAPPEAR_NS` unseen
    /// (world, m).
    pub appeared: [f64; 2],
    /// How the person looks.
    pub appearance: Appearance,
}

impl Track {
    /// The state and covariance predicted to `now_ns` under white acceleration noise `q`.
    fn predict(&self, now_ns: u64, q: f64) -> (Vector4<f64>, Matrix4<f64>) {
        let dt = now_ns.saturating_sub(self.updated_ns) as f64 * 1e-9;
        let x = Vector4::new(
            self.position[0] + self.velocity[0] * dt,
            self.position[1] + self.velocity[1] * dt,
            self.velocity[0],
            self.velocity[1],
        );
        let mut f = Matrix4::identity();
        f[(0, 2)] = dt;
        f[(1, 3)] = dt;
        let (a, b, c) = (q * dt.powi(3) / 3.0, q * dt * dt / 2.0, q * dt);
        #[rustfmt::skip]
        let noise = Matrix4::new(
            a, 0.0, b, 0.0,
            0.0, a, 0.0, b,
            b, 0.0, c, 0.0,
            0.0, b, 0.0, c,
        );
        (x, f * self.covariance * f.transpose() + noise)
    }

    /// When either sensor last had them (ns).
    pub fn sensed_ns(&self) -> u64 {
        self.last_seen_ns.max(self.last_ranged_ns)
    }

    /// The Kalman update with `o` of the state `x`, `p` predicted to `now_ns`; the speed
    /// clamped to `max_speed`. `None` (and no change) when the innovation is degenerate.
    fn correct(
        &mut self,
        x: Vector4<f64>,
        p: Matrix4<f64>,
        o: &Observation,
        now_ns: u64,
        max_speed: f64,
    ) -> Option<()> {
        let (nu, s_inv) = innovation(&x, &p, o)?;
        let gain = p * h().transpose() * s_inv;
        let x = x + gain * nu;
        let p = (Matrix4::identity() - gain * h()) * p;
        let mut v = Vector2::new(x[2], x[3]);
        if v.norm() > max_speed {
            v *= max_speed / v.norm();
        }
        self.position = [x[0], x[1]];
        self.velocity = [v[0], v[1]];
        self.covariance = (p + p.transpose()) * 0.5;
        self.updated_ns = self.updated_ns.max(now_ns);
        Some(())
    }

    /// Where the track is predicted at `now_ns` (m), with the position's covariance (m^2).
    pub fn predicted(&self, now_ns: u64, q: f64) -> ([f64; 2], [[f64; 2]; 2]) {
        let (x, p) = self.predict(now_ns, q);
        ([x[0], x[1]], [[p[(0, 0)], p[(0, 1)]], [p[(1, 0)], p[(1, 1)]]])
    }
}

/// The position rows of the state.
fn h() -> Matrix2x4<f64> {
    Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
}

fn matrix2(c: &[[f64; 2]; 2]) -> Matrix2<f64> {
    Matrix2::new(c[0][0], c[0][1], c[1][0], c[1][1])
}

/// The innovation of `o` against the state `x`, `p`, and its covariance's inverse; `None`
/// when that covariance is singular.
fn innovation(x: &Vector4<f64>, p: &Matrix4<f64>, o: &Observation) -> Option<(Vector2<f64>, Matrix2<f64>)> {
    let s_inv = (h() * p * h().transpose() + matrix2(&o.covariance)).try_inverse()?;
    Some((Vector2::new(o.position[0] - x[0], o.position[1] - x[1]), s_inv))
}

/// The squared Mahalanobis distance of an innovation.
fn mahalanobis2(nu: &Vector2<f64>, s_inv: &Matrix2<f64>) -> f64 {
    (nu.transpose() * s_inv * nu)[0]
}

/// The partner's tracking state, as the follow-me machine sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PartnerState {
    /// No partner chosen yet.
    Searching,
    /// The partner was seen this frame.
    Tracked,
    /// Not seen this frame, predicted (within `lost_after`).
    Coasting,
    /// Not seen for `lost_after`.
    Lost,
}

impl PartnerState {
    /// Its name, as reports print it.
    pub fn label(self) -> &'static str {
        match self {
            PartnerState::Searching => "searching",
            PartnerState::Tracked => "tracked",
            PartnerState::Coasting => "coasting",
            PartnerState::Lost => "lost",
        }
    }
}

/// The tracker.
#[derive(Debug, Clone)]
pub struct Tracker {
    cfg: TrackerConfig,
    tracks: [Option<Track>; MAX_TRACKS],
    next_id: u32,
    partner: Option<u32>,
    /// How the partner looked, kept across a release: a re-acquired partner should match.
    partner_appearance: Appearance,
    /// A new partner must be within `acquire_radius` of this point (the robot when `None`).
    acquire_center: Option<[f64; 2]>,
    /// See `acquire_center` (m).
    acquire_radius: f64,
}

impl Tracker {
    /// No tracks.
    pub fn new(cfg: TrackerConfig) -> Self {
        Self {
            cfg,
            tracks: [None; MAX_TRACKS],
            next_id: 1,
            partner: None,
            partner_appearance: Appearance::default(),
            acquire_center: None,
            acquire_radius: f64::INFINITY,
        }
    }

    /// The partner's track id, if chosen.
    pub fn partner_id(&self) -> Option<u32> {
        self.partner
    }

    /// The track with `id`.
    pub fn track(&self, id: u32) -> Option<&Track> {
        self.tracks.iter().flatten().find(|t| t.id == id)
    }

    /// The live tracks.
    pub fn tracks(&self) -> impl Iterator<Item = &Track> {
        self.tracks.iter().flatten()
    }

    /// The partner's track predicted to `now_ns`: its position and covariance.
    pub fn partner_at(&self, now_ns: u64) -> Option<([f64; 2], [[f64; 2]; 2])> {
        let t = self.partner.and_then(|id| self.track(id))?;
        Some(t.predicted(now_ns, self.cfg.acceleration_noise))
    }

    /// One frame at `now_ns`: the people seen (world), the robot's position; returns, per
    /// observation, the id of the track it went to, and the partner's state.
    pub fn update(
        &mut self,
        now_ns: u64,
        observations: &[Observation],
        robot: [f64; 2],
        assigned: &mut [u32],
    ) -> PartnerState {
        let n = observations.len().min(assigned.len()).min(MAX_OBSERVATIONS);
        assigned[..n].fill(0);
        let q = self.cfg.acceleration_noise;
        let lost_ns = (self.cfg.lost_after * 1e9) as u64;
        let gate2 = self.cfg.gate_sigmas * self.cfg.gate_sigmas;
        // Every track's prediction, then every gated (track, observation) pair by cost.
        let mut predicted = [None; MAX_TRACKS];
        let mut pairs = [(f64::INFINITY, 0usize, 0usize); MAX_TRACKS * 8];
        let mut count = 0;
        for (ti, t) in self.tracks.iter().enumerate() {
            let Some(t) = t else { continue };
            if Some(t.id) == self.partner && now_ns.saturating_sub(t.sensed_ns()) > lost_ns {
                // A lost partner takes no observation: whoever appears is someone else until
                // the follow-me machine releases the partner.
                continue;
            }
            let (x, p) = t.predict(now_ns, q);
            predicted[ti] = Some((x, p));
            for (oi, o) in observations.iter().take(n).enumerate() {
                let Some((nu, s_inv)) = innovation(&x, &p, o) else {
                    continue;
                };
                let d2 = mahalanobis2(&nu, &s_inv);
                if !(d2 <= gate2 || nu.norm() <= self.cfg.gate) || count == pairs.len() {
                    continue;
                }
                let cost = d2.min(gate2) + t.appearance.mismatch_of(o, self.cfg.appearance_sigma);
                pairs[count] = (cost, ti, oi);
                count += 1;
            }
        }
        let pairs = &mut pairs[..count];
        pairs.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        let mut track_used = [false; MAX_TRACKS];
        let mut obs_used = [false; MAX_OBSERVATIONS];
        for &(_, ti, oi) in pairs.iter() {
            if track_used[ti] || obs_used[oi] {
                continue;
            }
            let (Some(t), Some((x, p))) = (&mut self.tracks[ti], predicted[ti]) else {
                continue;
            };
            let o = &observations[oi];
            let reappeared = now_ns.saturating_sub(t.last_seen_ns) > REAPPEAR_NS;
            if t.correct(x, p, o, now_ns, self.cfg.max_speed).is_none() {
                continue;
            }
            track_used[ti] = true;
            obs_used[oi] = true;
            if reappeared {
                t.appeared = o.position;
            }
            t.last_seen_ns = now_ns;
            t.hits += 1;
            t.appearance.height.push(o.height);
            t.appearance.shoulder_width.push(o.shoulder_width);
            assigned[oi] = t.id;
        }
        // New tracks for the rest: at rest, with a walking person's speed as the velocity's
        // uncertainty.
        for (oi, o) in observations.iter().take(n).enumerate() {
            if obs_used[oi] || !o.position.iter().all(|v| v.is_finite()) {
                continue;
            }
            if let Some(id) = self.start_track(o, now_ns, true) {
                assigned[oi] = id;
            }
        }
        // Drop stale tracks (the partner's is kept while lost: its identity is reported).
        for slot in self.tracks.iter_mut() {
            if let Some(t) = slot {
                if now_ns.saturating_sub(t.sensed_ns()) > 2 * lost_ns && Some(t.id) != self.partner {
                    *slot = None;
                }
            }
        }
        if self.partner.is_none() {
            self.partner = self.choose_partner(now_ns, robot);
        }
        match self.partner.and_then(|id| self.track(id)).copied() {
            None => PartnerState::Searching,
            Some(t) => {
                self.partner_appearance = t.appearance;
                if t.last_seen_ns == now_ns {
                    PartnerState::Tracked
                } else if now_ns.saturating_sub(t.sensed_ns()) <= lost_ns {
                    PartnerState::Coasting
                } else {
                    PartnerState::Lost
                }
            }
        }
    }

    /// A new track at `o`, seen by the camera or the laser at `now_ns`, at rest with a walking
    /// person's speed as its velocity's uncertainty; `None` when every slot is taken.
    fn start_track(&mut self, o: &Observation, now_ns: u64, camera: bool) -> Option<u32> {
        let slot = self.tracks.iter_mut().find(|t| t.is_none())?;
        let mut covariance = Matrix4::zeros();
        covariance
            .fixed_view_mut::<2, 2>(0, 0)
            .copy_from(&matrix2(&o.covariance));
        let v2 = self.cfg.max_speed * self.cfg.max_speed / 4.0;
        covariance[(2, 2)] = v2;
        covariance[(3, 3)] = v2;
        let mut appearance = Appearance::default();
        appearance.height.push(o.height);
        appearance.shoulder_width.push(o.shoulder_width);
        let id = self.next_id;
        *slot = Some(Track {
            id,
            position: o.position,
            velocity: [0.0; 2],
            covariance,
            updated_ns: now_ns,
            last_seen_ns: if camera { now_ns } else { 0 },
            last_ranged_ns: if camera { 0 } else { now_ns },
            hits: u32::from(camera),
            ranged_hits: u32::from(!camera),
            appeared: o.position,
            appearance,
        });
        self.next_id += 1;
        Some(id)
    }

    /// A partner among the confirmed tracks seen now. A first partner: the closest to the
    /// robot. Re-acquiring near a point: among the tracks that appeared (or reappeared) within
    /// the radius of it, wherever they have walked since (the worker steps back from the hand
    /// into view; a bystander walks up from afar), the best match of the partner's appearance
    /// and, of equals, the closest to the point. One whose appearance is far off the
    /// partner's (past `gate_sigmas`) is not them.
    fn choose_partner(&self, now_ns: u64, robot: [f64; 2]) -> Option<u32> {
        let (center, origin): (_, fn(&Track) -> [f64; 2]) = match self.acquire_center {
            Some(c) => (c, |t| t.appeared),
            None => (robot, |t| t.position),
        };
        let distance = |t: &Track| {
            let p = origin(t);
            (p[0] - center[0]).hypot(p[1] - center[1])
        };
        let sigma = self.cfg.appearance_sigma;
        let gate2 = self.cfg.gate_sigmas * self.cfg.gate_sigmas;
        let mismatch = |t: &Track| match self.acquire_center {
            Some(_) => self.partner_appearance.mismatch(&t.appearance, sigma),
            None => 0.0,
        };
        let score = |t: &Track| mismatch(t) + (distance(t) / self.cfg.gate).powi(2);
        self.tracks
            .iter()
            .flatten()
            .filter(|t| t.hits >= self.cfg.confirm_hits && t.last_seen_ns == now_ns)
            .filter(|t| distance(t) <= self.acquire_radius && mismatch(t) <= gate2)
            .min_by(|a, b| score(a).total_cmp(&score(b)))
            .map(|t| t.id)
    }

    /// One laser scan's people at `now_ns` (world): each goes to the track it is nearest
    /// (Mahalanobis, within the gate), which keeps its place where the camera does not see it.
    /// Its gate is at most `LASER_MAX_GATE` wide; a lost partner, and a track with two
    /// people (runs farther apart than a person's legs) in its gate, take none. The laser
    /// cannot tell a person's appearance: it starts tracks and chooses a partner only when the
    /// partner is looked for near a point ([`Tracker::release_partner_near`]), among the people
    /// who appear there and walk.
    pub fn update_ranged(&mut self, now_ns: u64, observations: &[Observation]) {
        let q = self.cfg.acceleration_noise;
        let lost_ns = (self.cfg.lost_after * 1e9) as u64;
        let gate2 = self.cfg.gate_sigmas * self.cfg.gate_sigmas;
        let n = observations.len().min(MAX_OBSERVATIONS);
        let mut predicted = [None; MAX_TRACKS];
        let mut pairs = [(f64::INFINITY, 0usize, 0usize); MAX_TRACKS * 8];
        let mut count = 0;
        for (ti, t) in self.tracks.iter().enumerate() {
            let Some(t) = t else { continue };
            let lost = now_ns.saturating_sub(t.sensed_ns()) > lost_ns;
            if lost && Some(t.id) == self.partner {
                continue;
            }
            let (x, p) = t.predict(now_ns, q);
            predicted[ti] = Some((x, p));
            let first = count;
            for (oi, o) in observations.iter().take(n).enumerate() {
                let Some((nu, s_inv)) = innovation(&x, &p, o) else {
                    continue;
                };
                let d2 = mahalanobis2(&nu, &s_inv);
                if d2 <= gate2 && nu.norm() <= LASER_MAX_GATE && count < pairs.len() {
                    pairs[count] = (d2, ti, oi);
                    count += 1;
                }
            }
            let in_gate = &pairs[first..count];
            let apart = |a: usize, b: usize| {
                let (p, q) = (observations[a].position, observations[b].position);
                (p[0] - q[0]).hypot(p[1] - q[1]) > ONE_PERSON
            };
            if in_gate.iter().any(|a| in_gate.iter().any(|b| apart(a.2, b.2))) {
                // Two people where this one may be (not one person's two legs): the laser
                // cannot tell which.
                count = first;
            }
        }
        let pairs = &mut pairs[..count];
        // The partner's track has first claim on the person in its gate (it has one there, or
        // the check above emptied its pairs): another track on the same person, a duplicate
        // the camera started, must not starve it.
        let partner = self.partner;
        let is_partner = |ti: usize| self.tracks[ti].as_ref().is_some_and(|t| Some(t.id) == partner);
        pairs.sort_unstable_by(|a, b| is_partner(b.1).cmp(&is_partner(a.1)).then(a.0.total_cmp(&b.0)));
        let (mut track_used, mut obs_used) = ([false; MAX_TRACKS], [false; MAX_OBSERVATIONS]);
        for &(_, ti, oi) in pairs.iter() {
            if track_used[ti] || obs_used[oi] {
                continue;
            }
            let (Some(t), Some((x, p))) = (&mut self.tracks[ti], predicted[ti]) else {
                continue;
            };
            if t.correct(x, p, &observations[oi], now_ns, self.cfg.max_speed).is_some() {
                track_used[ti] = true;
                obs_used[oi] = true;
                t.last_ranged_ns = now_ns;
                t.ranged_hits += 1;
            }
        }
        // Re-acquiring near a point (the worker who stepped back from the hand out of the
        // camera's view): the laser's new people there start tracks, and one that has walked
        // (furniture does not) may become the partner.
        let Some(center) = self.acquire_center.filter(|_| self.partner.is_none()) else {
            return;
        };
        for (oi, o) in observations.iter().take(n).enumerate() {
            let near = (o.position[0] - center[0]).hypot(o.position[1] - center[1]) <= self.acquire_radius;
            let laser_born = self.tracks.iter().flatten().filter(|t| t.hits == 0).count();
            if !obs_used[oi] && near && laser_born < MAX_TRACKS / 2 {
                self.start_track(o, now_ns, false);
            }
        }
        let walked = |t: &Track| (t.position[0] - t.appeared[0]).hypot(t.position[1] - t.appeared[1]) >= LASER_WALKED;
        let distance = |t: &Track| (t.appeared[0] - center[0]).hypot(t.appeared[1] - center[1]);
        self.partner = self
            .tracks
            .iter()
            .flatten()
            .filter(|t| t.ranged_hits >= self.cfg.confirm_hits && t.last_ranged_ns == now_ns && walked(t))
            .filter(|t| distance(t) <= self.acquire_radius)
            .min_by(|a, b| distance(a).total_cmp(&distance(b)))
            .map(|t| t.id);
    }

    /// Forgets the partner (the follow-me machine starts a new search).
    pub fn release_partner(&mut self) {
        self.partner = None;
        self.acquire_center = None;
        self.acquire_radius = f64::INFINITY;
    }

    /// Forgets the partner; the next one must be a track that appeared within `radius` of
    /// `center` (x, y in the world), the one that looks most like the partner and then the
    /// closest to it: the worker who was just at the robot's hand and stepped back into view,
    /// not a bystander who walked up from across the hall.
    pub fn release_partner_near(&mut self, center: [f64; 2], radius: f64) {
        self.partner = None;
        self.acquire_center = Some(center);
        self.acquire_radius = radius;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FRAME_NS: u64 = 40_000_000;

    #[test]
    fn a_still_person_converges_to_the_mean_of_scattered_observations() {
        // Observations scattered +-0.35 m along x around (5.5, 0): the estimate settles near
        // the mean with a shrinking covariance, and every one stays in the gate.
        let mut t = Tracker::new(TrackerConfig::default());
        let mut ids = [0; 1];
        let scatter = [0.35, -0.3, 0.1, -0.35, 0.25, -0.1, 0.3, -0.25, 0.0, 0.2];
        for k in 0..100u64 {
            let dx = scatter[(k % 10) as usize];
            let o = Observation {
                covariance: [[0.3 * 0.3, 0.0], [0.0, 0.01 * 0.01]],
                ..Observation::at([5.5 + dx, 0.0], 0.0)
            };
            t.update(k * FRAME_NS, &[o], [0.0, 0.0], &mut ids);
            assert_eq!(ids[0], 1, "frame {k}: the observation went to the one track");
        }
        let (p, c) = t.partner_at(99 * FRAME_NS).unwrap();
        assert!((p[0] - 5.5).abs() < 0.12 && p[1].abs() < 0.01, "{p:?}");
        assert!(c[0][0].sqrt() < 0.15, "{c:?}");
    }

    #[test]
    fn a_walking_person_is_predicted_through_a_gap() {
        let mut t = Tracker::new(TrackerConfig::default());
        let mut ids = [0; 1];
        for k in 0..50u64 {
            let x = 0.6 * k as f64 * 0.04;
            t.update(
                k * FRAME_NS,
                &[Observation::at([2.0 + x, 1.0], 0.03)],
                [0.0, 0.0],
                &mut ids,
            );
        }
        // One second unseen: coasting, predicted 0.6 m on, the uncertainty grown.
        let now = 74 * FRAME_NS;
        assert_eq!(t.update(now, &[], [0.0, 0.0], &mut ids), PartnerState::Coasting);
        let (p, c) = t.partner_at(now).unwrap();
        let truth = 2.0 + 0.6 * 74.0 * 0.04;
        assert!(
            (p[0] - truth).abs() < 0.1 && (p[1] - 1.0).abs() < 0.05,
            "{p:?} against {truth}"
        );
        assert!(c[0][0] > 0.03 * 0.03 * 4.0, "{c:?}");
        // Seen again where the walk took them: the same track.
        t.update(
            75 * FRAME_NS,
            &[Observation::at([2.0 + 0.6 * 3.0, 1.0], 0.03)],
            [0.0, 0.0],
            &mut ids,
        );
        assert_eq!(ids[0], 1);
    }

    #[test]
    fn the_laser_keeps_the_partner_placed_out_of_view_and_starts_no_track() {
        let mut t = Tracker::new(TrackerConfig::default());
        let mut ids = [0; 1];
        for k in 0..10u64 {
            t.update(k * FRAME_NS, &[Observation::at([3.0, 0.0], 0.05)], [0.0, 0.0], &mut ids);
        }
        // The camera loses them; the laser follows them walking off to the side for 4 s (twice
        // `lost_after`), and sees a stranger nobody tracks.
        let mut state = PartnerState::Tracked;
        for k in 10..110u64 {
            let y = -0.5 * (k - 10) as f64 * 0.04;
            let laser = [Observation::at([3.0, y], 0.1), Observation::at([-2.0, 4.0], 0.1)];
            t.update_ranged(k * FRAME_NS, &laser);
            state = t.update(k * FRAME_NS, &[], [0.0, 0.0], &mut ids);
        }
        assert_eq!(state, PartnerState::Coasting, "not lost while the laser has them");
        let (p, _) = t.partner_at(109 * FRAME_NS).unwrap();
        assert!((p[0] - 3.0).abs() < 0.1 && (p[1] + 1.98).abs() < 0.15, "{p:?}");
        assert_eq!(t.tracks().count(), 1, "the laser started no track");
        // The laser gone too: lost after `lost_after`.
        for k in 110..170u64 {
            state = t.update(k * FRAME_NS, &[], [0.0, 0.0], &mut ids);
        }
        assert_eq!(state, PartnerState::Lost);
    }

    #[test]
    fn a_duplicate_track_on_the_partner_does_not_starve_them_of_the_laser() {
        let mut t = Tracker::new(TrackerConfig::default());
        let mut ids = [0; 2];
        for k in 0..10u64 {
            t.update(k * FRAME_NS, &[Observation::at([3.0, 0.0], 0.05)], [0.0, 0.0], &mut ids);
        }
        let partner = t.partner_id().unwrap();
        // One frame sees them twice (the body's axis from two bad detections): a second track
        // starts 0.15 m off, nearer to where the laser then places them.
        t.update(
            10 * FRAME_NS,
            &[Observation::at([3.0, 0.0], 0.05), Observation::at([3.15, 0.05], 0.05)],
            [0.0, 0.0],
            &mut ids,
        );
        assert_eq!(t.tracks().count(), 2);
        // The camera loses them for 4 s (twice `lost_after`); the laser sees one person there.
        let mut state = PartnerState::Tracked;
        for k in 11..111u64 {
            t.update_ranged(k * FRAME_NS, &[Observation::at([3.12, 0.04], 0.1)]);
            state = t.update(k * FRAME_NS, &[], [0.0, 0.0], &mut ids);
        }
        assert_eq!(t.partner_id(), Some(partner));
        assert_eq!(
            state,
            PartnerState::Coasting,
            "the partner lost while the laser had them"
        );
        let (p, _) = t.partner_at(110 * FRAME_NS).unwrap();
        assert!((p[0] - 3.12).hypot(p[1] - 0.04) < 0.05, "{p:?}");
    }

    #[test]
    fn released_at_the_hand_the_laser_finds_the_worker_who_walks_off_not_a_stand() {
        let mut t = Tracker::new(TrackerConfig::default());
        let mut ids = [0; 1];
        t.release_partner_near([2.0, 0.0], 1.7);
        // A still blob 0.5 m from the hand (an unmapped stand), and the worker walking off
        // from beside the hand at 0.6 m/s; the camera sees neither.
        for k in 0..40u64 {
            let worker = [2.3, -0.3 - 0.6 * k as f64 * 0.04];
            t.update_ranged(
                k * FRAME_NS,
                &[Observation::at([2.5, 0.2], 0.1), Observation::at(worker, 0.1)],
            );
            t.update(k * FRAME_NS, &[], [0.0, 0.0], &mut ids);
        }
        let partner = t.partner_id().and_then(|id| t.track(id)).unwrap();
        assert!((partner.position[1] + 1.24).abs() < 0.15, "{partner:?}");
        assert_eq!(partner.hits, 0, "the laser's alone");
    }

    #[test]
    fn appearance_decides_between_two_equally_close_people() {
        let mut t = Tracker::new(TrackerConfig::default());
        let mut ids = [0; 2];
        let look = |o: Observation, h: f64| Observation { height: Some(h), ..o };
        for k in 0..20u64 {
            t.update(
                k * FRAME_NS,
                &[look(Observation::at([3.0, 0.0], 0.05), 1.5)],
                [0.0, 0.0],
                &mut ids,
            );
        }
        // Released near (3, 0): two people appear 0.2 m either side, the shorter one (not the
        // partner) a bit closer to the point.
        t.release_partner_near([3.0, 0.0], 1.5);
        let mut state = PartnerState::Searching;
        for k in 100..110u64 {
            let a = look(Observation::at([3.0, 0.15], 0.05), 1.3);
            let b = look(Observation::at([3.0, -0.25], 0.05), 1.5);
            state = t.update(k * FRAME_NS, &[a, b], [0.0, 0.0], &mut ids);
        }
        assert_eq!(state, PartnerState::Tracked);
        let partner = t.track(t.partner_id().unwrap()).unwrap();
        assert!((partner.position[1] + 0.25).abs() < 0.05, "{partner:?}");
    }
}
