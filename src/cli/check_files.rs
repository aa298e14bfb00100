//! `moca check FILE...`: each file read as what it is (a scenario, a robot config, a `moca up`
//! config, the base's description, a URDF, a camera's `camera_info`, a KITTI stereo
//! calibration) and checked as the command that uses it would, without running anything.

use anyhow::{anyhow, Context as _, Result};
use moca::config::{MocaConfig, UpConfig};
use moca_model::config::MobileBaseConfig;
use moca_model::Model;
use std::path::{Path, PathBuf};

/// Arguments of `moca check`.
#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// The files (the kind from the extension, and for TOML from its top-level keys).
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Read every file as this kind instead.
    #[arg(long = "as", value_enum)]
    kind: Option<Kind>,
}

/// What a file is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Kind {
    /// A world for `moca sim` (config/scenarios/).
    Scenario,
    /// The robot's config (config/moca.toml), with the camera files it names.
    Config,
    /// A `moca up` config (config/demo.toml).
    Up,
    /// The mobile base's description (config/robots/mobile_base.toml).
    MobileBase,
    /// A robot model (config/robots/panda.urdf).
    Urdf,
    /// One camera's ROS camera_info YAML.
    CameraInfo,
    /// A KITTI calib_cam_to_cam.txt (P_rect_00, P_rect_01), its baseline included.
    Kitti,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Scenario => "scenario",
            Kind::Config => "robot config",
            Kind::Up => "moca up config",
            Kind::MobileBase => "mobile base",
            Kind::Urdf => "URDF",
            Kind::CameraInfo => "camera_info",
            Kind::Kitti => "KITTI calibration",
        }
    }

    /// The kind of `path` whose text is `text`.
    fn of(path: &Path, text: &str) -> Result<Kind> {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        match ext {
            "urdf" => return Ok(Kind::Urdf),
            "yaml" | "yml" => return Ok(Kind::CameraInfo),
            "txt" => return Ok(Kind::Kitti),
            "toml" => {}
            _ => return Err(anyhow!("cannot tell what it is from `.{ext}`: give --as")),
        }
        // A TOML that does not parse is checked as a robot config, whose error names the line.
        let Ok(table) = text.parse::<toml::Table>() else {
            return Ok(Kind::Config);
        };
        let has = |k: &str| table.contains_key(k);
        Ok(if has("process") {
            Kind::Up
        } else if has("partner") || has("obstacle") || has("duration") {
            Kind::Scenario
        } else if has("mount") && has("velocity_limits") {
            Kind::MobileBase
        } else {
            Kind::Config
        })
    }
}

/// Reads `path` as `kind`; a description of what it holds.
fn check(path: &Path, text: &str, kind: Kind) -> Result<String> {
    Ok(match kind {
        Kind::Scenario => {
            let s = moca_hal::sim::world::Scenario::parse(text)?;
            format!(
                "`{}`, {} s, {} obstacle(s), {} walker(s), {} partner step(s)",
                s.name,
                s.duration,
                s.obstacle.len(),
                s.walker.len(),
                s.partner.step.len()
            )
        }
        Kind::Config => {
            let c = MocaConfig::load(path)?;
            format!(
                "devices arm={}, base={}; its camera files read",
                c.devices.arm.name(),
                c.devices.base.name()
            )
        }
        Kind::Up => format!("{} process(es)", UpConfig::parse(text)?.process.len()),
        Kind::MobileBase => {
            MobileBaseConfig::parse(text)?;
            "read".to_string()
        }
        Kind::Urdf => {
            let m = Model::from_urdf_str(text)?;
            format!("{} moving joint(s)", m.nv())
        }
        Kind::CameraInfo => {
            let (p, size) = moca_hal::calibration::camera_info(text, path)?;
            format!("{} x {} px, fx {} px", size[0], size[1], p[0][0])
        }
        Kind::Kitti => {
            let [p_left, p_right] = moca_hal::calibration::parse_kitti(text, path, "P_rect_00", "P_rect_01")?;
            let cal = moca_hal::devices::StereoCalibration {
                p_left,
                p_right,
                size: [0, 0],
            };
            if let Some(why) = moca_hal::calibration::implausible_baseline(&cal) {
                return Err(anyhow!(why));
            }
            format!(
                "baseline {:.4} m",
                moca_hal::calibration::stereo_baseline(&cal).unwrap_or(f64::NAN)
            )
        }
    })
}

/// Runs `moca check`: one line per file; exits 2 when one is refused.
pub fn run(args: CheckArgs) -> Result<()> {
    let mut refused = Vec::new();
    for path in &args.files {
        let outcome = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))
            .and_then(|text| {
                let kind = match args.kind {
                    Some(k) => k,
                    None => Kind::of(path, &text)?,
                };
                check(path, &text, kind).map(|what| (kind, what))
            });
        match outcome {
            Ok((kind, what)) => println!("ok      {} ({}): {what}", path.display(), kind.name()),
            Err(e) => {
                // Most errors name the file themselves.
                let (shown, why) = (path.display().to_string(), format!("{e:#}"));
                if why.contains(&shown) {
                    println!("FAILED  {why}");
                } else {
                    println!("FAILED  {shown}: {why}");
                }
                refused.push(path.display().to_string());
            }
        }
    }
    if refused.is_empty() {
        return Ok(());
    }
    Err(super::Failed {
        code: super::EXIT_CHECK_FAILED,
        message: format!(
            "{} of {} file(s) refused: {}",
            refused.len(),
            args.files.len(),
            refused.join(", ")
        ),
    }
    .into())
}
