//! `moca check FILE...`: the shipped files read as the commands that use them read them, and
//! a broken one of each kind refused with exit 2, its fault named once.

use std::path::{Path, PathBuf};
use std::process::Command;

const MOCA: &str = env!("CARGO_BIN_EXE_moca");

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

fn check(files: &[PathBuf]) -> (Option<i32>, String) {
    let out = Command::new(MOCA).arg("check").args(files).output().unwrap();
    (
        out.status.code(),
        format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ),
    )
}

#[test]
fn every_shipped_file_is_read_as_what_it_is() {
    let files: Vec<PathBuf> = [
        ("config/moca.toml", "robot config"),
        ("config/demo.toml", "moca up config"),
        ("config/scenarios/follow_me.toml", "scenario"),
        ("config/scenarios/tracking_lost.toml", "scenario"),
        ("config/robots/mobile_base.toml", "mobile base"),
        ("config/robots/panda.urdf", "URDF"),
        ("config/cameras/rc_visard_160_left.yaml", "camera_info"),
    ]
    .iter()
    .map(|(p, _)| repo(p))
    .collect();
    let (code, out) = check(&files);
    assert_eq!(code, Some(0), "{out}");
    for (p, kind) in [
        ("moca.toml", "robot config"),
        ("demo.toml", "moca up config"),
        ("follow_me.toml", "scenario"),
        ("mobile_base.toml", "mobile base"),
        ("panda.urdf", "URDF"),
        ("rc_visard_160_left.yaml", "camera_info"),
    ] {
        let line = out
            .lines()
            .find(|l| l.contains(p))
            .unwrap_or_else(|| panic!("{p}: {out}"));
        assert!(line.starts_with("ok ") && line.contains(&format!("({kind})")), "{line}");
    }
}

#[test]
fn a_broken_file_of_each_kind_is_refused_naming_what_is_wrong_once() {
    let dir = std::env::temp_dir().join(format!("moca-check-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = include_str!("../config/scenarios/follow_me.toml");
    let left = include_str!("../config/cameras/rc_visard_160_left.yaml");
    let p = "data: [1085.0, 0.0, 640.0, 0.0, 0.0, 1085.0, 480.0, 0.0, 0.0, 0.0, 1.0, 0.0]";
    let kitti = |b: f64| {
        format!(
            "P_rect_00: 1000 0 640 0 0 1000 480 0 0 0 1 0\nP_rect_01: 1000 0 640 {} 0 1000 480 0 0 0 1 0\n",
            -1000.0 * b
        )
    };
    let cases: [(&str, String, &str); 6] = [
        (
            "scenario.toml",
            scenario.replace("mass = 1.8", "mass = 12.0"),
            "`toolbox.mass` = 12: must be in (0, 10]",
        ),
        (
            "config.toml",
            "[followme]\ndelta_human = 0.5\nbogus = 1\n".into(),
            "unknown field `bogus`",
        ),
        (
            "up.toml",
            "[[process]]\nname = \"a\"\nargs = [\"demo-rt\"]\nrestrat = \"never\"\n".into(),
            "unknown field `restrat`",
        ),
        (
            "left.yaml",
            left.replace(p, &p.replace("[1085.0", "[-1085.0")),
            "fx = -1085",
        ),
        ("swapped.txt", kitti(-0.16), "left and right swapped"),
        ("calib.txt", kitti(0.16), ""),
    ];
    let mut files = Vec::new();
    for (name, text, _) in &cases {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        files.push(path);
    }
    let (code, out) = check(&files);
    assert_eq!(code, Some(2), "{out}");
    for ((name, _, why), path) in cases.iter().zip(&files) {
        let shown = path.display().to_string();
        let line = out
            .lines()
            .find(|l| l.contains(&shown))
            .unwrap_or_else(|| panic!("{name}: {out}"));
        if why.is_empty() {
            assert!(line.starts_with("ok ") && line.contains("baseline 0.1600 m"), "{line}");
            continue;
        }
        assert!(line.starts_with("FAILED"), "{name}: {line}");
        assert_eq!(
            out.matches(why).count(),
            1,
            "{name}: `{why}` not said exactly once:\n{out}"
        );
    }
    assert!(out.contains("5 of 6 file(s) refused"), "{out}");
    let (code, out) = check(&[dir.join("nowhere.toml")]);
    assert!(code == Some(2) && out.contains("cannot read"), "{out}");
    std::fs::remove_dir_all(&dir).unwrap();
}
