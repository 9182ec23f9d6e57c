//! Result files written whole or not at all. A calibration's outputs
//! (params.json, the URDF and YAML, the report, a compensated listing) are read
//! by other programs and loaded into controllers: a write cut short (a full
//! disk, a file-size limit, a killed process) must leave the previous file as
//! it was, never a truncated one under the right name. The bytes go to a
//! temporary file in the same directory, reach the disk, and are renamed over
//! the target in one step (rename(2) is atomic within a file system).
//!
//! The touch log is not written here: it is appended to touch by touch, each
//! line flushed and synced as it is recorded (`touch::log`).

use std::io::Write;
use std::path::Path;

/// Writes `contents` to `path` whole or not at all (see the module's note).
/// The file gets the permissions an ordinary new file would (0644 on Unix,
/// or the replaced file's own).
pub fn write_whole(path: &Path, contents: impl AsRef<[u8]>) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let mut part = tempfile::Builder::new().prefix(".probecal-").suffix(".part").tempfile_in(dir)?;
    part.write_all(contents.as_ref())?;
    part.as_file().sync_all()?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(path).map(|m| m.permissions().mode() & 0o7777).unwrap_or(0o644);
        part.as_file().set_permissions(std::fs::Permissions::from_mode(mode))?;
    }
    part.persist(path).map_err(|e| e.error)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_is_replaced_whole_and_no_part_is_left() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("params.json");
        write_whole(&path, "old").unwrap();
        write_whole(&path, "new contents").unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "new contents");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, vec![std::ffi::OsString::from("params.json")], "no temporary file is left behind");
    }

    #[test]
    fn a_write_that_cannot_be_made_leaves_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out");
        // A directory where the file should go: the rename fails and the
        // directory (standing in for the old result) is untouched.
        std::fs::create_dir(&path).unwrap();
        assert!(write_whole(&path, "x").is_err());
        assert!(path.is_dir());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "no temporary file is left behind");
    }

    #[cfg(unix)]
    #[test]
    fn a_new_file_gets_ordinary_permissions() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("calibrated.urdf");
        write_whole(&path, "<robot/>").unwrap();
        assert_eq!(std::fs::metadata(&path).unwrap().permissions().mode() & 0o777, 0o644);
    }
}
