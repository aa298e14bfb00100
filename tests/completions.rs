//! `moca completions bash`: a script bash sources, completing the subcommands and their flags.

use std::process::Command;

const MOCA: &str = env!("CARGO_BIN_EXE_moca");

/// What bash's completion of `words` (the last one being completed) offers.
fn complete(script: &std::path::Path, words: &[&str]) -> Vec<String> {
    let cword = words.len() - 1;
    let prev = if cword > 0 { words[cword - 1] } else { "" };
    let line = format!(
        "source {}; COMP_WORDS=({}); COMP_CWORD={cword}; _moca moca {} {prev}; printf '%s\\n' \"${{COMPREPLY[@]}}\"",
        script.display(),
        words.join(" "),
        words[cword],
    );
    let out = Command::new("bash").args(["-c", &line]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(str::to_owned)
        .collect()
}

#[test]
fn bash_completes_subcommands_and_their_flags() {
    let out = Command::new(MOCA).args(["completions", "bash"]).output().unwrap();
    assert!(out.status.success());
    let script = std::env::temp_dir().join(format!("moca-completions-{}.bash", std::process::id()));
    std::fs::write(&script, &out.stdout).unwrap();
    assert_eq!(complete(&script, &["moca", "si"]), ["sim"]);
    assert_eq!(complete(&script, &["moca", "sim", "--lock"]), ["--lockstep"]);
    let checks = complete(&script, &["moca", "check-rt", "--w"]);
    assert_eq!(checks, ["--warn-ok"]);
    std::fs::remove_file(&script).unwrap();
}
