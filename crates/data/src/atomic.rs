//! Outputs appear whole or not at all: build under a temporary sibling name, then rename.

use std::path::{Path, PathBuf};

use crate::error::DataError;

/// Writes a file atomically (temporary sibling + rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), DataError> {
    let tmp = temp_sibling(path);
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| DataError::io(parent, e))?;
    }
    std::fs::write(&tmp, bytes).map_err(|e| DataError::io(&tmp, e))?;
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
        std::fs::create_dir_all(&tmp).map_err(|e| DataError::io(&tmp, e))?;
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
