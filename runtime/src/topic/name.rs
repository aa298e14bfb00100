//! Service names and writer ids.

use super::TopicError;
use crate::msg::fnv1a;

/// `<instance>/moca/<domain>/<name>`.
pub fn topic_name(instance: &str, domain: &str, name: &str) -> String {
    format!("{instance}/moca/{domain}/{name}")
}

/// The `source` a writer puts in its headers: a hash of its process name, stable across runs.
pub fn source_id(process: &str) -> u32 {
    fnv1a(process.as_bytes()) as u32
}

/// Checks one segment of a service name: non-empty ASCII letters, digits, '_', '-' or '.'.
pub fn validate_segment(what: &str, s: &str) -> Result<(), TopicError> {
    let ok = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.');
    if ok {
        Ok(())
    } else {
        Err(TopicError::InvalidName {
            name: s.to_owned(),
            reason: format!("the {what} must be non-empty ASCII letters, digits, '_', '-' or '.'"),
        })
    }
}
