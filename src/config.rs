//! The configs of the `moca` package: `moca up`'s process list, and `config/moca.toml`
//! (the controllers' parameters, read into the tasks' own config structs).

use anyhow::{Context as _, Result};
use moca_runtime::supervisor::{self, ProcessSpec};
use moca_tasks::control::admittance::BaseControlConfig;
use moca_tasks::control::arm::ArmControlConfig;
use moca_tasks::followme::FollowMeConfig;
use moca_tasks::vision::VisionConfig;
use serde::Deserialize;
use std::path::Path;

/// `moca up`'s config file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UpConfig {
    /// Instance name: the first segment of every service name.
    #[serde(default = "default_instance")]
    pub instance: String,
    /// Milliseconds processes get to stop after SIGINT/SIGTERM before SIGKILL.
    #[serde(default = "default_grace_ms")]
    pub grace_ms: u64,
    /// The processes, started in this order.
    #[serde(default)]
    pub process: Vec<ProcessSpec>,
}

fn default_instance() -> String {
    "default".to_owned()
}

fn default_grace_ms() -> u64 {
    3000
}

impl UpConfig {
    /// Reads and validates `path`; errors name the file and the offending key.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read config {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("config {}", path.display()))
    }

    /// Parses and validates a config text.
    pub fn parse(text: &str) -> Result<Self> {
        let cfg: UpConfig = toml::from_str(text)?;
        supervisor::validate(&cfg.process)?;
        if cfg.grace_ms == 0 {
            anyhow::bail!("grace_ms = 0: processes need time to stop cleanly (e.g. 3000)");
        }
        Ok(cfg)
    }
}

/// `config/moca.toml`: every task's parameters.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MocaConfig {
    /// The arm controller.
    pub arm: ArmControlConfig,
    /// The base controller.
    pub base: BaseControlConfig,
    /// The vision task (defaults when the table is absent).
    #[serde(default)]
    pub vision: VisionConfig,
    /// The follow-me state machine (Table I defaults when the table is absent).
    #[serde(default)]
    pub followme: FollowMeConfig,
}

/// The project's `config/moca.toml`, built in.
pub const DEFAULT_MOCA_CONFIG: &str = include_str!("../config/moca.toml");

impl MocaConfig {
    /// Reads `path`; errors name the file and the key.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read config {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("config {}", path.display()))
    }

    /// Parses a config text.
    pub fn parse(text: &str) -> Result<Self> {
        let cfg: MocaConfig = toml::from_str(text)?;
        cfg.base.haptic.validate().context("base.haptic")?;
        cfg.base.whole_body.validate().context("base.whole_body")?;
        cfg.followme.validate()?;
        Ok(cfg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_key_is_named() {
        let e = UpConfig::parse("instance = \"x\"\nbogus = 1\n").unwrap_err();
        let msg = format!("{e:#}");
        assert!(msg.contains("bogus"), "{msg}");
        let e = UpConfig::parse("[[process]]\nname = \"a\"\nargs = [\"demo-rt\"]\nretsart = \"never\"\n").unwrap_err();
        assert!(format!("{e:#}").contains("retsart"), "{e:#}");
    }

    #[test]
    fn a_follow_me_threshold_out_of_range_is_named() {
        let bad = DEFAULT_MOCA_CONFIG.replace("delta_safety = 0.7", "delta_safety = 0.4");
        let e = MocaConfig::parse(&bad).unwrap_err();
        assert!(format!("{e:#}").contains("followme.delta_safety"), "{e:#}");
        let bad = DEFAULT_MOCA_CONFIG.replace("delta_goal = 1.5", "delta_goal = nan");
        let e = MocaConfig::parse(&bad).unwrap_err();
        assert!(format!("{e:#}").contains("followme.delta_goal"), "{e:#}");
        assert!(MocaConfig::parse(DEFAULT_MOCA_CONFIG).is_ok());
    }

    #[test]
    fn the_shipped_demo_config_parses() {
        let cfg = UpConfig::load(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/demo.toml"))).unwrap();
        assert_eq!(cfg.process.len(), 2);
    }

    #[test]
    fn empty_process_list_is_an_error() {
        let e = UpConfig::parse("instance = \"x\"\n").unwrap_err();
        assert!(format!("{e:#}").contains("[[process]]"), "{e:#}");
    }
}
