//! Where the bus's files live and who may touch them. iceoryx2 is configured with its root in
//! moca's own directory ([`crate::home`]) and with a file prefix of this user's, random and
//! kept in that directory: another user can neither know the names of a run's shared memory in
//! `/dev/shm` before they exist nor write them once they do (iceoryx2 makes them 0600, and its
//! global management segment, which it makes 0666, is made 0600 here). A file of the prefix
//! that is not this user's alone is removed when moca runs as root, or named in a refusal
//! otherwise.

use super::TopicError;
use crate::home::{self, uid};
use iceoryx2::prelude::*;
use std::io::{Read as _, Write as _};
use std::os::unix::fs::{MetadataExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path as FsPath, PathBuf};
use std::sync::OnceLock;

/// Where POSIX shared memory lives on Linux.
pub const SHM_DIR: &str = "/dev/shm";

/// The file in moca's directory that keeps this user's prefix.
const PREFIX_FILE: &str = "bus-prefix";

/// Random bytes in a prefix.
const PREFIX_RANDOM_BYTES: usize = 8;

fn refusal(path: impl Into<PathBuf>, reason: impl Into<String>) -> TopicError {
    TopicError::BusFiles {
        path: path.into(),
        reason: reason.into(),
    }
}

/// Whether `p` is a prefix this module makes: `moca`, hexadecimal digits, `_`.
fn well_formed(p: &str) -> bool {
    p.strip_prefix("moca")
        .and_then(|r| r.strip_suffix('_'))
        .is_some_and(|hex| hex.len() == 2 * PREFIX_RANDOM_BYTES && hex.bytes().all(|b| b.is_ascii_hexdigit()))
}

/// This user's prefix, kept in `dir`: read, or made once (the first process to link its file in
/// place wins a race; the others read it).
fn prefix_in(dir: &FsPath) -> Result<String, TopicError> {
    let path = dir.join(PREFIX_FILE);
    let io = |e: std::io::Error| refusal(&path, e.to_string());
    if !path.exists() {
        let mut bytes = [0u8; PREFIX_RANDOM_BYTES];
        std::fs::File::open("/dev/urandom")
            .and_then(|mut f| f.read_exact(&mut bytes))
            .map_err(|e| refusal("/dev/urandom", e.to_string()))?;
        let made: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
        let draft = dir.join(format!("{PREFIX_FILE}.{}", std::process::id()));
        std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .mode(0o600)
            .open(&draft)
            .and_then(|mut f| f.write_all(format!("moca{made}_\n").as_bytes()))
            .map_err(|e| refusal(&draft, e.to_string()))?;
        let linked = std::fs::hard_link(&draft, &path);
        let _ = std::fs::remove_file(&draft);
        match linked {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
            Err(e) => return Err(io(e)),
        }
    }
    let text = std::fs::read_to_string(&path).map_err(io)?;
    let prefix = text.trim();
    if !well_formed(prefix) {
        return Err(refusal(
            &path,
            format!("`{prefix}` is not a prefix moca made (`moca`, 16 hexadecimal digits, `_`); remove the file"),
        ));
    }
    Ok(prefix.to_owned())
}

/// The files of `prefix` in `shm` that are not this user's alone: removed when this process
/// may (root), else the first is named. This user's own that others can reach are made 0600.
fn secure(shm: &FsPath, prefix: &str) -> Result<(), TopicError> {
    let entries = std::fs::read_dir(shm).map_err(|e| refusal(shm, e.to_string()))?;
    for entry in entries.flatten() {
        if !entry.file_name().to_string_lossy().starts_with(prefix) {
            continue;
        }
        let path = entry.path();
        // Gone since it was listed: a node that ended.
        let Ok(meta) = std::fs::symlink_metadata(&path) else {
            continue;
        };
        if meta.uid() == uid() && meta.file_type().is_file() {
            // A file still being made by iceoryx2 is write-only to its owner; it is left alone.
            if meta.permissions().mode() & 0o077 != 0 {
                std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600))
                    .map_err(|e| refusal(&path, format!("cannot make it 0600: {e}")))?;
            }
            continue;
        }
        let foreign = format!(
            "made by uid {} with this user's prefix (uid {}), so another user could read or write the bus",
            meta.uid(),
            uid()
        );
        if uid() == 0 && std::fs::remove_file(&path).is_ok() {
            tracing::warn!("removed {}: {foreign}", path.display());
            continue;
        }
        return Err(refusal(&path, format!("{foreign}; remove it to start")));
    }
    Ok(())
}

/// The bus's iceoryx2 configuration: the system's (`iceoryx2.toml`, if any) with its root in
/// moca's directory and this user's prefix, made once per process.
fn config() -> Result<&'static (Config, String), TopicError> {
    static CONFIG: OnceLock<Result<(Config, String), (PathBuf, String)>> = OnceLock::new();
    let made = CONFIG.get_or_init(|| {
        let plain = |e: TopicError| match e {
            TopicError::BusFiles { path, reason } => (path, reason),
            other => (PathBuf::new(), other.to_string()),
        };
        let dir = home::checked_dir().map_err(|e| (home::dir(), e.to_string()))?;
        let root = dir.join("iceoryx2");
        home::own_directory(&root).map_err(|e| (root.clone(), e.to_string()))?;
        let prefix = prefix_in(&dir).map_err(plain)?;
        let mut cfg = Config::global_config().clone();
        let root_text = format!("{}/", root.display());
        let root_path =
            Path::new(root_text.as_bytes()).map_err(|e| (root.clone(), format!("not a path iceoryx2 takes: {e}")))?;
        cfg.global.set_root_path(&root_path);
        cfg.global.prefix = FileName::new(prefix.as_bytes())
            .map_err(|e| (dir.join(PREFIX_FILE), format!("not a prefix iceoryx2 takes: {e}")))?;
        Ok((cfg, prefix))
    });
    made.as_ref().map_err(|(path, reason)| refusal(path, reason.clone()))
}

/// The bus's configuration, with the files of its prefix checked (see the module): before a
/// node is made or the nodes are listed, and after a node is made (iceoryx2's global
/// management segment, new, is open to others until then).
pub(crate) fn checked_config() -> Result<&'static Config, TopicError> {
    let (cfg, prefix) = config()?;
    secure(FsPath::new(SHM_DIR), prefix)?;
    Ok(cfg)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("moca-files-test-{tag}-{}", std::process::id()));
        home::own_directory(&d).unwrap();
        d
    }

    #[test]
    fn a_prefix_is_made_once_then_read_and_a_tampered_one_is_refused() {
        let d = scratch("prefix");
        let first = prefix_in(&d).unwrap();
        assert!(well_formed(&first), "{first}");
        assert_eq!(prefix_in(&d).unwrap(), first, "read, not made again");
        let mode = std::fs::metadata(d.join(PREFIX_FILE)).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        std::fs::write(d.join(PREFIX_FILE), "iox2_\n").unwrap();
        let e = prefix_in(&d).unwrap_err().to_string();
        assert!(e.contains(PREFIX_FILE) && e.contains("`iox2_`"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn files_of_the_prefix_open_to_others_are_closed_and_others_files_left_unnamed() {
        let d = scratch("secure");
        let prefix = "moca0123456789abcdef_";
        let open = d.join(format!("{prefix}x.global_mgmt"));
        std::fs::write(&open, [0u8; 16]).unwrap();
        std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o666)).unwrap();
        let making = d.join(format!("{prefix}y.data"));
        std::fs::write(&making, []).unwrap();
        std::fs::set_permissions(&making, std::fs::Permissions::from_mode(0o200)).unwrap();
        let other = d.join("iox2_z.global_mgmt");
        std::fs::write(&other, []).unwrap();
        std::fs::set_permissions(&other, std::fs::Permissions::from_mode(0o666)).unwrap();
        secure(&d, prefix).unwrap();
        let mode = |p: &PathBuf| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&open), 0o600);
        assert_eq!(mode(&making), 0o200, "a file being made is left to its maker");
        assert_eq!(mode(&other), 0o666, "a file of another prefix is not ours to change");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
