//! The run's recording as MCAP (`recording.mcap`), for Foxglove and the `mcap` tools: zstd
//! chunks of JSON messages. The robot's signals, one channel per group, each with a strict
//! JSON schema of its own (every field required, with its unit; flags as booleans, modes and
//! states as names); the 3D scene in Foxglove's schemas (see [`crate::foxglove`]): the frame
//! tree world -> odom -> base_link -> the Panda's links, the camera and the laser; the robot's
//! model on `/robot_description` and as an attachment; obstacles, toolbox, carriage, start and
//! end; the partner's skeleton, true and tracked, with the interaction and safety zones; the
//! walkers, the goal, the base's path, the end effector's planned and executed paths; the
//! laser; the costmap. A metadata record names the scenario, the seed, the config files'
//! contents, moca's version and the kernel. Log times are the run's start on the wall clock
//! plus simulated time. Written after the run, off any real-time path.

use crate::foxglove::{self as fg, colour};
use crate::record::{SceneSample, RECORD_COLUMNS};
use moca_hal::sim::world::{skeleton, Scenario};
use moca_model::spatial::Se3;
use moca_model::Model;
use moca_tasks::followme::FollowMeConfig;
use moca_tasks::planning::costmap::Costmap;
use serde_json::{json, Value};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::io::{Seek, Write};

/// What a recorded column is in a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Field {
    /// A number, always there, in this unit.
    Number(&'static str),
    /// A number, `null` where there was none (in this unit).
    Maybe(&'static str),
    /// A count.
    Count,
    /// A flag.
    Flag,
    /// A name among these, from its code (the index).
    Name(&'static [&'static str]),
}

const MODES: &[&str] = &[
    "visual", "haptic", "grasp", "place", "stopped", "release", "return", "search",
];
const TOOLBOX: &[&str] = &["resting", "in_hand", "on_carriage"];
const GRIPPER: &[&str] = &["open", "closing", "closed_empty", "holding", "opening"];

const fn n(unit: &'static str) -> Field {
    Field::Number(unit)
}

/// The field of `/moca/followme/distance`, derived from the recorded hand and partner.
const HAND_TO_PARTNER: &str = "partner_distance";

/// The robot's signals: each topic, and its fields (recorded columns) with what they are.
pub const TOPICS: [(&str, &[(&str, Field)]); 12] = [
    (
        "/moca/base/odometry",
        &[("odom_x", n("m")), ("odom_y", n("m")), ("odom_yaw", n("rad"))],
    ),
    (
        "/sim/base/pose",
        &[("base_x", n("m")), ("base_y", n("m")), ("base_yaw", n("rad"))],
    ),
    (
        "/moca/arm/state",
        &[
            ("q1", n("rad")),
            ("q2", n("rad")),
            ("q3", n("rad")),
            ("q4", n("rad")),
            ("q5", n("rad")),
            ("q6", n("rad")),
            ("q7", n("rad")),
            ("dq1", n("rad/s")),
            ("dq2", n("rad/s")),
            ("dq3", n("rad/s")),
            ("dq4", n("rad/s")),
            ("dq5", n("rad/s")),
            ("dq6", n("rad/s")),
            ("dq7", n("rad/s")),
        ],
    ),
    (
        "/moca/arm/command",
        &[
            ("tau1", n("Nm")),
            ("tau2", n("Nm")),
            ("tau3", n("Nm")),
            ("tau4", n("Nm")),
            ("tau5", n("Nm")),
            ("tau6", n("Nm")),
            ("tau7", n("Nm")),
            ("base_torque_x", n("N")),
            ("base_torque_y", n("N")),
            ("base_torque_yaw", n("Nm")),
        ],
    ),
    (
        "/moca/arm/ee_force",
        &[
            ("ee_force", n("N, the norm")),
            ("ee_fx", n("N, world x")),
            ("ee_fy", n("N, world y")),
            ("ee_fz", n("N, world z")),
        ],
    ),
    (
        "/sim/arm/tcp",
        &[("tcp_x", n("m")), ("tcp_y", n("m")), ("tcp_z", n("m"))],
    ),
    (
        "/sim/partner",
        &[
            ("partner_x", n("m")),
            ("partner_y", n("m")),
            ("partner_yaw", n("rad")),
            ("partner_step", Field::Count),
            ("push_x", n("N")),
            ("push_y", n("N")),
            ("push_z", n("N")),
        ],
    ),
    (
        "/moca/vision/partner",
        &[
            ("tracked", Field::Flag),
            ("tracked_x", Field::Maybe("m")),
            ("tracked_y", Field::Maybe("m")),
        ],
    ),
    (
        "/moca/followme/state",
        &[
            ("mode", Field::Name(MODES)),
            ("goal_x", Field::Maybe("m")),
            ("goal_y", Field::Maybe("m")),
        ],
    ),
    (
        "/moca/planner/reference",
        &[
            ("ee_des_x", Field::Maybe("m")),
            ("ee_des_y", Field::Maybe("m")),
            ("base_ref_x", Field::Maybe("m")),
            ("base_ref_y", Field::Maybe("m")),
            ("base_ref_yaw", Field::Maybe("rad")),
        ],
    ),
    (
        "/sim/world",
        &[
            ("collisions", Field::Count),
            ("toolbox", Field::Name(TOOLBOX)),
            ("gripper", Field::Name(GRIPPER)),
        ],
    ),
    (
        "/moca/followme/distance",
        &[(HAND_TO_PARTNER, n("m, end effector to partner, x-y"))],
    ),
];

/// What can go wrong writing the file.
#[derive(Debug, thiserror::Error)]
pub enum McapLogError {
    /// A topic names a column the recording does not have (a programming error, caught by
    /// the tests).
    #[error("topic {topic}: no column {column} in the recording")]
    NoColumn {
        /// The topic.
        topic: &'static str,
        /// The column.
        column: &'static str,
    },
    /// A row of the wrong width.
    #[error("a row of {0} values, the recording has {1} columns")]
    Row(usize, usize),
    /// The bytes do not start as a recording does.
    #[error("not a moca recording (no MOCASIM1 header)")]
    NotARecording,
    /// The MCAP writer.
    #[error("mcap: {0}")]
    Mcap(#[from] mcap::McapError),
}

/// The schema's name of a signal topic: `moca.` and its path, `/moca/base/odometry` ->
/// `moca.base.odometry`, `/sim/world` -> `moca.sim.world`.
fn schema_name(topic: &str) -> String {
    let path = topic.strip_prefix("/moca").unwrap_or(topic);
    format!("moca{}", path.replace('/', "."))
}

/// The strict JSON schema of a topic's message: `t` and its fields, all required, no others.
fn schema(topic: &str, fields: &[(&str, Field)]) -> String {
    let mut props = serde_json::Map::new();
    props.insert(
        "t".into(),
        json!({ "type": "number", "minimum": 0, "description": "simulated time (s)" }),
    );
    for (name, field) in fields {
        let p = match field {
            Field::Number(unit) => json!({ "type": "number", "description": unit }),
            Field::Maybe(unit) => {
                json!({ "type": ["number", "null"], "description": format!("{unit}; null when there is none") })
            }
            Field::Count => json!({ "type": "integer", "minimum": 0 }),
            Field::Flag => json!({ "type": "boolean" }),
            Field::Name(names) => json!({ "type": "string", "enum": names }),
        };
        props.insert((*name).into(), p);
    }
    let mut required = vec!["t".to_string()];
    required.extend(fields.iter().map(|(n, _)| n.to_string()));
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": topic,
        "type": "object",
        "properties": props,
        "required": required,
        "additionalProperties": false,
    })
    .to_string()
}

fn value(field: Field, v: f64) -> Value {
    match field {
        Field::Number(_) | Field::Maybe(_) => fg::num(v, 6),
        Field::Count => json!(if v.is_finite() && v >= 0.0 { v as u64 } else { 0 }),
        Field::Flag => json!(v != 0.0),
        Field::Name(names) => json!(names.get(v as usize).copied().unwrap_or(names[0])),
    }
}

/// The robot and the world as the scene draws them, beside the recording's rows.
#[derive(Debug, Clone)]
pub struct SceneContext<'a> {
    /// The world.
    pub scenario: &'a Scenario,
    /// The zones around the partner.
    pub followme: &'a FollowMeConfig,
    /// The arm's model.
    pub arm: &'a Model,
    /// `panda_link0` on the base.
    pub arm_mount: Se3,
    /// The left camera's optical centre on the base (x forward).
    pub camera_mount: Se3,
    /// The laser on the base.
    pub laser_mount: Se3,
    /// The base's footprint (length, width, m).
    pub footprint: [f64; 2],
    /// The planner's map of the scenario.
    pub costmap: Option<&'a Costmap>,
    /// The wall clock at simulated time 0 (ns since the Unix epoch).
    pub epoch_ns: u64,
    /// The metadata record's entries (scenario, seed, config files, version, kernel).
    pub metadata: BTreeMap<String, String>,
}

/// The transforms are written every this many ns of simulated time (20 Hz).
const TF_EVERY_NS: u64 = 50_000_000;
/// The paths grow by one segment every this many ns (1 Hz), sampled every 100 ms.
const PATH_EVERY_NS: u64 = 1_000_000_000;

/// OpenPose's BODY_25 limbs: the keypoints each joins.
const LIMBS: [(usize, usize); 24] = [
    (1, 8),
    (1, 2),
    (1, 5),
    (2, 3),
    (3, 4),
    (5, 6),
    (6, 7),
    (8, 9),
    (9, 10),
    (10, 11),
    (8, 12),
    (12, 13),
    (13, 14),
    (1, 0),
    (0, 15),
    (15, 17),
    (0, 16),
    (16, 18),
    (14, 19),
    (19, 20),
    (14, 21),
    (11, 22),
    (22, 23),
    (11, 24),
];

/// The limbs of `k` (keypoints; a limb with a keypoint not finite is left out) as segments.
fn limbs(k: &[[f64; 3]]) -> Vec<[f64; 3]> {
    LIMBS
        .iter()
        .filter(|(a, b)| k[*a].iter().chain(&k[*b]).all(|v| v.is_finite()))
        .flat_map(|(a, b)| [k[*a], k[*b]])
        .collect()
}

struct Channels {
    ids: BTreeMap<&'static str, u16>,
    seq: u32,
}

impl Channels {
    fn write<W: Write + Seek>(
        &mut self,
        w: &mut mcap::Writer<W>,
        topic: &str,
        log_time: u64,
        msg: &Value,
    ) -> Result<(), McapLogError> {
        let id = self.ids[topic];
        self.seq = self.seq.wrapping_add(1);
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: id,
                sequence: self.seq,
                log_time,
                publish_time: log_time,
            },
            msg.to_string().as_bytes(),
        )?;
        Ok(())
    }
}

/// Writes `rows` (each a full recording row, time first) and the scene's `samples` to `out` as
/// MCAP, with the scene `ctx` describes.
pub fn write<W: Write + Seek>(
    out: W,
    rows: &[[f64; RECORD_COLUMNS.len()]],
    samples: &[SceneSample],
    ctx: &SceneContext,
) -> Result<(), McapLogError> {
    let index = |topic: &'static str, column: &'static str| {
        RECORD_COLUMNS
            .iter()
            .position(|c| *c == column)
            .ok_or(McapLogError::NoColumn { topic, column })
    };
    let col = |name: &'static str| index("/", name);
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .library(concat!("moca ", env!("CARGO_PKG_VERSION")))
        .create(out)?;
    let mut channels = Channels {
        ids: BTreeMap::new(),
        seq: 0,
    };
    let mut signal_topics = Vec::with_capacity(TOPICS.len());
    let mut add = |w: &mut mcap::Writer<W>, topic: &'static str, name: &str, schema: &str| {
        let schema_id = w.add_schema(name, "jsonschema", schema.as_bytes())?;
        let id = w.add_channel(schema_id, topic, "json", &BTreeMap::new())?;
        channels.ids.insert(topic, id);
        Ok::<_, McapLogError>(())
    };
    for (topic, fields) in TOPICS {
        let cols = fields
            .iter()
            .map(|(c, f)| {
                // The one field that is no column: derived from the hand's and the partner's.
                if *c == HAND_TO_PARTNER {
                    Ok((None, *f))
                } else {
                    index(topic, c).map(|k| (Some(k), *f))
                }
            })
            .collect::<Result<Vec<_>, _>>()?;
        add(&mut w, topic, &schema_name(topic), &schema(topic, fields))?;
        signal_topics.push((topic, fields, cols));
    }
    for (topic, name, schema) in [
        ("/tf", "foxglove.FrameTransforms", fg::FRAME_TRANSFORMS),
        ("/tf_static", "foxglove.FrameTransforms", fg::FRAME_TRANSFORMS),
        ("/scene/world", "foxglove.SceneUpdate", fg::SCENE_UPDATE),
        ("/scene/people", "foxglove.SceneUpdate", fg::SCENE_UPDATE),
        ("/scene/paths", "foxglove.SceneUpdate", fg::SCENE_UPDATE),
        ("/laser", "foxglove.LaserScan", fg::LASER_SCAN),
        ("/map", "foxglove.Grid", fg::GRID),
    ] {
        add(&mut w, topic, name, schema)?;
    }
    add(
        &mut w,
        "/robot_description",
        "std_msgs/String",
        &json!({
            "title": "std_msgs/String",
            "type": "object",
            "properties": { "data": { "type": "string", "description": "the robot's URDF" } },
            "required": ["data"],
            "additionalProperties": false,
        })
        .to_string(),
    )?;
    let urdf = fg::display_urdf(
        ctx.arm,
        &ctx.arm_mount,
        ctx.footprint,
        &ctx.camera_mount,
        &ctx.laser_mount,
    );
    let t0 = ctx.epoch_ns;
    let mut metadata = ctx.metadata.clone();
    metadata.insert("epoch".into(), format!("log_time {t0} ns is simulated time 0"));
    w.write_metadata(&mcap::records::Metadata {
        name: "moca".into(),
        metadata,
    })?;
    w.attach(&mcap::Attachment {
        log_time: t0,
        create_time: t0,
        name: "moca.urdf".into(),
        media_type: "application/xml".into(),
        data: Cow::Borrowed(urdf.as_bytes()),
    })?;
    channels.write(&mut w, "/robot_description", t0, &json!({ "data": urdf }))?;
    let tree = fg::frame_tree(ctx.arm);
    let root = ctx.arm.frames[0].name.as_str();
    channels.write(
        &mut w,
        "/tf_static",
        t0,
        &json!({ "transforms": [
            fg::transform(t0, "base_link", root, &ctx.arm_mount),
            fg::transform(t0, "base_link", "camera", &ctx.camera_mount),
            fg::transform(t0, "base_link", "laser", &ctx.laser_mount),
        ] }),
    )?;
    channels.write(&mut w, "/scene/world", t0, &world_scene(t0, ctx))?;
    if let Some(map) = ctx.costmap {
        channels.write(&mut w, "/map", t0, &grid(t0, map))?;
    }

    let t = col("t")?;
    let (base, odom, q0) = (col("base_x")?, col("odom_x")?, col("q1")?);
    let (partner, tracked, goal) = (col("partner_x")?, col("tracked_x")?, col("goal_x")?);
    let (tcp, ee_des, base_ref) = (col("tcp_x")?, col("ee_des_x")?, col("base_ref_x")?);
    let mut data = moca_model::Data::new(ctx.arm);
    let (mut next_tf, mut next_path, mut path_from) = (0u64, PATH_EVERY_NS, 0usize);
    let mut scene = samples.iter().peekable();
    for (k, row) in rows.iter().enumerate() {
        let sim_ns = (row[t] * 1e9).round().max(0.0) as u64;
        let ns = t0 + sim_ns;
        for (topic, fields, cols) in &signal_topics {
            let mut msg = serde_json::Map::new();
            msg.insert("t".into(), fg::num(row[t], 3));
            for ((name, _), &(c, field)) in fields.iter().zip(cols) {
                let v = c.map_or_else(
                    || (row[tcp] - row[partner]).hypot(row[tcp + 1] - row[partner + 1]),
                    |k| row[k],
                );
                msg.insert((*name).into(), value(field, v));
            }
            channels.write(&mut w, topic, ns, &Value::Object(msg))?;
        }
        if sim_ns >= next_tf {
            next_tf = sim_ns - sim_ns % TF_EVERY_NS + TF_EVERY_NS;
            let truth = fg::planar([row[base], row[base + 1], row[base + 2]]);
            let believed = fg::planar([row[odom], row[odom + 1], row[odom + 2]]);
            let mut transforms = vec![
                fg::transform(ns, "world", "odom", &truth.compose(&believed.inverse())),
                fg::transform(ns, "odom", "base_link", &believed),
            ];
            let q: Vec<f64> = (0..ctx.arm.nv()).map(|j| row[q0 + j]).collect();
            moca_model::algorithms::forward_kinematics(ctx.arm, &mut data, &q);
            moca_model::algorithms::update_frame_placements(ctx.arm, &mut data);
            let at = |f: usize| moca_model::algorithms::frame_placement(ctx.arm, &data, f);
            for (child, parent) in &tree {
                transforms.push(fg::transform(
                    ns,
                    &ctx.arm.frames[*parent].name,
                    &ctx.arm.frames[*child].name,
                    &at(*parent).inverse().compose(&at(*child)),
                ));
            }
            channels.write(&mut w, "/tf", ns, &json!({ "transforms": transforms }))?;
        }
        while let Some(s) = scene.next_if(|s| s.t <= row[t] + 1e-9) {
            let sns = t0 + (s.t * 1e9).round() as u64;
            channels.write(
                &mut w,
                "/scene/people",
                sns,
                &people_scene(sns, s, row, ctx, [partner, tracked, goal]),
            )?;
            if let Some(scan) = &s.scan {
                channels.write(&mut w, "/laser", sns, &laser(sns, scan))?;
            }
        }
        if sim_ns >= next_path || k + 1 == rows.len() {
            next_path = sim_ns - sim_ns % PATH_EVERY_NS + PATH_EVERY_NS;
            // Every tenth row (100 ms at the default period) from the last segment's end.
            let picked: Vec<&[f64; RECORD_COLUMNS.len()]> =
                rows[path_from..=k].iter().step_by(10).chain([row]).collect();
            let trail = |c: usize, z: f64| -> Vec<[f64; 3]> {
                picked
                    .iter()
                    .filter(|r| r[c].is_finite() && r[c + 1].is_finite())
                    .map(|r| [r[c], r[c + 1], z])
                    .collect()
            };
            let segment = path_from;
            let entities: Vec<Value> = [
                ("base", trail(base, 0.01), colour(0.2, 0.4, 0.9, 1.0)),
                ("base_planned", trail(base_ref, 0.015), colour(0.6, 0.3, 0.8, 1.0)),
                ("ee", trail(tcp, 0.02), colour(0.1, 0.7, 0.3, 1.0)),
                ("ee_planned", trail(ee_des, 0.03), colour(0.95, 0.55, 0.1, 1.0)),
            ]
            .into_iter()
            .filter(|(_, p, _)| p.len() >= 2)
            .map(|(id, p, c)| {
                fg::entity(
                    ns,
                    "world",
                    &format!("{id}/{segment}"),
                    json!({ "lines": [fg::line(&p, 0.02, c, false)] }),
                )
            })
            .collect();
            channels.write(
                &mut w,
                "/scene/paths",
                ns,
                &json!({ "deletions": [], "entities": entities }),
            )?;
            path_from = k;
        }
    }
    w.finish()?;
    Ok(())
}

/// The static world: obstacles (labelled), the toolbox, the carriage's place at the start, the
/// robot's start and the partner's final place.
fn world_scene(ns: u64, ctx: &SceneContext) -> Value {
    let s = ctx.scenario;
    let grey = colour(0.55, 0.55, 0.6, 0.9);
    let label = colour(1.0, 1.0, 1.0, 1.0);
    let mut entities: Vec<Value> = s
        .obstacle
        .iter()
        .enumerate()
        .map(|(i, o)| {
            fg::entity(
                ns,
                "world",
                &format!("obstacle[{i}]"),
                json!({
                    "cubes": [fg::cube(fg::pose_xy_yaw([o.center[0], o.center[1], 0.5], o.yaw), [o.size[0], o.size[1], 1.0], grey.clone())],
                    "texts": [fg::text([o.center[0], o.center[1], 1.15], &format!("obstacle[{i}]"), 0.15, label.clone())],
                }),
            )
        })
        .collect();
    let tb = s.toolbox.position;
    entities.push(fg::entity(
        ns,
        "world",
        "toolbox",
        json!({
            "cubes": [fg::cube(fg::pose_xy_yaw([tb[0] + 0.12, tb[1], tb[2] - 0.05], 0.0), [0.3, 0.2, 0.12], colour(0.85, 0.15, 0.1, 1.0))],
            "texts": [fg::text([tb[0], tb[1], tb[2] + 0.25], "toolbox", 0.12, label.clone())],
        }),
    ));
    let (start, end) = (s.base.initial_pose, s.partner_end());
    for (id, at, c) in [
        ("start", [start[0], start[1]], colour(0.2, 0.8, 0.2, 0.8)),
        ("end", end, colour(0.9, 0.2, 0.6, 0.8)),
    ] {
        entities.push(fg::entity(
            ns,
            "world",
            id,
            json!({
                "spheres": [fg::sphere([at[0], at[1], 0.02], 0.15, c)],
                "texts": [fg::text([at[0], at[1], 0.3], id, 0.15, label.clone())],
            }),
        ));
    }
    let k = s.carriage;
    entities.push(fg::entity(
        ns,
        "base_link",
        "carriage",
        json!({
            "cubes": [fg::cube(fg::pose_xy_yaw([k[0], k[1], k[2] - 0.02], 0.0), [0.3, 0.25, 0.04], colour(0.6, 0.45, 0.25, 1.0))],
            "texts": [fg::text([k[0], k[1], k[2] + 0.2], "carriage", 0.1, label)],
        }),
    ));
    json!({ "deletions": [], "entities": entities })
}

/// The people at one scene sample: the partner's skeleton (true and tracked), the interaction
/// and safety zones about them, the walkers, the goal.
fn people_scene(
    ns: u64,
    s: &SceneSample,
    row: &[f64; RECORD_COLUMNS.len()],
    ctx: &SceneContext,
    at: [usize; 3],
) -> Value {
    let [partner, tracked, goal] = at;
    let p = [row[partner], row[partner + 1]];
    let truth = skeleton(p, row[partner + 2], ctx.scenario.partner.height);
    let mut entities = vec![fg::entity(
        ns,
        "world",
        "partner",
        json!({
            "lines": [
                fg::segments(&limbs(&truth), 0.03, colour(0.95, 0.85, 0.2, 1.0)),
                fg::circle(p, ctx.followme.delta_human, 0.01, 0.02, colour(0.9, 0.1, 0.1, 1.0)),
                fg::circle(p, ctx.followme.delta_safety, 0.01, 0.02, colour(0.95, 0.6, 0.1, 1.0)),
            ],
            "texts": [fg::text([p[0], p[1], truth[0][2] + 0.3], "partner", 0.15, colour(1.0, 1.0, 1.0, 1.0))],
        }),
    )];
    let shown: Vec<[f64; 3]> = s
        .tracked
        .map(|k| k.iter().map(|p| p.map(f64::from)).collect())
        .unwrap_or_default();
    let mut tracked_prims = json!({ "lines": [] });
    if !shown.is_empty() {
        tracked_prims = json!({ "lines": [fg::segments(&limbs(&shown), 0.02, colour(0.1, 0.8, 0.95, 1.0))] });
    } else if row[tracked].is_finite() {
        tracked_prims = json!({ "spheres": [fg::sphere([row[tracked], row[tracked + 1], 1.5], 0.12, colour(0.1, 0.8, 0.95, 1.0))] });
    }
    entities.push(fg::entity(ns, "world", "partner_tracked", tracked_prims));
    for (i, wk) in ctx.scenario.walker.iter().enumerate() {
        let at = wk.position_at(s.t);
        entities.push(fg::entity(
            ns,
            "world",
            &format!("walker[{i}]"),
            json!({ "cylinders": [fg::cylinder(fg::pose_xy_yaw([at[0], at[1], 0.85], 0.0), 0.4, 1.7, colour(0.6, 0.3, 0.8, 0.8))] }),
        ));
    }
    let g = [row[goal], row[goal + 1]];
    entities.push(fg::entity(
        ns,
        "world",
        "goal",
        if g.iter().all(|v| v.is_finite()) {
            json!({ "spheres": [fg::sphere([g[0], g[1], 1.0], 0.1, colour(0.95, 0.55, 0.1, 1.0))] })
        } else {
            json!({ "spheres": [] })
        },
    ));
    json!({ "deletions": [], "entities": entities })
}

/// A scan as `foxglove.LaserScan` in the laser's frame; a beam with no return is range 0 with
/// intensity 0 (JSON has no infinity), a return has intensity 1.
fn laser(ns: u64, scan: &crate::record::ScanSample) -> Value {
    let n = scan.ranges.len();
    let end = scan.angle_min + scan.angle_increment * n.saturating_sub(1) as f64;
    let hit = |r: &f32| r.is_finite() && f64::from(*r) <= scan.range_max;
    json!({
        "timestamp": fg::time(ns),
        "frame_id": "laser",
        "pose": fg::pose_xy_yaw([0.0; 3], 0.0),
        "start_angle": scan.angle_min,
        "end_angle": end,
        "ranges": scan.ranges.iter().map(|r| if hit(r) { fg::num(f64::from(*r), 3) } else { json!(0) }).collect::<Vec<_>>(),
        "intensities": scan.ranges.iter().map(|r| json!(u8::from(hit(r)))).collect::<Vec<_>>(),
    })
}

/// The planner's costmap as `foxglove.Grid`: one `uint8` cost per cell (254 an obstacle, 253
/// the footprint's inscribed radius, lower the inflation), rows along y.
fn grid(ns: u64, map: &Costmap) -> Value {
    let (w, _) = map.size();
    let o = map.origin();
    let r = map.resolution();
    json!({
        "timestamp": fg::time(ns),
        "frame_id": "world",
        "pose": fg::pose_xy_yaw([o[0], o[1], 0.0], 0.0),
        "column_count": w,
        "cell_size": { "x": r, "y": r },
        "row_stride": w,
        "cell_stride": 1,
        "fields": [{ "name": "cost", "offset": 0, "type": 1 }],
        "data": fg::base64(map.costs()),
    })
}

/// The rows of a recording file's bytes (`MOCASIM1`, the column count, rows of f64 LE).
pub fn rows_of(bytes: &[u8]) -> Result<Vec<[f64; RECORD_COLUMNS.len()]>, McapLogError> {
    let n = RECORD_COLUMNS.len();
    if bytes.get(..8) != Some(&crate::record::RECORDING_MAGIC[..]) {
        return Err(McapLogError::NotARecording);
    }
    let width = bytes
        .get(8..12)
        .map_or(0, |b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
    if width != n {
        return Err(McapLogError::Row(width, n));
    }
    Ok(bytes[12..]
        .chunks_exact(8 * n)
        .map(|chunk| {
            let mut row = [0.0; RECORD_COLUMNS.len()];
            for (v, b) in row.iter_mut().zip(chunk.chunks_exact(8)) {
                *v = f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]);
            }
            row
        })
        .collect())
}

/// The recording's rows as CSV: a header row of [`RECORD_COLUMNS`], then one row per record
/// (a value not finite reads `NaN` or `inf`). The arm's replay backend plays it as it is.
pub fn write_csv<W: Write>(mut out: W, rows: &[[f64; RECORD_COLUMNS.len()]]) -> std::io::Result<()> {
    writeln!(out, "{}", RECORD_COLUMNS.join(","))?;
    for row in rows {
        let mut sep = "";
        for v in row {
            write!(out, "{sep}{v}")?;
            sep = ",";
        }
        writeln!(out)?;
    }
    out.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_reads_back_as_csv_and_anything_else_is_refused() {
        let mut bytes = crate::record::RECORDING_MAGIC.to_vec();
        bytes.extend_from_slice(&(RECORD_COLUMNS.len() as u32).to_le_bytes());
        for k in 0..RECORD_COLUMNS.len() {
            bytes.extend_from_slice(&(k as f64 * 0.5).to_le_bytes());
        }
        let rows = rows_of(&bytes).unwrap();
        let mut csv = Vec::new();
        write_csv(&mut csv, &rows).unwrap();
        let text = String::from_utf8(csv).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next().unwrap().split(',').count(), RECORD_COLUMNS.len());
        assert!(lines.next().unwrap().starts_with("0,0.5,1,1.5,"));
        assert!(matches!(rows_of(b"MOCA"), Err(McapLogError::NotARecording)));
        assert!(matches!(rows_of(&bytes[..10]), Err(McapLogError::Row(0, _))));
    }

    #[test]
    fn signals_are_typed_and_the_scene_is_written() {
        let scenario = Scenario::parse(include_str!("../../config/scenarios/follow_me.toml")).unwrap();
        let arm = Model::from_urdf_str(moca_model::config::PANDA_URDF).unwrap();
        let followme = FollowMeConfig::default();
        let ctx = SceneContext {
            scenario: &scenario,
            followme: &followme,
            arm: &arm,
            arm_mount: Se3::identity(),
            camera_mount: Se3::identity(),
            laser_mount: Se3::identity(),
            footprint: [0.6, 0.55],
            costmap: None,
            epoch_ns: 1_800_000_000_000_000_000,
            metadata: BTreeMap::from([("seed".to_string(), "1".to_string())]),
        };
        let col = |name: &str| RECORD_COLUMNS.iter().position(|c| *c == name).unwrap();
        let mut row = [0.0; RECORD_COLUMNS.len()];
        row[col("t")] = 1.5;
        row[col("mode")] = 1.0;
        row[col("tracked")] = 1.0;
        row[col("toolbox")] = 2.0;
        row[col("goal_x")] = f64::NAN;
        row[col("odom_x")] = 2.25;
        let sample = SceneSample {
            t: 1.5,
            scan: Some(crate::record::ScanSample {
                angle_min: -1.0,
                angle_increment: 0.5,
                range_max: 10.0,
                ranges: vec![1.0, f32::INFINITY, 2.5, 3.0, 4.0],
            }),
            tracked: None,
        };
        let mut buf = std::io::Cursor::new(Vec::new());
        write(&mut buf, &[row], &[sample], &ctx).unwrap();
        let bytes = buf.into_inner();
        let mut seen = BTreeMap::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            let v: Value = serde_json::from_slice(&m.data).unwrap();
            assert!(m.log_time >= ctx.epoch_ns, "{}", m.channel.topic);
            match m.channel.topic.as_str() {
                "/moca/followme/state" => {
                    assert_eq!(v["mode"], "haptic");
                    assert!(v["goal_x"].is_null(), "NaN is null");
                    assert_eq!(m.log_time, ctx.epoch_ns + 1_500_000_000);
                }
                "/moca/vision/partner" => assert_eq!(v["tracked"], true),
                "/sim/world" => assert_eq!(v["toolbox"], "on_carriage"),
                "/moca/base/odometry" => assert_eq!(v["odom_x"], 2.25),
                "/laser" => {
                    assert_eq!(v["ranges"], json!([1.0, 0, 2.5, 3.0, 4.0]));
                    assert_eq!(v["intensities"], json!([1, 0, 1, 1, 1]));
                    assert_eq!(v["end_angle"], 1.0);
                }
                _ => {}
            }
            *seen.entry(m.channel.topic.clone()).or_insert(0) += 1;
        }
        for (topic, _) in TOPICS {
            assert_eq!(seen.get(topic), Some(&1), "{topic}");
        }
        assert_eq!(schema_name("/moca/base/odometry"), "moca.base.odometry");
        assert_eq!(schema_name("/sim/world"), "moca.sim.world");
        for topic in [
            "/tf",
            "/tf_static",
            "/scene/world",
            "/scene/people",
            "/laser",
            "/robot_description",
        ] {
            assert!(seen.contains_key(topic), "{topic}");
        }
    }
}
