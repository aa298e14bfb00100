//! `moca suite`: the follow-me experiment on a suite of worlds times seeds, each a `moca sim
//! --lockstep` of its own (as many at a time as `--jobs`), and one table of every check of
//! every run, the pass rate per world and overall, and what failed how often
//! (`suite.md`, `suite.json`). Exits 2 when a run fails a check.

use anyhow::{bail, Context as _, Result};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// Arguments of `moca suite`.
#[derive(Debug, clap::Args)]
pub struct SuiteArgs {
    /// The worlds: scenario files, or directories whose `follow_me*.toml` are taken
    /// (default: config/scenarios/).
    scenarios: Vec<PathBuf>,
    /// Seeds: `1-5`, `1,3,7` or both (`1-3,9`).
    #[arg(long, default_value = "1-5")]
    seeds: String,
    /// Runs at a time (default: the CPUs online).
    #[arg(long)]
    jobs: Option<usize>,
    /// The robot's config (default: the built-in config/moca.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Simulated seconds of each run (default: each scenario's duration).
    #[arg(long)]
    duration: Option<f64>,
    /// Where the runs and the table go (default: runs/suite-<UTC date-time>/).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// `1-5`, `1,3,7`, `1-3,9`.
fn seeds(text: &str) -> Result<Vec<u64>> {
    let mut out = Vec::new();
    for part in text.split(',').map(str::trim) {
        let bad = || format!("--seeds `{part}`: give seeds as 1-5, 1,3,7 or both");
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b): (u64, u64) = (a.trim().parse().with_context(bad)?, b.trim().parse().with_context(bad)?);
                if a > b || b - a >= 10_000 {
                    bail!("{}", bad());
                }
                out.extend(a..=b);
            }
            None => out.push(part.parse().with_context(bad)?),
        }
    }
    out.dedup();
    Ok(out)
}

/// The scenario files `paths` name.
fn worlds(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let default = [PathBuf::from("config/scenarios")];
    let mut out = Vec::new();
    for p in if paths.is_empty() { &default[..] } else { paths } {
        if p.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("cannot read {}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| {
                    f.extension().is_some_and(|e| e == "toml")
                        && f.file_name()
                            .is_some_and(|n| n.to_string_lossy().starts_with("follow_me"))
                })
                .collect();
            found.sort();
            out.extend(found);
        } else if p.is_file() {
            out.push(p.clone());
        } else {
            bail!("{}: no such scenario file or directory", p.display());
        }
    }
    if out.is_empty() {
        bail!(
            "no scenario found in {}",
            paths
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok(out)
}

/// One run of the suite.
struct RunOf {
    world: String,
    seed: u64,
    dir: PathBuf,
}

fn start(moca: &Path, scenario: &Path, run: &RunOf, args: &SuiteArgs) -> Result<Child> {
    let mut cmd = Command::new(moca);
    cmd.args(["sim", "--lockstep", "--seed", &run.seed.to_string(), "--scenario"])
        .arg(scenario)
        .arg("--out")
        .arg(&run.dir);
    if let Some(c) = &args.config {
        cmd.arg("--config").arg(c);
    }
    if let Some(d) = args.duration {
        cmd.args(["--duration", &d.to_string()]);
    }
    std::fs::create_dir_all(&run.dir)?;
    let log = std::fs::File::create(run.dir.join("sim.log"))?;
    Ok(cmd
        .stdout(Stdio::from(log.try_clone()?))
        .stderr(Stdio::from(log))
        .spawn()?)
}

/// What one run's report says: its checks' verdicts by name, and whether it passed.
fn outcome(run: &RunOf, code: Option<i32>) -> Value {
    let report: Option<Value> = std::fs::read_to_string(run.dir.join("report.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let checks: Vec<Value> = report
        .as_ref()
        .and_then(|r| r["checks"].as_array().cloned())
        .unwrap_or_default();
    let failed: Vec<String> = checks
        .iter()
        .filter(|c| c["verdict"] == "FAILED")
        .map(|c| c["what"].as_str().unwrap_or("?").to_string())
        .collect();
    let mut causes = failed.clone();
    if report.is_none() {
        causes.push(format!(
            "no report (exit {}; see sim.log)",
            code.map_or("by a signal".into(), |c| c.to_string())
        ));
    } else if !matches!(code, Some(0 | 2)) {
        causes.push(format!("exit {}", code.map_or("by a signal".into(), |c| c.to_string())));
    }
    json!({
        "world": run.world,
        "seed": run.seed,
        "dir": run.dir,
        "exit_code": code,
        "checks": checks,
        "passed": causes.is_empty(),
        "causes": causes,
    })
}

fn table(outcomes: &[Value]) -> String {
    let mut names: Vec<String> = Vec::new();
    for o in outcomes {
        for c in o["checks"].as_array().into_iter().flatten() {
            let n = c["what"].as_str().unwrap_or("?").to_string();
            if !names.contains(&n) {
                names.push(n);
            }
        }
    }
    let mut s = format!("| world | seed | {} | |\n", names.join(" | "));
    s.push_str(&format!("|{}\n", " --- |".repeat(names.len() + 3)));
    for o in outcomes {
        let cell = |name: &str| {
            o["checks"]
                .as_array()
                .and_then(|cs| cs.iter().find(|c| c["what"] == name))
                .map_or("-".to_string(), |c| {
                    let v = c["value"].as_str().unwrap_or("");
                    match c["verdict"].as_str() {
                        Some("FAILED") => format!("**{v}**"),
                        Some("not judged") => format!("({v})"),
                        _ => v.to_string(),
                    }
                })
        };
        s.push_str(&format!(
            "| {} | {} | {} | {} |\n",
            o["world"].as_str().unwrap_or("?"),
            o["seed"],
            names.iter().map(|n| cell(n)).collect::<Vec<_>>().join(" | "),
            if o["passed"] == true { "ok" } else { "FAILED" }
        ));
    }
    // The pass rate of each world, and overall.
    let mut per: BTreeMap<&str, (usize, usize)> = BTreeMap::new();
    let mut causes: BTreeMap<String, usize> = BTreeMap::new();
    for o in outcomes {
        let e = per.entry(o["world"].as_str().unwrap_or("?")).or_default();
        e.1 += 1;
        if o["passed"] == true {
            e.0 += 1;
        }
        for c in o["causes"].as_array().into_iter().flatten() {
            *causes.entry(c.as_str().unwrap_or("?").to_string()).or_default() += 1;
        }
    }
    let passed = outcomes.iter().filter(|o| o["passed"] == true).count();
    s.push_str(&format!(
        "\nPassed: {passed} of {} runs ({:.0} %).\n\n| world | passed |\n| --- | --- |\n",
        outcomes.len(),
        100.0 * passed as f64 / outcomes.len().max(1) as f64
    ));
    for (w, (p, n)) in &per {
        s.push_str(&format!("| {w} | {p} of {n} |\n"));
    }
    if !causes.is_empty() {
        s.push_str("\n| failed check | runs |\n| --- | --- |\n");
        let mut by_count: Vec<(String, usize)> = causes.into_iter().collect();
        by_count.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        for (c, n) in by_count {
            s.push_str(&format!("| {c} | {n} |\n"));
        }
    }
    s
}

/// Runs `moca suite`.
pub fn run(args: SuiteArgs) -> Result<()> {
    let seeds = seeds(&args.seeds)?;
    let worlds = worlds(&args.scenarios)?;
    let jobs = args.jobs.unwrap_or_else(moca_runtime::rt::online_cpus).max(1);
    let out = args.out.clone().unwrap_or_else(|| {
        let d = super::sim::default_run_dir();
        d.with_file_name(format!(
            "suite-{}",
            d.file_name().map_or("".into(), |n| n.to_string_lossy())
        ))
    });
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let moca = std::env::current_exe().context("cannot find the moca executable")?;
    let mut queue: Vec<(PathBuf, RunOf)> = Vec::new();
    for w in &worlds {
        let world = w.file_stem().map_or("?".into(), |s| s.to_string_lossy().into_owned());
        for &seed in &seeds {
            let dir = out.join(format!("{world}-s{seed}"));
            queue.push((
                w.clone(),
                RunOf {
                    world: world.clone(),
                    seed,
                    dir,
                },
            ));
        }
    }
    queue.reverse();
    eprintln!(
        "moca suite: {} worlds x {} seeds = {} runs, {jobs} at a time, into {}",
        worlds.len(),
        seeds.len(),
        queue.len(),
        out.display()
    );
    let total = queue.len();
    let mut running: Vec<(Child, RunOf)> = Vec::new();
    let mut outcomes = Vec::new();
    while !queue.is_empty() || !running.is_empty() {
        while running.len() < jobs {
            let Some((scenario, r)) = queue.pop() else { break };
            running.push((start(&moca, &scenario, &r, &args)?, r));
        }
        let mut k = 0;
        while k < running.len() {
            if let Some(status) = running[k].0.try_wait()? {
                let (_, r) = running.swap_remove(k);
                let o = outcome(&r, status.code());
                eprintln!(
                    "  [{}/{total}] {} seed {}: {}",
                    outcomes.len() + 1,
                    r.world,
                    r.seed,
                    if o["passed"] == true {
                        "ok".to_string()
                    } else {
                        o["causes"]
                            .as_array()
                            .map(|c| c.iter().filter_map(|v| v.as_str()).collect::<Vec<_>>().join("; "))
                            .unwrap_or_default()
                    }
                );
                outcomes.push(o);
            } else {
                k += 1;
            }
        }
        if moca_runtime::signals::stop_requested() {
            for (c, _) in &mut running {
                let _ = c.kill();
            }
            bail!("stopped: {} of {total} runs done", outcomes.len());
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    outcomes.sort_by(|a, b| (a["world"].as_str(), a["seed"].as_u64()).cmp(&(b["world"].as_str(), b["seed"].as_u64())));
    let t = table(&outcomes);
    print!("{t}");
    std::fs::write(out.join("suite.md"), &t)?;
    std::fs::write(out.join("suite.json"), serde_json::to_string_pretty(&outcomes)?)?;
    let failed = outcomes.iter().filter(|o| o["passed"] != true).count();
    if failed == 0 {
        return Ok(());
    }
    Err(super::Failed {
        code: super::EXIT_CHECK_FAILED,
        message: format!(
            "{failed} of {total} runs failed a check (see {})",
            out.join("suite.md").display()
        ),
    }
    .into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_read_as_ranges_and_lists() {
        assert_eq!(seeds("1-5").unwrap(), vec![1, 2, 3, 4, 5]);
        assert_eq!(seeds("1,3,7").unwrap(), vec![1, 3, 7]);
        assert_eq!(seeds("1-3, 9").unwrap(), vec![1, 2, 3, 9]);
        for bad in ["", "a", "5-1", "1-", "1-100000"] {
            assert!(seeds(bad).is_err(), "{bad}");
        }
    }
}
