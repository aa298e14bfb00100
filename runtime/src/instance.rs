//! One run per instance: a supervisor holds its instance's lock for as long as it runs, and a
//! second one on the same instance is refused before it starts anything, told which process
//! holds it. The lock is an `flock` on a file in moca's own directory ([`crate::home`]), so
//! it goes with the process that held it, however that process ended.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::os::unix::io::AsRawFd;
use std::path::{Path, PathBuf};

/// Why an instance could not be taken.
#[derive(Debug, thiserror::Error)]
pub enum InstanceError {
    /// Another run holds the instance.
    #[error("instance `{instance}` is in use by pid {pid} (its lock: {path})")]
    InUse {
        /// The instance.
        instance: String,
        /// The process that holds it (0: it had not written its pid yet).
        pid: u32,
        /// The lock file.
        path: PathBuf,
    },
    /// The instance's name cannot name a file.
    #[error("instance `{0}`: a name of letters, digits, `_` and `-` only")]
    BadName(String),
    /// The lock directory is not the user's own.
    #[error(transparent)]
    Directory(#[from] crate::home::HomeError),
    /// The lock file could not be made or locked.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The error.
        #[source]
        source: std::io::Error,
    },
}

/// A held instance; released when dropped (or when the process ends).
#[derive(Debug)]
pub struct InstanceLock {
    _file: File,
}

/// The directory of this user's instance locks: moca's own ([`crate::home`]).
pub fn lock_dir() -> PathBuf {
    crate::home::dir()
}

impl InstanceLock {
    /// Takes `instance`, its lock in [`lock_dir`].
    pub fn acquire(instance: &str) -> Result<Self, InstanceError> {
        Self::acquire_in(&lock_dir(), instance)
    }

    /// Takes `instance`, its lock in `dir`.
    pub fn acquire_in(dir: &Path, instance: &str) -> Result<Self, InstanceError> {
        let name_ok = !instance.is_empty()
            && instance
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if !name_ok {
            return Err(InstanceError::BadName(instance.to_string()));
        }
        crate::home::own_directory(dir)?;
        let path = dir.join(format!("{instance}.lock"));
        let io = |source| InstanceError::Io {
            path: path.clone(),
            source,
        };
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .mode(0o600)
            .open(&path)
            .map_err(io)?;
        // SAFETY: a valid open descriptor; flock only reads its arguments.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            let e = std::io::Error::last_os_error();
            if e.raw_os_error() != Some(libc::EWOULDBLOCK) {
                return Err(io(e));
            }
            let mut text = String::new();
            let _ = file.read_to_string(&mut text);
            return Err(InstanceError::InUse {
                instance: instance.to_string(),
                pid: text.trim().parse().unwrap_or(0),
                path,
            });
        }
        file.set_len(0).map_err(io)?;
        file.rewind().map_err(io)?;
        writeln!(file, "{}", std::process::id()).map_err(io)?;
        file.flush().map_err(io)?;
        Ok(Self { _file: file })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    fn dir(tag: &str) -> PathBuf {
        std::env::temp_dir().join(format!("moca-lock-test-{tag}-{}", std::process::id()))
    }

    #[test]
    fn a_second_holder_is_refused_with_the_first_ones_pid_until_it_lets_go() {
        let d = dir("twice");
        let first = InstanceLock::acquire_in(&d, "robot1").unwrap();
        match InstanceLock::acquire_in(&d, "robot1") {
            Err(InstanceError::InUse { pid, instance, .. }) => {
                assert_eq!((pid, instance.as_str()), (std::process::id(), "robot1"));
            }
            other => panic!("{other:?}"),
        }
        assert!(
            InstanceLock::acquire_in(&d, "robot2").is_ok(),
            "another instance is free"
        );
        drop(first);
        assert!(InstanceLock::acquire_in(&d, "robot1").is_ok(), "released");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_directory_others_can_write_or_a_bad_name_is_refused() {
        let d = dir("open");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = InstanceLock::acquire_in(&d, "robot1").unwrap_err();
        assert!(e.to_string().contains("others can reach it"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
        for bad in ["", "../x", "a/b", "a b"] {
            assert!(matches!(
                InstanceLock::acquire_in(&dir("bad"), bad),
                Err(InstanceError::BadName(_))
            ));
        }
    }
}
