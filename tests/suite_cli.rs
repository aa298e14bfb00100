//! `moca suite` on two small worlds: the paper's scenario cut short (its end not judged) and
//! the same over after 2 s (its phases not reached: failed), two seeds each; one table, the
//! pass rate and the failure's cause, exit 2.

use serde_json::Value;
use std::process::Command;

const MOCA: &str = env!("CARGO_BIN_EXE_moca");

#[test]
fn a_suite_tables_every_check_of_every_run_and_fails_when_one_does() {
    let root = std::env::temp_dir().join(format!("moca-suite-{}", std::process::id()));
    let worlds = root.join("worlds");
    std::fs::create_dir_all(&worlds).unwrap();
    let paper = include_str!("../config/scenarios/follow_me.toml");
    std::fs::write(
        worlds.join("follow_me_cut.toml"),
        paper.replace("name = \"follow_me\"", "name = \"cut\""),
    )
    .unwrap();
    std::fs::write(
        worlds.join("follow_me_over.toml"),
        paper
            .replace("duration = 180.0", "duration = 2.0")
            .replace("name = \"follow_me\"", "name = \"over\""),
    )
    .unwrap();
    // Not taken from a directory: its name does not start with follow_me.
    std::fs::write(worlds.join("other.toml"), paper).unwrap();
    let out = root.join("out");
    let run = Command::new(MOCA)
        .arg("suite")
        .arg(&worlds)
        .args(["--seeds", "1-2", "--duration", "2", "--jobs", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr),
    );
    assert_eq!(run.status.code(), Some(2), "{stdout}{stderr}");
    assert!(stdout.contains("Passed: 2 of 4 runs (50 %)"), "{stdout}");
    assert!(
        stdout.contains("| follow_me_cut | 2 of 2 |") && stdout.contains("| follow_me_over | 0 of 2 |"),
        "{stdout}"
    );
    assert!(stdout.contains("| the three phases, in order | 2 |"), "{stdout}");
    let outcomes: Vec<Value> = serde_json::from_str(&std::fs::read_to_string(out.join("suite.json")).unwrap()).unwrap();
    assert_eq!(outcomes.len(), 4);
    for o in &outcomes {
        assert_eq!(o["checks"].as_array().unwrap().len(), 6, "{o}");
        let over = o["world"] == "follow_me_over";
        assert_eq!(o["passed"], !over, "{o}");
        assert_eq!(o["exit_code"], if over { 2 } else { 0 }, "{o}");
    }
    assert!(std::fs::read_to_string(out.join("suite.md"))
        .unwrap()
        .starts_with("| world | seed |"));
    let _ = std::fs::remove_dir_all(&root);
}
