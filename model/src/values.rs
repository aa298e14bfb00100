//! Numbers read from TOML files, checked before anything uses them: TOML writes `nan` and
//! `inf`, so every float of a file must be finite, and the error names its key and value.
//! (A literal past f64's range, `1e400`, is already the TOML parser's error.)

/// A float of a TOML document that is not finite.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("`{key}` = {value}: every number must be finite")]
pub struct NotFinite {
    /// The dotted key (`base.initial_pose[2]`, `partner.step[3].speed`).
    pub key: String,
    /// The value as read (`nan`, `inf`, `-inf`).
    pub value: f64,
}

/// The first float of `text` (a TOML document) that is not finite, if any; `None` too when the
/// text is not TOML (the reader's own parse names that).
pub fn first_not_finite(text: &str) -> Option<NotFinite> {
    let doc: toml::Table = toml::from_str(text).ok()?;
    let mut key = String::new();
    walk_table(&doc, &mut key)
}

fn walk_table(t: &toml::Table, key: &mut String) -> Option<NotFinite> {
    for (k, v) in t {
        let len = key.len();
        if !key.is_empty() {
            key.push('.');
        }
        key.push_str(k);
        let found = walk(v, key);
        key.truncate(len);
        if found.is_some() {
            return found;
        }
    }
    None
}

fn walk(v: &toml::Value, key: &mut String) -> Option<NotFinite> {
    match v {
        toml::Value::Float(f) if !f.is_finite() => Some(NotFinite {
            key: key.clone(),
            value: *f,
        }),
        toml::Value::Array(a) => a.iter().enumerate().find_map(|(i, x)| {
            let len = key.len();
            key.push_str(&format!("[{i}]"));
            let found = walk(x, key);
            key.truncate(len);
            found
        }),
        toml::Value::Table(t) => walk_table(t, key),
        _ => None,
    }
}

/// A number outside the range its key allows.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("`{key}` = {}: must be in {range}{why}", show(*.value))]
pub struct OutOfRange {
    /// The dotted key.
    pub key: String,
    /// The value.
    pub value: f64,
    /// The range, `[0, 2]` or `(0, 5]`.
    pub range: String,
    /// Why, with its leading separator (`` or ` (a day)`).
    pub why: String,
}

/// A number as a reader wants it: plain, or with an exponent when very large or very small.
pub fn show(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

/// The bounds of a range check: closed at `lo` or open.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Low {
    /// `lo` itself is allowed: `[lo, hi]`.
    Closed(f64),
    /// Only above `lo`: `(lo, hi]`.
    Open(f64),
}

/// `value` of `key` within `low` and `hi` (inclusive); `why` says what the bound stands for.
pub fn within(key: &str, value: f64, low: Low, hi: f64, why: &str) -> Result<(), OutOfRange> {
    let ok = value <= hi
        && match low {
            Low::Closed(lo) => value >= lo,
            Low::Open(lo) => value > lo,
        };
    if ok {
        return Ok(());
    }
    let range = match low {
        Low::Closed(lo) => format!("[{lo}, {hi}]"),
        Low::Open(lo) => format!("({lo}, {hi}]"),
    };
    Err(OutOfRange {
        key: key.to_string(),
        value,
        range,
        why: if why.is_empty() {
            String::new()
        } else {
            format!(" ({why})")
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_number_that_is_not_finite_is_named_by_its_key() {
        assert_eq!(first_not_finite("a = 1.0\n[b]\nc = [0.0, 2.0]\n"), None);
        let e = first_not_finite("a = 1.0\n[b]\nc = [0.0, nan]\n").unwrap();
        assert_eq!(e.key, "b.c[1]");
        assert!(e.value.is_nan());
        let e = first_not_finite("[[p.step]]\nx = 1\n[[p.step]]\nspeed = inf\n").unwrap();
        assert_eq!((e.key.as_str(), e.value), ("p.step[1].speed", f64::INFINITY));
        assert_eq!(
            first_not_finite("d = -inf").unwrap().to_string(),
            "`d` = -inf: every number must be finite"
        );
        assert_eq!(first_not_finite("not toml ="), None);
    }

    #[test]
    fn a_range_names_its_key_value_and_bounds() {
        assert!(within("lag", 0.0, Low::Closed(0.0), 2.0, "").is_ok());
        assert!(within("lag", 2.0, Low::Closed(0.0), 2.0, "").is_ok());
        assert_eq!(
            within("base.lag", -0.1, Low::Closed(0.0), 2.0, "")
                .unwrap_err()
                .to_string(),
            "`base.lag` = -0.1: must be in [0, 2]"
        );
        assert_eq!(
            within("d", 0.0, Low::Open(0.0), 5.0, "a day").unwrap_err().to_string(),
            "`d` = 0: must be in (0, 5] (a day)"
        );
        assert!(within("d", f64::NAN, Low::Closed(0.0), 5.0, "").is_err());
        assert_eq!(
            within("d", 1e300, Low::Open(0.0), 5.0, "").unwrap_err().to_string(),
            "`d` = 1e300: must be in (0, 5]"
        );
        assert_eq!(show(1e-320), "1e-320");
    }
}
