//! `moca recording csv FILE`: a run's `recording.bin` as CSV, a header row of the recording's
//! column names then a row per record: for a spreadsheet, or for the arm's replay backend
//! (`moca sim --devices arm=replay --arm-replay FILE.csv` plays its `t`, `q1`..`q7`,
//! `dq1`..`dq7`).

use anyhow::{Context as _, Result};
use std::path::PathBuf;

/// The `recording` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum RecordingCommand {
    /// Writes a run's recording.bin as CSV.
    Csv {
        /// The recording (a run directory's recording.bin).
        file: PathBuf,
        /// Where to write the CSV (default: standard output).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

/// Runs `moca recording ...`.
pub fn run(cmd: RecordingCommand) -> Result<()> {
    let RecordingCommand::Csv { file, out } = cmd;
    let bytes = std::fs::read(&file).with_context(|| format!("cannot read {}", file.display()))?;
    let rows = moca_report::mcap::rows_of(&bytes).with_context(|| format!("{}", file.display()))?;
    match out {
        Some(p) => {
            let f = std::fs::File::create(&p).with_context(|| format!("cannot create {}", p.display()))?;
            moca_report::mcap::write_csv(std::io::BufWriter::new(f), &rows)
                .with_context(|| format!("writing {}", p.display()))
        }
        None => moca_report::mcap::write_csv(std::io::stdout().lock(), &rows).context("writing the CSV"),
    }
}
