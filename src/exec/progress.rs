//! A run's progress on stderr: a bar (indicatif) when stdout is a terminal, plain lines every
//! tenth of the run otherwise (a log, CI).

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;

/// The progress of a run of `total_s` simulated seconds.
pub struct Progress {
    bar: Option<ProgressBar>,
    label: &'static str,
    total_s: f64,
    next_line_s: f64,
}

impl Progress {
    /// For a run of `total_s` simulated seconds called `label` (lockstep, processes).
    pub fn new(label: &'static str, total_s: f64) -> Self {
        let bar = std::io::stdout().is_terminal().then(|| {
            let bar = ProgressBar::new((total_s * 10.0).round() as u64);
            bar.set_style(
                ProgressStyle::with_template("{prefix} [{bar:30}] {percent:>3}% {elapsed} (eta {eta}) {msg}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar())
                    .progress_chars("=> "),
            );
            bar.set_prefix(label);
            bar
        });
        Self {
            bar,
            label,
            total_s,
            next_line_s: 0.0,
        }
    }

    /// At `sim_s` simulated seconds, with what the run shows (mode, partner, loops).
    pub fn update(&mut self, sim_s: f64, message: &str) {
        match &self.bar {
            Some(bar) => {
                bar.set_position((sim_s * 10.0).round() as u64);
                bar.set_message(message.to_string());
            }
            None if sim_s >= self.next_line_s => {
                self.next_line_s = sim_s + (self.total_s / 10.0).max(1.0);
                eprintln!("{}: t {sim_s:6.1}/{:.0} s  {message}", self.label, self.total_s);
            }
            None => {}
        }
    }

    /// The run ended (the bar is cleared; the summary follows on stdout).
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}
