//! Atomic file output, used by every writer (routes, rasters, PNG, tables, demo output).
//!
//! A file is written to a temporary file in the **same folder** (`.<name>.<pid>-<n>.tmp`),
//! flushed, synced to disk (`fsync`), then renamed over the target: readers see the old
//! content or the new one, never a partial file, even after a crash or `kill -9` (at worst a
//! stray temporary file is left). On any error the temporary file is removed, the old file is
//! kept, and the error is returned — success is never reported for a failed write.
//!
//! Targets that exist but are not regular files (`/dev/full`, a FIFO, a folder) are refused
//! before anything is written, so renaming never replaces a device or a folder.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// Checks that `path` can be an output file, before any work: its folder exists and is a
/// folder, and the path itself is absent or a regular file. The error names the problem.
pub fn check_output_path(path: &Path) -> io::Result<()> {
    let invalid = |msg: String| io::Error::new(io::ErrorKind::InvalidInput, msg);
    if path.as_os_str().is_empty() {
        return Err(invalid("empty output path".into()));
    }
    if path.file_name().is_none() || path.as_os_str().to_string_lossy().ends_with('/') {
        return Err(invalid(format!(
            "{}: names a folder, not an output file",
            path.display()
        )));
    }
    match std::fs::metadata(path) {
        Ok(m) if m.is_dir() => {
            return Err(invalid(format!(
                "{}: is a folder; name an output file inside it",
                path.display()
            )));
        }
        Ok(m) if !m.is_file() => {
            return Err(invalid(format!(
                "{}: is not a regular file (a device, FIFO or socket); outputs are written as \
                 regular files",
                path.display()
            )));
        }
        _ => {}
    }
    let dir = parent_dir(path);
    match std::fs::metadata(&dir) {
        Ok(m) if m.is_dir() => Ok(()),
        Ok(_) => Err(invalid(format!(
            "{}: {} is not a folder",
            path.display(),
            dir.display()
        ))),
        Err(e) => Err(io::Error::new(
            e.kind(),
            format!(
                "{}: folder {} does not exist",
                path.display(),
                dir.display()
            ),
        )),
    }
}

fn parent_dir(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Writes `path` atomically with `fill`, which writes the whole content to the (buffered)
/// writer it is given. See the module docs.
pub fn write_with(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> io::Result<()>,
) -> io::Result<()> {
    check_output_path(path)?;
    let dir = parent_dir(path);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(
        ".{name}.{}-{}.tmp",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let file = File::options()
        .write(true)
        .create_new(true)
        .open(&tmp)
        .map_err(|e| {
            io::Error::new(
                e.kind(),
                format!(
                    "{}: cannot create a file in {}: {e}",
                    path.display(),
                    dir.display()
                ),
            )
        })?;
    let result = (|| {
        let mut out = BufWriter::new(file);
        fill(&mut out)?;
        out.flush()?;
        let file = out.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        drop(file);
        std::fs::rename(&tmp, path)
    })();
    match result {
        Ok(()) => {
            // Make the rename itself durable (best effort: not every platform syncs folders).
            if let Ok(d) = File::open(&dir) {
                let _ = d.sync_all();
            }
            Ok(())
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(io::Error::new(
                e.kind(),
                format!("{}: write failed, old content kept: {e}", path.display()),
            ))
        }
    }
}

/// Writes `bytes` to `path` atomically (see [`write_with`]).
pub fn write(path: &Path, bytes: impl AsRef<[u8]>) -> io::Result<()> {
    write_with(path, |w| w.write_all(bytes.as_ref()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_the_content_or_keeps_the_old_one() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        write(&p, "old").unwrap();
        write(&p, "new").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "new");
        // A failing writer: error returned, old content kept, no temporary file left.
        let e = write_with(&p, |w| {
            w.write_all(b"partial")?;
            Err(io::Error::other("disk full"))
        })
        .unwrap_err();
        assert!(e.to_string().contains("old content kept"), "{e}");
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "new");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn refuses_folders_devices_and_missing_folders() {
        let dir = tempfile::tempdir().unwrap();
        let e = write(dir.path(), "x").unwrap_err();
        assert!(e.to_string().contains("folder"), "{e}");
        let e = write(&dir.path().join("missing/x.txt"), "x").unwrap_err();
        assert!(e.to_string().contains("does not exist"), "{e}");
        if Path::new("/dev/full").exists() {
            let e = write(Path::new("/dev/full"), "x").unwrap_err();
            assert!(e.to_string().contains("not a regular file"), "{e}");
            assert!(Path::new("/dev/full").exists());
        }
    }
}
