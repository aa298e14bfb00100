//! The run's recording as MCAP (`recording.mcap`): one channel per topic, JSON messages
//! with a JSON schema each, so Foxglove and the `mcap` tools open and plot it. Written after
//! the run from the recording's rows (see [`crate::record::RECORD_COLUMNS`]), off any
//! real-time path; a non-finite value is written as `null`.

use crate::record::RECORD_COLUMNS;
use std::collections::BTreeMap;
use std::io::{Seek, Write};

/// The topics and the recording's columns each carries.
pub const TOPICS: [(&str, &[&str]); 11] = [
    ("/moca/base/odometry", &["odom_x", "odom_y", "odom_yaw"]),
    ("/sim/base/pose", &["base_x", "base_y", "base_yaw"]),
    (
        "/moca/arm/state",
        &[
            "q1", "q2", "q3", "q4", "q5", "q6", "q7", "dq1", "dq2", "dq3", "dq4", "dq5", "dq6", "dq7",
        ],
    ),
    (
        "/moca/arm/command",
        &[
            "tau1",
            "tau2",
            "tau3",
            "tau4",
            "tau5",
            "tau6",
            "tau7",
            "base_torque_x",
            "base_torque_y",
            "base_torque_yaw",
        ],
    ),
    ("/moca/arm/ee_force", &["ee_force"]),
    ("/sim/arm/tcp", &["tcp_x", "tcp_y", "tcp_z"]),
    (
        "/sim/partner",
        &["partner_x", "partner_y", "partner_step", "push_x", "push_y", "push_z"],
    ),
    ("/moca/vision/partner", &["tracked", "tracked_x", "tracked_y"]),
    ("/moca/followme/state", &["mode", "goal_x", "goal_y"]),
    (
        "/moca/planner/reference",
        &["ee_des_x", "ee_des_y", "base_ref_x", "base_ref_y", "base_ref_yaw"],
    ),
    ("/sim/world", &["collisions", "toolbox", "gripper"]),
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

/// The JSON schema of a topic's message: `t` (s) and its columns, numbers or null.
fn schema(columns: &[&str]) -> String {
    let mut props = serde_json::Map::new();
    props.insert("t".into(), serde_json::json!({ "type": "number" }));
    for c in columns {
        props.insert((*c).into(), serde_json::json!({ "type": ["number", "null"] }));
    }
    serde_json::json!({ "type": "object", "properties": props }).to_string()
}

/// Writes `rows` (each a full recording row, time first) to `out` as MCAP.
pub fn write<W: Write + Seek>(out: W, rows: &[[f64; RECORD_COLUMNS.len()]]) -> Result<(), McapLogError> {
    let index = |topic: &'static str, column: &'static str| {
        RECORD_COLUMNS
            .iter()
            .position(|c| *c == column)
            .ok_or(McapLogError::NoColumn { topic, column })
    };
    let mut channels = Vec::with_capacity(TOPICS.len());
    let mut writer = mcap::Writer::new(out)?;
    for (topic, columns) in TOPICS {
        let cols = columns.iter().map(|c| index(topic, c)).collect::<Result<Vec<_>, _>>()?;
        let schema_id = writer.add_schema(topic, "jsonschema", schema(columns).as_bytes())?;
        let channel = writer.add_channel(schema_id, topic, "json", &BTreeMap::new())?;
        channels.push((channel, columns, cols));
    }
    let t = index("/", "t")?;
    for (seq, row) in rows.iter().enumerate() {
        let ns = (row[t] * 1e9).round().max(0.0) as u64;
        for (channel, names, cols) in &channels {
            let mut msg = serde_json::Map::new();
            msg.insert("t".into(), serde_json::json!(row[t]));
            for (name, &k) in names.iter().zip(cols) {
                let v = row[k];
                msg.insert(
                    (*name).into(),
                    if v.is_finite() {
                        serde_json::json!(v)
                    } else {
                        serde_json::Value::Null
                    },
                );
            }
            let data = serde_json::Value::Object(msg).to_string();
            writer.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: *channel,
                    sequence: seq as u32,
                    log_time: ns,
                    publish_time: ns,
                },
                data.as_bytes(),
            )?;
        }
    }
    writer.finish()?;
    Ok(())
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
    fn every_topic_column_is_recorded_and_the_file_reads_back() {
        let mut row = [0.0; RECORD_COLUMNS.len()];
        row[0] = 1.5;
        row[RECORD_COLUMNS.iter().position(|c| *c == "goal_x").unwrap()] = f64::NAN;
        row[RECORD_COLUMNS.iter().position(|c| *c == "odom_x").unwrap()] = 2.25;
        let mut buf = std::io::Cursor::new(Vec::new());
        write(&mut buf, &[row, row]).unwrap();
        let bytes = buf.into_inner();
        let mut seen = BTreeMap::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            assert_eq!(v["t"], 1.5);
            assert_eq!(m.log_time, 1_500_000_000);
            if m.channel.topic == "/moca/followme/state" {
                assert!(v["goal_x"].is_null(), "NaN is null");
            }
            if m.channel.topic == "/moca/base/odometry" {
                assert_eq!(v["odom_x"], 2.25);
                assert_eq!(m.channel.schema.as_ref().unwrap().encoding, "jsonschema");
            }
            *seen.entry(m.channel.topic.clone()).or_insert(0) += 1;
        }
        assert_eq!(seen.len(), TOPICS.len());
        assert!(seen.values().all(|n| *n == 2));
    }
}
