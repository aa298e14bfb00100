//! Every reader of outside input, fed mutations of a valid input: the scenario and robot config
//! TOML, the URDF, the mobile base file, a camera_info YAML, a KITTI calibration, OpenPose
//! JSON, an arm replay CSV, and the FCI's TCP and UDP messages. Each mutant gets an answer, a
//! value or an error, never a panic. The mutations are random (byte flips, cut and copied
//! spans, and the tokens that break readers: `nan`, `inf`, `1e400`, huge and negative numbers,
//! deep nesting, unbalanced brackets), seeded, so a failure reproduces; the coverage-guided
//! fuzzers of the same readers (`moca::readers`) are in `fuzz/`. `MOCA_FUZZ_ITERATIONS` sets
//! the mutants per reader (default 2000).

use moca::readers::READERS;
use moca_testkit::SplitMix64;
use std::panic::{catch_unwind, AssertUnwindSafe};

const TOKENS: &[&str] = &[
    "nan",
    "inf",
    "-inf",
    "1e400",
    "-1e400",
    "1e-320",
    "-1",
    "0",
    "18446744073709551616",
    "-0.0",
    "[[",
    "]]",
    "[",
    "]",
    "{",
    "}",
    "<",
    ">",
    "</",
    "/>",
    "\"",
    "'",
    "=",
    ",",
    ":",
    "\n",
    "#",
    "<a><a><a><a><a><a><a><a>",
    "[[[[[[[[[[[[",
    "\u{0}",
    "\u{feff}",
    "é",
];

fn iterations() -> usize {
    std::env::var("MOCA_FUZZ_ITERATIONS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000)
}

fn pick(rng: &mut SplitMix64, n: usize) -> usize {
    ((rng.unit() * n as f64) as usize).min(n.saturating_sub(1))
}

/// One to four random edits of `seed`.
fn mutate(rng: &mut SplitMix64, seed: &[u8]) -> Vec<u8> {
    let mut b = seed.to_vec();
    for _ in 0..1 + pick(rng, 4) {
        let at = pick(rng, b.len() + 1);
        match pick(rng, 6) {
            0 if !b.is_empty() => {
                let i = at.min(b.len() - 1);
                b[i] ^= 1 << pick(rng, 8);
            }
            1 => {
                let end = (at + pick(rng, 64)).min(b.len());
                b.drain(at..end);
            }
            2 => {
                let end = (at + pick(rng, 64)).min(b.len());
                let span = b[at..end].to_vec();
                let to = pick(rng, b.len() + 1);
                b.splice(to..to, span);
            }
            3 => {
                // A number of the input replaced by a token.
                let from = b[at..].iter().position(|c| c.is_ascii_digit()).map(|p| at + p);
                if let Some(s) = from {
                    let e = s + b[s..]
                        .iter()
                        .position(|c| !(c.is_ascii_digit() || *c == b'.' || *c == b'e'))
                        .unwrap_or(b.len() - s);
                    b.splice(s..e, TOKENS[pick(rng, 10)].bytes());
                }
            }
            _ => {
                let t = TOKENS[pick(rng, TOKENS.len())];
                b.splice(at..at, t.bytes());
            }
        }
    }
    b
}

/// Feeds `reader` mutants of `seed` and fails on the first panic, showing the mutant.
fn fuzz(name: &str, seed: &[u8], reader: fn(&[u8])) {
    let mut rng = SplitMix64(name.bytes().fold(7, |h, c| h.wrapping_mul(31).wrapping_add(c as u64)));
    for i in 0..iterations() {
        let input = mutate(&mut rng, seed);
        if catch_unwind(AssertUnwindSafe(|| reader(&input))).is_err() {
            panic!(
                "{name}: mutant {i} panicked the reader:\n{}",
                String::from_utf8_lossy(&input)
            );
        }
    }
}

#[test]
fn every_reader_answers_every_mutant() {
    for r in &READERS {
        fuzz(r.name, &(r.seed)(), r.read);
    }
}

#[test]
fn every_reader_has_its_libfuzzer_target_and_every_target_a_reader() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/fuzz_targets");
    for r in &READERS {
        let target = std::fs::read_to_string(dir.join(format!("{}.rs", r.name)))
            .unwrap_or_else(|e| panic!("no fuzz target for the reader `{}`: {e}", r.name));
        assert!(target.contains(&format!("reader(\"{}\")", r.name)), "{}", r.name);
    }
    for e in std::fs::read_dir(&dir).unwrap() {
        let name = e.unwrap().path().file_stem().unwrap().to_string_lossy().into_owned();
        assert!(
            moca::readers::reader(&name).is_some(),
            "fuzz target `{name}` reads nothing"
        );
    }
}
