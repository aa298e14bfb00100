//! Tracking people on the floor and keeping the partner's identity: tracks with a
//! constant-velocity prediction, observations assigned to tracks by global nearest neighbour
//! inside a gate that grows with the time since a track was seen, new tracks for the rest.
//! The partner is the first confirmed track (seen `confirm_hits` times) closest to the
//! robot, and stays that track: a bystander has its own track, so passing in front of the
//! partner does not take the identity. Gates grow with the time a track is unseen, up to
//! `lost_after`. A partner not seen for `lost_after` is lost: the output says so, its track
//! takes no more observations (nobody who appears later inherits the identity), and only
//! [`Tracker::release_partner`] (the follow-me machine's decision) starts a new search.

use serde::Deserialize;

/// Tracks kept at most.
pub const MAX_TRACKS: usize = 16;
/// A track seen again after this long unseen has appeared anew where it is seen (ns).
pub const REAPPEAR_NS: u64 = 500_000_000;

/// The tracker's parameters (`[vision.tracking]`); a key left out takes its default.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerConfig {
    /// Gate radius for a track seen this frame (m).
    pub gate: f64,
    /// Walking speed bound: the gate grows by this times the time unseen (m/s).
    pub max_speed: f64,
    /// Detections before a track can become the partner.
    pub confirm_hits: u32,
    /// A track unseen for this long is dropped; the partner's is lost (s).
    pub lost_after: f64,
    /// Smoothing of the velocity estimate (alpha-beta filter's beta).
    pub velocity_gain: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            gate: 0.5,
            max_speed: 1.5,
            confirm_hits: 3,
            lost_after: 2.0,
            velocity_gain: 0.3,
        }
    }
}

/// One person's track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Track {
    /// Identity, never reused.
    pub id: u32,
    /// Position on the floor (world, m).
    pub position: [f64; 2],
    /// Velocity (m/s).
    pub velocity: [f64; 2],
    /// When last seen (ns).
    pub last_seen_ns: u64,
    /// Times seen.
    pub hits: u32,
    /// Where it appeared: where it was first seen, or seen again after `REAPPEAR_NS` unseen
    /// (world, m).
    pub appeared: [f64; 2],
}

impl Track {
    fn predicted(&self, now_ns: u64) -> [f64; 2] {
        let dt = (now_ns.saturating_sub(self.last_seen_ns)) as f64 * 1e-9;
        [
            self.position[0] + self.velocity[0] * dt,
            self.position[1] + self.velocity[1] * dt,
        ]
    }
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

    /// One frame at `now_ns`: the people's floor positions seen (world), the robot's
    /// position; returns, per observation, the id of the track it went to, and the
    /// partner's state.
    pub fn update(
        &mut self,
        now_ns: u64,
        observations: &[[f64; 2]],
        robot: [f64; 2],
        assigned: &mut [u32],
    ) -> PartnerState {
        let n = observations.len().min(assigned.len());
        assigned[..n].fill(0);
        // Global nearest neighbour, greedy over the pairs sorted by distance.
        let mut pairs = [(f64::INFINITY, 0usize, 0usize); MAX_TRACKS * 8];
        let mut count = 0;
        let lost_ns = (self.cfg.lost_after * 1e9) as u64;
        for (ti, t) in self.tracks.iter().enumerate() {
            let Some(t) = t else { continue };
            let unseen_ns = now_ns.saturating_sub(t.last_seen_ns);
            if Some(t.id) == self.partner && unseen_ns > lost_ns {
                // A lost partner takes no observation: whoever appears is someone else until
                // the follow-me machine releases the partner.
                continue;
            }
            let p = t.predicted(now_ns);
            let unseen = (unseen_ns.min(lost_ns)) as f64 * 1e-9;
            let gate = self.cfg.gate + self.cfg.max_speed * unseen;
            for (oi, o) in observations.iter().take(n).enumerate() {
                let d = (o[0] - p[0]).hypot(o[1] - p[1]);
                if d <= gate && count < pairs.len() {
                    pairs[count] = (d, ti, oi);
                    count += 1;
                }
            }
        }
        let pairs = &mut pairs[..count];
        pairs.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        let mut track_used = [false; MAX_TRACKS];
        let mut obs_used = [false; MAX_TRACKS * 8];
        for &(_, ti, oi) in pairs.iter() {
            if track_used[ti] || obs_used[oi] {
                continue;
            }
            track_used[ti] = true;
            obs_used[oi] = true;
            if let Some(t) = &mut self.tracks[ti] {
                let dt = (now_ns.saturating_sub(t.last_seen_ns)) as f64 * 1e-9;
                let o = observations[oi];
                if dt > 0.0 {
                    for ((vel, new), old) in t.velocity.iter_mut().zip(o).zip(t.position) {
                        *vel += self.cfg.velocity_gain * ((new - old) / dt - *vel);
                    }
                }
                if now_ns.saturating_sub(t.last_seen_ns) > REAPPEAR_NS {
                    t.appeared = o;
                }
                t.position = o;
                t.last_seen_ns = now_ns;
                t.hits += 1;
                assigned[oi] = t.id;
            }
        }
        // New tracks for the rest.
        for (oi, o) in observations.iter().take(n).enumerate() {
            if obs_used[oi] {
                continue;
            }
            if let Some(slot) = self.tracks.iter_mut().find(|t| t.is_none()) {
                *slot = Some(Track {
                    id: self.next_id,
                    position: *o,
                    velocity: [0.0; 2],
                    last_seen_ns: now_ns,
                    hits: 1,
                    appeared: *o,
                });
                assigned[oi] = self.next_id;
                self.next_id += 1;
            }
        }
        // Drop stale tracks (the partner's is kept while lost: its identity is reported).
        for slot in self.tracks.iter_mut() {
            if let Some(t) = slot {
                if now_ns.saturating_sub(t.last_seen_ns) > 2 * lost_ns && Some(t.id) != self.partner {
                    *slot = None;
                }
            }
        }
        if self.partner.is_none() {
            // A first partner: the confirmed track closest to the robot. Re-acquiring near a
            // point: a track that appeared (or reappeared) there, closest to it, wherever it has
            // walked since (the worker steps back from the hand into view; a bystander walks up
            // from afar).
            let (center, origin): (_, fn(&Track) -> [f64; 2]) = match self.acquire_center {
                Some(c) => (c, |t| t.appeared),
                None => (robot, |t| t.position),
            };
            let distance = |t: &Track| {
                let p = origin(t);
                (p[0] - center[0]).hypot(p[1] - center[1])
            };
            self.partner = self
                .tracks
                .iter()
                .flatten()
                .filter(|t| t.hits >= self.cfg.confirm_hits && t.last_seen_ns == now_ns)
                .filter(|t| distance(t) <= self.acquire_radius)
                .min_by(|a, b| distance(a).total_cmp(&distance(b)))
                .map(|t| t.id);
        }
        match self.partner.and_then(|id| self.track(id)) {
            None => PartnerState::Searching,
            Some(t) if t.last_seen_ns == now_ns => PartnerState::Tracked,
            Some(t) if now_ns.saturating_sub(t.last_seen_ns) <= lost_ns => PartnerState::Coasting,
            Some(_) => PartnerState::Lost,
        }
    }

    /// Forgets the partner (the follow-me machine starts a new search).
    pub fn release_partner(&mut self) {
        self.partner = None;
        self.acquire_center = None;
        self.acquire_radius = f64::INFINITY;
    }

    /// Forgets the partner; the next one must be a track that appeared within `radius` of
    /// `center` (x, y in the world), the closest to it: the worker who was just at the robot's
    /// hand and stepped back into view, not a bystander who walked up from across the hall.
    pub fn release_partner_near(&mut self, center: [f64; 2], radius: f64) {
        self.partner = None;
        self.acquire_center = Some(center);
        self.acquire_radius = radius;
    }
}
