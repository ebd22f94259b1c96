//! # cautraj-io
//!
//! Atomic output files, the one way the workspace's crates write a file: a uniquely named
//! temporary file in the destination's folder is written and then renamed into place, so a
//! reader never sees half a file, concurrent writers never share a temporary name, and a
//! failed write leaves the destination as it was (the temporary file is removed). The file
//! gets the mode a plain `File::create` gives (0666 less the umask), not tempfile's 0600,
//! which would leave an output readable by its owner only.
//!
//! ## Example
//!
//! ```
//! let dir = tempfile::tempdir().unwrap();
//! let path = dir.path().join("out.csv");
//! cautraj_io::write_bytes(&path, b"a,b\n1,2\n").unwrap();
//! assert_eq!(std::fs::read(&path).unwrap(), b"a,b\n1,2\n");
//!
//! // a write that fails half-way leaves the old file untouched and no temporary file
//! let failed = cautraj_io::write_atomic(&path, |f| {
//!     std::io::Write::write_all(f, b"a,b\n")?;
//!     Err(std::io::Error::other("the table is not finite"))
//! });
//! assert!(failed.is_err());
//! assert_eq!(std::fs::read(&path).unwrap(), b"a,b\n1,2\n");
//! assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
//! ```
//!
//! What this crate must not do: know any file format, create folders (callers decide
//! whether a missing folder is an error), or depend on anything but `tempfile`. It is a
//! crate of its own because `cautraj-core` performs no I/O.

use std::fs::File;
use std::io;
use std::path::Path;

/// A temporary-file builder for an output: the file is created with mode 0666 less the
/// umask, as `File::create` would (on Unix; elsewhere tempfile's default).
pub fn temp_builder() -> tempfile::Builder<'static, 'static> {
    let mut b = tempfile::Builder::new();
    #[cfg(unix)]
    b.permissions(std::os::unix::fs::PermissionsExt::from_mode(0o666));
    b
}

/// The folder an output at `path` is written in (`.` for a bare file name).
pub fn folder_of(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// Writes what `write` writes to `path` atomically: a temporary file in `path`'s folder
/// (which must exist), then a rename onto `path`. On any error, `write`'s included, the
/// temporary file is removed and `path` is left as it was.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut File) -> io::Result<()>,
) -> io::Result<()> {
    let mut tmp = temp_builder().tempfile_in(folder_of(path))?;
    write(tmp.as_file_mut())?;
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

/// [`write_atomic`] of `bytes`.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> io::Result<()> {
    write_atomic(path, |f| io::Write::write_all(f, bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(unix)]
    #[test]
    fn an_output_gets_the_mode_of_a_plainly_created_file() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let plain = dir.path().join("plain");
        File::create(&plain).unwrap();
        let out = dir.path().join("out");
        write_bytes(&out, b"x").unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&out), mode(&plain));
    }

    #[test]
    fn a_bare_file_name_is_written_in_the_current_folder() {
        assert_eq!(folder_of(Path::new("out.csv")), Path::new("."));
        assert_eq!(folder_of(Path::new("a/out.csv")), Path::new("a"));
    }

    #[test]
    fn a_missing_folder_is_an_error_and_writes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("missing").join("out.csv");
        assert!(write_bytes(&path, b"x").is_err());
        assert!(!dir.path().join("missing").exists());
    }

    #[test]
    fn a_failed_write_replaces_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.csv");
        write_bytes(&path, b"old").unwrap();
        let e = write_atomic(&path, |f| {
            io::Write::write_all(f, b"new")?;
            Err(io::Error::other("stop"))
        })
        .unwrap_err();
        assert_eq!(e.to_string(), "stop");
        assert_eq!(std::fs::read(&path).unwrap(), b"old");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        write_bytes(&path, b"new").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"new");
    }
}
