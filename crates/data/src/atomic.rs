//! Outputs appear whole or not at all: build under a temporary sibling name, then rename.

use std::path::{Path, PathBuf};

use crate::error::DataError;

/// Writes a file atomically (temporary sibling + rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), DataError> {
    let tmp = temp_sibling(path);
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| DataError::io(parent, e))?;
    }
    // Errors name the destination: the temporary name means nothing to the user.
    std::fs::write(&tmp, bytes).map_err(|e| DataError::io(path, e))?;
    std::fs::rename(&tmp, path).map_err(|e| DataError::io(path, e))
}

fn temp_sibling(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// A folder built under a temporary name and renamed to its destination by [`AtomicDir::commit`];
/// dropped without commit, the temporary folder is removed.
#[derive(Debug)]
pub struct AtomicDir {
    tmp: PathBuf,
    dest: PathBuf,
    committed: bool,
}

impl AtomicDir {
    /// Starts building `dest`. Refuses a destination that already exists (we never overwrite
    /// what might be somebody's dataset).
    pub fn new(dest: &Path) -> Result<Self, DataError> {
        if dest.exists() {
            return Err(DataError::invalid(
                dest,
                "output",
                "a path that does not exist yet",
                "an existing file or folder",
            ));
        }
        let tmp = temp_sibling(dest);
        if let Some(parent) = dest.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|e| DataError::io(parent, e))?;
        }
        let _ = std::fs::remove_dir_all(&tmp);
        remove_stale_temps(dest);
        std::fs::create_dir_all(&tmp).map_err(|e| DataError::io(dest, e))?;
        Ok(Self {
            tmp,
            dest: dest.to_path_buf(),
            committed: false,
        })
    }
    /// The temporary folder to write into.
    pub fn path(&self) -> &Path {
        &self.tmp
    }
    /// Moves the finished folder into place.
    pub fn commit(mut self) -> Result<PathBuf, DataError> {
        std::fs::rename(&self.tmp, &self.dest).map_err(|e| DataError::io(&self.dest, e))?;
        self.committed = true;
        Ok(self.dest.clone())
    }
}

impl Drop for AtomicDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}

/// Removes the temporary folders of earlier builds of `dest` whose process is gone (killed before
/// commit or drop). Only where `/proc` tells which processes live.
fn remove_stale_temps(dest: &Path) {
    if !cfg!(target_os = "linux") || !Path::new("/proc/self").exists() {
        return;
    }
    let Some(name) = dest.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return;
    };
    let prefix = format!(".{name}.tmp-");
    let parent = match dest.parent().filter(|p| !p.as_os_str().is_empty()) {
        Some(p) => p.to_path_buf(),
        None => PathBuf::from("."),
    };
    let Ok(entries) = std::fs::read_dir(&parent) else {
        return;
    };
    for e in entries.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = file
            .strip_prefix(&prefix)
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        if pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_killed_builds_temporary_folder_is_removed_by_the_next_build() {
        let tmp = tempfile::tempdir().unwrap();
        let dest = tmp.path().join("out");
        // Above any pid_max: no such process. Another live process's folder stays.
        let dead = tmp.path().join(".out.tmp-4294967");
        let live = tmp.path().join(format!(".out.tmp-{}", 1));
        for d in [&dead, &live] {
            std::fs::create_dir_all(d.join("data")).unwrap();
        }
        let dir = AtomicDir::new(&dest).unwrap();
        std::fs::write(dir.path().join("x"), "1").unwrap();
        dir.commit().unwrap();
        assert!(dest.join("x").is_file());
        if cfg!(target_os = "linux") {
            assert!(!dead.exists());
            assert!(live.exists(), "pid 1 is alive");
        }
    }

    #[test]
    fn write_errors_name_the_destination() {
        let tmp = tempfile::tempdir().unwrap();
        let file = tmp.path().join("f");
        std::fs::write(&file, "x").unwrap();
        // A file where a folder should be.
        let e = write_atomic(&file.join("a.json"), b"{}")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with(&file.display().to_string()), "{e}");
        assert!(!e.contains(".tmp-"), "{e}");
    }
}
