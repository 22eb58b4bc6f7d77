//! Writing files atomically: the bytes go to a temporary file in the destination's directory,
//! which is flushed, fsynced and then renamed over the destination. A reader sees either the
//! old file or the complete new one, never a partial file; on any error the temporary file is
//! removed and the destination is left as it was.
//!
//! Every writer in dcirnet ([`crate::io::depth::write_depth_exr`], the previews, the point
//! clouds, `dcirnet compare --heatmap`) goes through [`write_atomic`], which also refuses to
//! replace any of the files the command read ("never overwrite an input").
//!
//! ```
//! use dcirnet::io::atomic::write_atomic;
//! use std::io::Write;
//!
//! let dir = tempfile::tempdir().unwrap();
//! let out = dir.path().join("hello.txt");
//! write_atomic(&out, &[], |w| {
//!     w.write_all(b"hello")?;
//!     Ok(())
//! })
//! .unwrap();
//! assert_eq!(std::fs::read(&out).unwrap(), b"hello");
//! // Refuses to replace a file that was an input.
//! assert!(write_atomic(&out, &[&out], |_| Ok(())).is_err());
//! ```

use crate::error::{Error, Result};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Writes `path` atomically. `write` gets a buffered writer on a temporary file in the same
/// directory (so the final rename never crosses file systems); when it returns `Ok`, the data
/// is flushed, fsynced and renamed to `path` (replacing an existing file), and the directory is
/// fsynced where the platform allows it.
///
/// `inputs` are the files the caller read: if `path` is one of them (the same file, through
/// any spelling, symlink or hard link), nothing is written and an error names it.
///
/// Errors name `path`. I/O errors from `write` (`std::io::Error`) are converted; a closure may
/// also return any other [`Error`], which is passed through unchanged. In every error case the
/// temporary file is deleted and `path` is untouched.
pub fn write_atomic<F>(path: &Path, inputs: &[&Path], write: F) -> Result<()>
where
    F: FnOnce(&mut BufWriter<&mut File>) -> std::result::Result<(), WriteError>,
{
    let err = |reason: String| Error::File {
        path: path.to_path_buf(),
        reason,
    };
    for input in inputs {
        if same_file(path, input) {
            return Err(err(format!(
                "refusing to overwrite an input file ({})",
                input.display()
            )));
        }
    }
    if path.is_dir() {
        return Err(err("is a directory".into()));
    }
    let file_name = path
        .file_name()
        .ok_or_else(|| err("not a file name".into()))?;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !dir.is_dir() {
        return Err(err(format!(
            "the directory {} does not exist",
            dir.display()
        )));
    }
    let mut prefix = std::ffi::OsString::from(".");
    prefix.push(file_name);
    prefix.push(".");
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".tmp");
    #[cfg(unix)]
    {
        // Ordinary file permissions (0666 less the umask), not the temporary file's 0600.
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let mut tmp = builder
        .tempfile_in(&dir)
        .map_err(|e| err(format!("cannot create a temporary file: {e}")))?;
    {
        let mut w = BufWriter::new(tmp.as_file_mut());
        match write(&mut w) {
            Ok(()) => {}
            Err(WriteError::Io(e)) => return Err(err(format!("write failed: {e}"))),
            Err(WriteError::Other(e)) => return Err(e),
        }
        w.flush().map_err(|e| err(format!("write failed: {e}")))?;
    }
    tmp.as_file()
        .sync_all()
        .map_err(|e| err(format!("fsync failed: {e}")))?;
    tmp.persist(path).map_err(|e| {
        err(format!(
            "cannot rename the temporary file into place: {}",
            e.error
        ))
    })?;
    #[cfg(unix)]
    if let Ok(d) = File::open(&dir) {
        // Makes the rename itself durable; failing here loses nothing already written.
        let _ = d.sync_all();
    }
    Ok(())
}

/// The error a [`write_atomic`] closure returns: an I/O error (the destination's name is added
/// by `write_atomic`), or an already formed [`Error`].
#[derive(Debug)]
pub enum WriteError {
    /// A failed write; reported as `<path>: write failed: <error>`.
    Io(std::io::Error),
    /// Passed through as is.
    Other(Error),
}

impl From<std::io::Error> for WriteError {
    fn from(e: std::io::Error) -> Self {
        WriteError::Io(e)
    }
}

impl From<Error> for WriteError {
    fn from(e: Error) -> Self {
        WriteError::Other(e)
    }
}

/// Whether `a` and `b` name the same existing file (through any path spelling, symlink or, on
/// Unix, hard link). A path that does not exist is never the same file as anything.
pub fn same_file(a: &Path, b: &Path) -> bool {
    let (Ok(ma), Ok(mb)) = (std::fs::metadata(a), std::fs::metadata(b)) else {
        return false;
    };
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        ma.dev() == mb.dev() && ma.ino() == mb.ino()
    }
    #[cfg(not(unix))]
    {
        let _ = (ma, mb);
        match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
            (Ok(ca), Ok(cb)) => ca == cb,
            _ => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entries(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn writes_and_replaces() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.bin");
        write_atomic(&p, &[], |w| Ok(w.write_all(b"first")?)).unwrap();
        write_atomic(&p, &[], |w| Ok(w.write_all(b"second")?)).unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"second");
        assert_eq!(entries(dir.path()), ["a.bin"]);
    }

    #[cfg(unix)]
    #[test]
    fn ordinary_permissions() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.bin");
        write_atomic(&p, &[], |w| Ok(w.write_all(b"x")?)).unwrap();
        // The mode a plain File::create gets (0666 less the umask), not tempfile's 0600.
        let reference = dir.path().join("plain.bin");
        std::fs::File::create(&reference).unwrap();
        let mode = |q: &Path| std::fs::metadata(q).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&p), mode(&reference), "{:o}", mode(&p));
    }

    #[test]
    fn failure_leaves_nothing_and_keeps_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.bin");
        let e = write_atomic(&p, &[], |w| {
            w.write_all(b"partial")?;
            Err(std::io::Error::other("disk on fire").into())
        })
        .unwrap_err();
        assert!(e.to_string().contains("a.bin"), "{e}");
        assert!(e.to_string().contains("disk on fire"), "{e}");
        assert!(entries(dir.path()).is_empty());

        std::fs::write(&p, b"old").unwrap();
        let e = write_atomic(&p, &[], |w| {
            w.write_all(b"new but broken")?;
            Err(Error::Shape("boom".into()).into())
        })
        .unwrap_err();
        assert_eq!(e.to_string(), "invalid shape: boom");
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(entries(dir.path()), ["a.bin"]);
    }

    #[test]
    fn refuses_to_overwrite_an_input() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("in.exr");
        std::fs::write(&input, b"precious").unwrap();
        // The same file through another spelling.
        let other = dir.path().join(".").join("in.exr");
        let e = write_atomic(&other, &[&input], |w| Ok(w.write_all(b"x")?)).unwrap_err();
        assert!(
            e.to_string().contains("refusing to overwrite an input"),
            "{e}"
        );
        #[cfg(unix)]
        {
            let link = dir.path().join("link.exr");
            std::os::unix::fs::symlink(&input, &link).unwrap();
            assert!(write_atomic(&link, &[&input], |_| Ok(())).is_err());
            let hard = dir.path().join("hard.exr");
            std::fs::hard_link(&input, &hard).unwrap();
            assert!(write_atomic(&hard, &[&input], |_| Ok(())).is_err());
        }
        assert_eq!(std::fs::read(&input).unwrap(), b"precious");
        // A different file is fine.
        write_atomic(&dir.path().join("out.exr"), &[&input], |w| {
            Ok(w.write_all(b"x")?)
        })
        .unwrap();
    }

    #[test]
    fn missing_directory_and_directory_targets() {
        let dir = tempfile::tempdir().unwrap();
        let e = write_atomic(&dir.path().join("nope/a.bin"), &[], |_| Ok(())).unwrap_err();
        assert!(e.to_string().contains("does not exist"), "{e}");
        let e = write_atomic(dir.path(), &[], |_| Ok(())).unwrap_err();
        assert!(e.to_string().contains("is a directory"), "{e}");
    }
}
