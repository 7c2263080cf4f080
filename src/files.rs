//! Atomic file writes: every file the project writes appears whole or not
//! at all (a temp file beside it, synced, then renamed).
use crate::error::{Error, Result};
use std::io::{BufWriter, Write};
use std::path::Path;

/// A fully written and synced temp file beside `path` (removed again when
/// dropped unless persisted).
pub fn write_temp(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<tempfile::NamedTempFile> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut tmp = tempfile::Builder::new()
        .prefix(&format!(".{name}."))
        .suffix(".tmp")
        // tempfile's default is 0600; results are ordinary files.
        .permissions(std::os::unix::fs::PermissionsExt::from_mode(0o644))
        .tempfile_in(dir)
        .map_err(|e| Error::io(path, e))?;
    (|| {
        let mut w = BufWriter::with_capacity(1 << 20, tmp.as_file_mut());
        write(&mut w)?;
        w.flush()?;
        drop(w);
        tmp.as_file().sync_all()
    })()
    .map_err(|e| Error::io(path, e))?;
    Ok(tmp)
}

/// Writes a file through a temp file in the same folder and a rename, so the
/// file appears whole or not at all; the temp file is removed on failure.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    let tmp = write_temp(path, write)?;
    tmp.persist(path).map_err(|e| Error::io(path, e.error))?;
    Ok(())
}
