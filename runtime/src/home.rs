//! moca's own directory for this user: the instance locks and the iceoryx2 bus's files live in
//! it, and no other user can enter it, write in it, or make it before moca does.
//!
//! It is `$MOCA_RUNTIME_DIR` when set, else `$XDG_RUNTIME_DIR/moca` (the user's runtime
//! directory, made by the login manager, which no one else can write), else `/run/moca` for
//! root (only root can write `/run`), else `/tmp/moca-<uid>`. moca makes it with mode 0700, or
//! checks that it is a directory (not a link) this user owns and that no one else can reach;
//! otherwise it refuses to run and names the path.

use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// The variable that places moca's directory.
pub const DIR_VARIABLE: &str = "MOCA_RUNTIME_DIR";

/// Why moca's directory cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum HomeError {
    /// The directory is not this user's alone.
    #[error("{path}: {reason}; moca keeps its locks and shared-memory files in a directory only its user can reach")]
    Unsafe {
        /// The directory.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// The directory could not be made or read.
    #[error("{path}: {source}")]
    Io {
        /// The directory.
        path: PathBuf,
        /// The error.
        #[source]
        source: std::io::Error,
    },
}

/// This process's effective user.
pub fn uid() -> u32 {
    // SAFETY: geteuid cannot fail.
    unsafe { libc::geteuid() }
}

/// The path of moca's directory (see the module); not made or checked.
pub fn dir() -> PathBuf {
    let set = |name: &str| std::env::var_os(name).filter(|v| !v.is_empty()).map(PathBuf::from);
    if let Some(d) = set(DIR_VARIABLE) {
        return d;
    }
    if let Some(d) = set("XDG_RUNTIME_DIR") {
        return d.join("moca");
    }
    if uid() == 0 {
        return PathBuf::from("/run/moca");
    }
    std::env::temp_dir().join(format!("moca-{}", uid()))
}

/// Makes `dir` (mode 0700; its parents as needed, 0700 too) or checks that it is a directory,
/// not a link, of this user's that no one else can reach.
pub fn own_directory(dir: &Path) -> Result<(), HomeError> {
    let io = |source| HomeError::Io {
        path: dir.to_path_buf(),
        source,
    };
    match std::fs::DirBuilder::new().mode(0o700).recursive(true).create(dir) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(io(e)),
    }
    let meta = std::fs::symlink_metadata(dir).map_err(io)?;
    let refuse = |reason: String| HomeError::Unsafe {
        path: dir.to_path_buf(),
        reason,
    };
    if !meta.file_type().is_dir() {
        return Err(refuse("not a directory".into()));
    }
    if meta.uid() != uid() {
        return Err(refuse(format!("owned by uid {}, not {}", meta.uid(), uid())));
    }
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(refuse(format!("mode {mode:o}: others can reach it")));
    }
    Ok(())
}

/// moca's directory, made or checked (see [`own_directory`]).
pub fn checked_dir() -> Result<PathBuf, HomeError> {
    let d = dir();
    own_directory(&d)?;
    Ok(d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_directory_is_made_private_and_one_others_can_reach_is_refused() {
        let base = std::env::temp_dir().join(format!("moca-home-test-{}", std::process::id()));
        let made = base.join("a").join("b");
        own_directory(&made).unwrap();
        for d in [&base.join("a"), &made] {
            let mode = std::fs::metadata(d).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode, 0o700, "{}", d.display());
        }
        let open = base.join("open");
        std::fs::create_dir(&open).unwrap();
        std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o755)).unwrap();
        let e = own_directory(&open).unwrap_err().to_string();
        assert!(e.contains("mode 755: others can reach it") && e.contains("open"), "{e}");
        let link = base.join("link");
        std::os::unix::fs::symlink(&made, &link).unwrap();
        let e = own_directory(&link).unwrap_err().to_string();
        assert!(e.contains("not a directory"), "{e}");
        std::fs::remove_dir_all(&base).unwrap();
    }
}
