//! Every number of the shipped scenario and robot config is checked when read: each float,
//! made `nan`, `inf` or `-inf` in turn, is refused with an error naming its key; the ranges'
//! bounds hold on both sides; a random valid file is read and a random invalid one refused.

use moca::config::MocaConfig;
use moca_hal::sim::world::Scenario;
use moca_testkit::SplitMix64;

const SCENARIO: &str = include_str!("../config/scenarios/follow_me.toml");
const CONFIG: &str = include_str!("../config/moca.toml");

/// Every float leaf of `t`, by its dotted key as the checks name it.
fn float_keys(t: &toml::Table) -> Vec<String> {
    fn walk(v: &toml::Value, key: String, out: &mut Vec<String>) {
        match v {
            toml::Value::Float(_) => out.push(key),
            toml::Value::Array(a) => {
                for (i, x) in a.iter().enumerate() {
                    walk(x, format!("{key}[{i}]"), out);
                }
            }
            toml::Value::Table(t) => {
                for (k, x) in t {
                    walk(
                        x,
                        if key.is_empty() {
                            k.clone()
                        } else {
                            format!("{key}.{k}")
                        },
                        out,
                    );
                }
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk(&toml::Value::Table(t.clone()), String::new(), &mut out);
    out
}

/// `t` with the leaf at `key` (a float) set to `v`.
fn with(t: &toml::Table, key: &str, v: f64) -> String {
    let mut t = toml::Value::Table(t.clone());
    let mut at = &mut t;
    for part in key.split('.') {
        let (name, indices) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        at = at.get_mut(name).unwrap();
        for i in indices
            .trim_matches(|c| c == '[' || c == ']')
            .split("][")
            .filter(|s| !s.is_empty())
        {
            at = at.get_mut(i.parse::<usize>().unwrap()).unwrap();
        }
    }
    *at = toml::Value::Float(v);
    toml::to_string(&t).unwrap()
}

/// Refused with an error that names the key and the value, and, for a value out of range,
/// the range.
fn refused_naming(result: Result<(), String>, key: &str, what: &str) {
    let e = result.expect_err(&format!("{key} = {what} was accepted"));
    let named = format!("`{key}` = ");
    let shown = e
        .find(&named)
        .and_then(|at| e[at + named.len()..].split(':').next())
        .and_then(|v| v.parse::<f64>().ok());
    let value = what.parse::<f64>().unwrap();
    assert!(
        shown.is_some_and(|v| v == value || (v.is_nan() && value.is_nan())),
        "{key} = {what}: the error does not name the key and the value: {e}"
    );
    assert!(
        !value.is_finite() || e.contains("must be in [") || e.contains("must be in ("),
        "{key} = {what}: the error does not give the range: {e}"
    );
}

fn scenario(text: &str) -> Result<(), String> {
    Scenario::parse(text).map(|_| ()).map_err(|e| e.to_string())
}

fn config(text: &str) -> Result<(), String> {
    MocaConfig::parse(text).map(|_| ()).map_err(|e| format!("{e:#}"))
}

#[test]
fn every_float_that_is_not_finite_is_refused_by_its_key() {
    for (text, read) in [(SCENARIO, scenario as fn(&str) -> _), (CONFIG, config)] {
        let t: toml::Table = toml::from_str(text).unwrap();
        let keys = float_keys(&t);
        assert!(keys.len() > 40, "{keys:?}");
        read(&toml::to_string(&t).unwrap()).expect("the file as shipped is read");
        for key in &keys {
            for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                refused_naming(read(&with(&t, key, v)), key, &v.to_string());
            }
        }
    }
}

/// Keys with their ranges, from the files' documentation (`config/README.md`): the last valid
/// value on each side, and a value just past it.
const SCENARIO_BOUNDS: &[(&str, f64, f64)] = &[
    ("duration", 1e-3, 86_400.0),
    ("base.initial_pose[0]", -1000.0, 1000.0),
    ("base.odometry_scale_error", -0.5, 0.5),
    ("base.odometry_yaw_drift", -1.0, 1.0),
    ("base.odometry_noise", 0.0, 1.0),
    ("partner.step[1].speed", 0.01, 3.0),
];

/// Keys whose range is open below: the bound itself, and past the top, are refused.
const SCENARIO_OPEN_BOUNDS: &[(&str, f64, f64)] = &[
    ("partner.step[3].tolerance", 0.0, 1.0),
    ("partner.step[3].max_force", 0.0, 50.0),
    ("partner.step[8].within", 0.0, 100.0),
    ("partner.height", 1.0, 2.5),
    ("toolbox.mass", 0.0, 10.0),
    ("obstacle[0].size[1]", 0.0, 1000.0),
];

#[test]
fn open_ranges_refuse_their_bound_naming_the_key_the_value_and_the_range() {
    let t: toml::Table = toml::from_str(SCENARIO).unwrap();
    for &(key, lo, hi) in SCENARIO_OPEN_BOUNDS {
        for ok in [lo + (hi - lo) * 1e-6, hi] {
            assert!(scenario(&with(&t, key, ok)).is_ok(), "{key} = {ok} was refused");
        }
        for bad in [lo, lo - 1.0, hi + hi * 1e-3] {
            refused_naming(scenario(&with(&t, key, bad)), key, &bad.to_string());
        }
    }
}

const CONFIG_BOUNDS: &[(&str, f64, f64)] = &[
    ("base.haptic_margin", 0.0, 1.0),
    ("base.monitor.horizon", 0.01, 10.0),
    ("vision.tracking.max_speed", 0.01, 10.0),
    ("base.monitor.margin", 0.0, 1.0),
    ("base.haptic.mass[0]", 0.1, 1e4),
];

#[test]
fn ranges_hold_on_both_sides_and_name_their_key() {
    for (text, read, bounds) in [
        (SCENARIO, scenario as fn(&str) -> _, SCENARIO_BOUNDS),
        (CONFIG, config, CONFIG_BOUNDS),
    ] {
        let t: toml::Table = toml::from_str(text).unwrap();
        for &(key, lo, hi) in bounds {
            for ok in [lo, hi] {
                assert!(
                    read(&with(&t, key, ok)).is_ok(),
                    "{key} = {ok} was refused: {:?}",
                    read(&with(&t, key, ok))
                );
            }
            let below = if lo == 0.0 {
                -1e-9
            } else {
                lo - lo.abs().max(1.0) * 1e-3
            };
            for bad in [
                below,
                hi + hi.abs().max(1.0) * 1e-3,
                1e300,
                -1e300,
                1e-320 * lo.signum(),
            ] {
                if (lo..=hi).contains(&bad) {
                    continue;
                }
                refused_naming(read(&with(&t, key, bad)), key, &bad.to_string());
            }
        }
    }
}

#[test]
fn random_values_within_their_ranges_are_read_and_outside_refused() {
    let mut rng = SplitMix64(17);
    for (text, read, bounds) in [
        (SCENARIO, scenario as fn(&str) -> _, SCENARIO_BOUNDS),
        (CONFIG, config, CONFIG_BOUNDS),
    ] {
        let t: toml::Table = toml::from_str(text).unwrap();
        for _ in 0..200 {
            let &(key, lo, hi) = &bounds[(rng.unit() * bounds.len() as f64) as usize];
            let inside = lo + (hi - lo) * rng.unit();
            assert!(read(&with(&t, key, inside)).is_ok(), "{key} = {inside} was refused");
            let span = (hi - lo).max(1.0);
            let outside = if rng.unit() < 0.5 {
                lo - span * (1e-3 + rng.unit())
            } else {
                hi + span * (1e-3 + rng.unit())
            };
            refused_naming(read(&with(&t, key, outside)), key, &outside.to_string());
        }
    }
}
