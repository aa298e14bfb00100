//! The arm's replay backend: plays a recorded joint-state stream as the arm's states, one every
//! 1 ms, and takes the torques the controller answers with (counted, the last one kept). A
//! bring-up tool: the whole graph runs against a recording, with no arm and no world's arm.
//!
//! The stream is a CSV file with a header row naming its columns: `t` (s, increasing), `q1` ..
//! `q7` (rad), `dq1` .. `dq7` (rad/s), and optionally `tau_ext1` .. `tau_ext7` (Nm, the external
//! torque estimate; zero when absent). Other columns are ignored. Between rows the state is interpolated linearly; after the last row the
//! replay has ended.

use crate::devices::{Arm, HalError};
use crate::file::{format_error, read, FileError};
use moca_msgs::{ArmState, ARM_DOF};
use moca_runtime::clock::Clock;
use std::path::Path;

/// One row of the stream.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Row {
    t: f64,
    q: [f64; ARM_DOF],
    dq: [f64; ARM_DOF],
    tau_ext: [f64; ARM_DOF],
}

/// How the replay keeps time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArmReplayPacing {
    /// A state every 1 ms of the clock: a read sleeps to the next one, as a real arm's state
    /// arrives (the processes).
    RealTime,
    /// A state per read (the lockstep, whose executor calls the arm once per 1 ms tick).
    PerRead,
}

/// The replay.
pub struct ArmReplay {
    rows: Vec<Row>,
    clock: Box<dyn Clock>,
    pacing: ArmReplayPacing,
    /// The next state's index at 1 kHz from the stream's start.
    next: u64,
    /// Where the last read was in `rows`.
    cursor: usize,
    start_ns: Option<u64>,
    seq: u64,
    torques: u64,
    last_torque: [f64; ARM_DOF],
}

/// The replay's period (ns): the FCI's 1 kHz.
const PERIOD_NS: u64 = 1_000_000;
/// The same in seconds.
const PERIOD: f64 = PERIOD_NS as f64 * 1e-9;

/// Parses the stream; every error names the file, the row and the column.
fn parse(text: &str, path: &Path) -> Result<Vec<Row>, FileError> {
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines
        .next()
        .ok_or_else(|| format_error(path, "empty file: no header row"))?;
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let column = |name: &str| names.iter().position(|n| *n == name);
    let required = |name: String| {
        column(&name).ok_or_else(|| {
            format_error(
                path,
                format!("no `{name}` column (the header has {})", names.join(", ")),
            )
        })
    };
    let t = required("t".into())?;
    let q: Vec<usize> = (1..=ARM_DOF)
        .map(|i| required(format!("q{i}")))
        .collect::<Result<_, _>>()?;
    let dq: Vec<usize> = (1..=ARM_DOF)
        .map(|i| required(format!("dq{i}")))
        .collect::<Result<_, _>>()?;
    let tau: Option<Vec<usize>> = (1..=ARM_DOF).map(|i| column(&format!("tau_ext{i}"))).collect();
    let mut rows: Vec<Row> = Vec::new();
    for (n, line) in lines {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let value = |k: usize| -> Result<f64, FileError> {
            let field = fields.get(k).ok_or_else(|| {
                format_error(
                    path,
                    format!("row {}: {} fields, the header has {}", n + 1, fields.len(), names.len()),
                )
            })?;
            field.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| {
                format_error(
                    path,
                    format!("row {}, column `{}`: `{field}` is not a finite number", n + 1, names[k]),
                )
            })
        };
        let mut row = Row {
            t: value(t)?,
            q: [0.0; ARM_DOF],
            dq: [0.0; ARM_DOF],
            tau_ext: [0.0; ARM_DOF],
        };
        for i in 0..ARM_DOF {
            row.q[i] = value(q[i])?;
            row.dq[i] = value(dq[i])?;
            if let Some(tau) = &tau {
                row.tau_ext[i] = value(tau[i])?;
            }
        }
        if rows.last().is_some_and(|last| row.t <= last.t) {
            return Err(format_error(
                path,
                format!("row {}: `t` {} does not increase", n + 1, row.t),
            ));
        }
        rows.push(row);
    }
    if rows.is_empty() {
        return Err(format_error(path, "no rows after the header"));
    }
    Ok(rows)
}

impl ArmReplay {
    /// The replay of the stream in `path`, on `clock`.
    pub fn open(path: &Path, clock: Box<dyn Clock>, pacing: ArmReplayPacing) -> Result<Self, FileError> {
        Ok(Self::from_rows(parse(&read(path)?, path)?, clock, pacing))
    }

    /// The replay of a stream's text (`path` names it in errors).
    pub fn parse(text: &str, path: &Path, clock: Box<dyn Clock>, pacing: ArmReplayPacing) -> Result<Self, FileError> {
        Ok(Self::from_rows(parse(text, path)?, clock, pacing))
    }

    fn from_rows(rows: Vec<Row>, clock: Box<dyn Clock>, pacing: ArmReplayPacing) -> Self {
        Self {
            rows,
            clock,
            pacing,
            next: 0,
            cursor: 0,
            start_ns: None,
            seq: 0,
            torques: 0,
            last_torque: [0.0; ARM_DOF],
        }
    }

    /// How long the stream lasts (s).
    pub fn duration(&self) -> f64 {
        self.rows[self.rows.len() - 1].t - self.rows[0].t
    }

    /// States played so far.
    pub fn states_played(&self) -> u64 {
        self.seq
    }

    /// Torque commands taken so far, and the last one.
    pub fn torques(&self) -> (u64, [f64; ARM_DOF]) {
        (self.torques, self.last_torque)
    }

    /// The stream's state at `t` (s from its start): interpolated between the rows around it;
    /// `None` past the end.
    fn at(&mut self, t: f64) -> Option<Row> {
        let t = self.rows[0].t + t;
        while self.cursor + 1 < self.rows.len() && self.rows[self.cursor + 1].t <= t {
            self.cursor += 1;
        }
        let a = self.rows[self.cursor];
        let Some(b) = self.rows.get(self.cursor + 1) else {
            return (t <= a.t).then_some(a);
        };
        let s = (t - a.t) / (b.t - a.t);
        let lerp = |x: &[f64; ARM_DOF], y: &[f64; ARM_DOF]| std::array::from_fn(|i| x[i] + s * (y[i] - x[i]));
        Some(Row {
            t,
            q: lerp(&a.q, &b.q),
            dq: lerp(&a.dq, &b.dq),
            tau_ext: lerp(&a.tau_ext, &b.tau_ext),
        })
    }
}

impl Arm for ArmReplay {
    fn read_state(&mut self) -> Result<ArmState, HalError> {
        let k = self.next;
        self.next += 1;
        if self.pacing == ArmReplayPacing::RealTime {
            let start = *self.start_ns.get_or_insert_with(|| self.clock.now_ns());
            self.clock.sleep_until_ns(start + k * PERIOD_NS);
        }
        let Some(row) = self.at(k as f64 * PERIOD) else {
            return Err(HalError::Ended {
                device: "arm replay",
                reason: format!("the recording ended after {:.3} s", self.duration()),
            });
        };
        self.seq += 1;
        let mut s = ArmState {
            q: row.q,
            dq: row.dq,
            tau_ext_hat_filtered: row.tau_ext,
            control_command_success_rate: 1.0,
            robot_time_ns: k * PERIOD_NS,
            ..ArmState::default()
        };
        s.header.stamp(self.seq, self.clock.now_ns(), 0);
        Ok(s)
    }

    fn write_torque(&mut self, tau: &[f64; ARM_DOF]) -> Result<(), HalError> {
        if !tau.iter().all(|t| t.is_finite()) {
            return Err(HalError::Fault {
                device: "arm replay",
                reason: "non-finite torque command".into(),
            });
        }
        self.torques += 1;
        self.last_torque = *tau;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use moca_runtime::clock::VirtualClock;

    fn header() -> String {
        let mut h = vec!["t".to_string(), "extra".into()];
        h.extend((1..=7).map(|i| format!("q{i}")));
        h.extend((1..=7).map(|i| format!("dq{i}")));
        h.join(",")
    }

    fn row(t: f64, q: f64) -> String {
        let mut r = vec![t.to_string(), "9".into()];
        r.extend((0..7).map(|_| q.to_string()));
        r.extend((0..7).map(|_| (q * 2.0).to_string()));
        r.join(",")
    }

    #[test]
    fn the_stream_plays_at_1_khz_interpolated_then_ends() {
        let text = [header(), row(10.0, 0.0), row(10.01, 1.0), row(10.02, 3.0)].join("\n");
        let clock = VirtualClock::new(0);
        let mut arm = ArmReplay::parse(
            &text,
            Path::new("s.csv"),
            Box::new(clock.clone()),
            ArmReplayPacing::PerRead,
        )
        .unwrap();
        assert!((arm.duration() - 0.02).abs() < 1e-12);
        let mut q = Vec::new();
        while let Ok(s) = arm.read_state() {
            q.push(s.q[3]);
            assert_eq!(s.dq[3], 2.0 * s.q[3]);
            arm.write_torque(&[0.5; 7]).unwrap();
        }
        assert_eq!(q.len(), 21, "21 states over 20 ms");
        assert!((q[5] - 0.5).abs() < 1e-9 && (q[15] - 2.0).abs() < 1e-9 && q[20] == 3.0);
        assert!(matches!(arm.read_state(), Err(HalError::Ended { .. })));
        assert_eq!(arm.torques(), (21, [0.5; 7]));
        assert_eq!(arm.states_played(), 21);
        assert!(arm.write_torque(&[f64::NAN; 7]).is_err());
    }

    #[test]
    fn real_time_pacing_sleeps_to_each_millisecond() {
        let text = [header(), row(0.0, 0.0), row(1.0, 1.0)].join("\n");
        let clock = VirtualClock::new(5_000_000);
        let mut arm = ArmReplay::parse(
            &text,
            Path::new("s.csv"),
            Box::new(clock.clone()),
            ArmReplayPacing::RealTime,
        )
        .unwrap();
        let a = arm.read_state().unwrap();
        let b = arm.read_state().unwrap();
        assert_eq!((a.header.stamp_ns, b.header.stamp_ns), (5_000_000, 6_000_000));
    }

    #[test]
    fn a_bad_stream_is_named_by_row_and_column() {
        let err = |text: &str| {
            ArmReplay::parse(
                text,
                Path::new("s.csv"),
                Box::new(VirtualClock::new(0)),
                ArmReplayPacing::PerRead,
            )
            .err()
            .unwrap()
            .to_string()
        };
        assert!(err("").contains("header"));
        assert!(err("t,q1\n0,1").contains("`q2`"));
        let bad = [header(), row(0.0, 0.0).replacen("0", "x", 1)].join("\n");
        assert!(err(&bad).contains("row 2, column `t`"), "{}", err(&bad));
        let back = [header(), row(1.0, 0.0), row(0.5, 0.0)].join("\n");
        assert!(err(&back).contains("does not increase"));
        assert!(err(&header()).contains("no rows"));
        let nan = [header(), row(0.0, f64::NAN)].join("\n");
        assert!(err(&nan).contains("not a finite number"));
    }
}
