//! `moca model`: the robot model's terms at one state, as JSON for other tools to check
//! against, or as text for a person.

use anyhow::{bail, Context as _, Result};
use moca_model::algorithms::{frame_jacobian, frame_placement, rnea, ReferenceFrame};
use moca_model::config::{MobileBaseConfig, DEFAULT_MOBILE_BASE, PANDA_URDF};
use moca_model::terms::compute_all_terms;
use moca_model::{Data, Model};
use nalgebra::DMatrix;
use serde_json::json;
use std::path::PathBuf;

/// Arguments of `moca model`.
#[derive(Debug, clap::Args)]
pub struct ModelArgs {
    /// URDF of the arm (default: the project's Panda with hand, config/robots/panda.urdf).
    #[arg(long)]
    urdf: Option<PathBuf>,
    /// The whole body: the arm on the mobile base, velocities [x, y, yaw, arm...].
    #[arg(long)]
    whole_body: bool,
    /// The mobile base's description for --whole-body (default: config/robots/mobile_base.toml).
    #[arg(long, requires = "whole_body")]
    base: Option<PathBuf>,
    /// Joint positions, comma-separated (rad, m), one per joint.
    #[arg(long, allow_hyphen_values = true)]
    q: String,
    /// Joint velocities (default: zeros).
    #[arg(long, allow_hyphen_values = true)]
    dq: Option<String>,
    /// Joint accelerations; given, the output has `rnea`.
    #[arg(long, allow_hyphen_values = true)]
    ddq: Option<String>,
    /// The frame of FK and the Jacobian (a URDF link name).
    #[arg(long, default_value = "panda_hand_tcp")]
    frame: String,
    /// Express the Jacobian in the frame's own axes instead of the world's.
    #[arg(long)]
    local: bool,
    /// Print JSON (row-major arrays) instead of text.
    #[arg(long)]
    json: bool,
}

fn parse_vector(flag: &str, text: &str, n: usize, names: &[&str]) -> Result<Vec<f64>> {
    let values = text
        .split(',')
        .map(|s| {
            let s = s.trim();
            s.parse::<f64>()
                .with_context(|| format!("--{flag}: `{s}` is not a number"))
        })
        .collect::<Result<Vec<f64>>>()?;
    if values.len() != n {
        bail!(
            "--{flag}: {} values given, the model has {n} joints ({})",
            values.len(),
            names.join(", ")
        );
    }
    if let Some(k) = values.iter().position(|v| !v.is_finite()) {
        bail!("--{flag}: value {} (joint {}) is not finite", values[k], names[k]);
    }
    Ok(values)
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows()).map(|r| m.row(r).iter().copied().collect()).collect()
}

fn load(args: &ModelArgs) -> Result<Model> {
    let arm = match &args.urdf {
        Some(path) => Model::from_urdf_file(path)?,
        None => Model::from_urdf_str(PANDA_URDF)?,
    };
    if !args.whole_body {
        return Ok(arm);
    }
    let text = match &args.base {
        Some(path) => std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?,
        None => DEFAULT_MOBILE_BASE.to_owned(),
    };
    let what = args
        .base
        .as_ref()
        .map_or("config/robots/mobile_base.toml".into(), |p| p.display().to_string());
    let base = MobileBaseConfig::parse(&text).with_context(|| what.clone())?;
    Ok(arm.on_mobile_base(&base.mobile_base())?)
}

/// Runs `moca model`.
pub fn run(args: ModelArgs) -> Result<()> {
    let model = load(&args)?;
    let nv = model.nv();
    let names: Vec<&str> = model.joints[1..].iter().map(|j| j.name.as_str()).collect();
    let q = parse_vector("q", &args.q, nv, &names)?;
    let dq = match &args.dq {
        Some(t) => parse_vector("dq", t, nv, &names)?,
        None => vec![0.0; nv],
    };
    let ddq = args
        .ddq
        .as_deref()
        .map(|t| parse_vector("ddq", t, nv, &names))
        .transpose()?;
    let frame = model.frame_id(&args.frame)?;

    let mut data = Data::new(&model);
    compute_all_terms(&model, &mut data, &q, &dq);
    let pose = frame_placement(&model, &data, frame);
    let rf = if args.local {
        ReferenceFrame::Local
    } else {
        ReferenceFrame::WorldAligned
    };
    frame_jacobian(&model, &mut data, frame, rf);
    let rnea_tau = ddq.map(|ddq| {
        rnea(&model, &mut data, &q, &dq, &ddq);
        data.tau.as_slice().to_vec()
    });
    let rotation: Vec<Vec<f64>> = (0..3)
        .map(|r| (0..3).map(|c| pose.rotation[(r, c)]).collect())
        .collect();

    if args.json {
        let mut out = json!({
            "model": model.name,
            "joints": names,
            "frame": args.frame,
            "jacobian_frame": if args.local { "local" } else { "world_aligned" },
            "q": q,
            "dq": dq,
            "position": pose.translation.as_slice(),
            "rotation": rotation,
            "jacobian": rows(&data.jacobian),
            "mass_matrix": rows(&data.mass_matrix),
            "gravity": data.gravity_torque.as_slice(),
            "coriolis": data.coriolis_torque.as_slice(),
        });
        if let Some(tau) = rnea_tau {
            out["rnea"] = json!(tau);
        }
        println!("{out}");
        return Ok(());
    }
    let list = |v: &[f64]| v.iter().map(|x| format!("{x:10.6}")).collect::<Vec<_>>().join(" ");
    let matrix = |m: &DMatrix<f64>| {
        (0..m.nrows())
            .map(|r| format!("  {}", list(&m.row(r).iter().copied().collect::<Vec<_>>())))
            .collect::<Vec<_>>()
            .join("\n")
    };
    println!("model {} ({nv} joints: {})", model.name, names.join(", "));
    println!("frame {}", args.frame);
    println!("position\n  {}", list(pose.translation.as_slice()));
    println!(
        "rotation\n{}",
        rotation
            .iter()
            .map(|r| format!("  {}", list(r)))
            .collect::<Vec<_>>()
            .join("\n")
    );
    let rf_name = if args.local { "local" } else { "world-aligned" };
    println!("jacobian ({rf_name}, linear rows first)\n{}", matrix(&data.jacobian));
    println!("mass matrix\n{}", matrix(&data.mass_matrix));
    println!("gravity\n  {}", list(data.gravity_torque.as_slice()));
    println!("coriolis C(q, dq) dq\n  {}", list(data.coriolis_torque.as_slice()));
    if let Some(tau) = rnea_tau {
        println!("rnea\n  {}", list(&tau));
    }
    Ok(())
}
