//! # demospeedup-data — demonstration datasets in and out
//!
//! One in-memory model for every format our users have ([`Dataset`] of [`Episode`]s: fps,
//! per-frame state vectors, actions, extra per-frame features, optional phase labels, camera
//! streams that are read lazily frame by frame), normalisation statistics, and:
//!
//! | format | read | write |
//! |---|---|---|
//! | ACT/ALOHA HDF5 folder (`episode_*.hdf5`, raw or compressed-JPEG images) | [`act_hdf5::read`] | [`act_hdf5::write`] |
//! | LeRobot v3.0 | [`lerobot::read`] | [`lerobot::write_v30`] |
//! | LeRobot v2.1 | [`lerobot::read`] | — |
//! | robomimic HDF5 | [`robomimic::read`] | — |
//!
//! [`read_any`] detects the format. Readers validate as they go and fail with one
//! [`DataError`] that names the file, the field, what was expected and what was found. Readers
//! never open a source for writing; writers build the output under a temporary name in the
//! destination's parent folder and rename it into place only when complete.
#![deny(missing_docs)]

pub mod act_hdf5;
mod atomic;
mod camera;
mod error;
pub mod export;
pub mod lerobot;
pub mod npy;
pub mod robomimic;
mod stats;

use std::path::{Path, PathBuf};

pub use atomic::{write_atomic, AtomicDir};
pub use camera::{camera_matches, CameraSource, CameraStream, Image, LEROBOT_IMAGE_PREFIX};
pub use demospeedup_core::Phase;
pub use demospeedup_video::{DecodeOptions, EncodeOptions, Resizer, VideoCodec};
pub use error::DataError;
pub use stats::{FeatureStats, NormStats};

/// The on-disk formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Format {
    /// ACT / ALOHA: a folder of `episode_<i>.hdf5`.
    ActHdf5,
    /// LeRobotDataset v3.0.
    LerobotV30,
    /// LeRobotDataset v2.1.
    LerobotV21,
    /// robomimic: one HDF5 file with `data/demo_<i>`.
    Robomimic,
}

/// A T×D matrix of f32, row-major (one row per frame).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Matrix {
    /// Rows (frames).
    pub rows: usize,
    /// Columns (feature dimension).
    pub cols: usize,
    /// `rows × cols` values.
    pub data: Vec<f32>,
}

impl Matrix {
    /// Wraps row-major data; `data.len()` must be `rows × cols`.
    pub fn new(rows: usize, cols: usize, data: Vec<f32>) -> Self {
        debug_assert_eq!(rows * cols, data.len());
        Self { rows, cols, data }
    }
    /// Row t.
    pub fn row(&self, t: usize) -> &[f32] {
        &self.data[t * self.cols..(t + 1) * self.cols]
    }
    /// A new matrix made of the given rows, in that order.
    pub fn select_rows(&self, rows: &[usize]) -> Matrix {
        let mut data = Vec::with_capacity(rows.len() * self.cols);
        for &r in rows {
            data.extend_from_slice(self.row(r));
        }
        Matrix::new(rows.len(), self.cols, data)
    }
    /// First non-finite value as (row, col).
    pub fn first_non_finite(&self) -> Option<(usize, usize)> {
        self.data
            .iter()
            .position(|v| !v.is_finite())
            .map(|i| (i / self.cols.max(1), i % self.cols.max(1)))
    }
}

/// A named per-frame feature besides state and action (e.g. `qvel`, `env_state`).
#[derive(Debug, Clone, PartialEq)]
pub struct Feature {
    /// Name as in the source format (`qvel`, `observation.velocity`, `robot0_eef_pos`, …).
    pub name: String,
    /// T × dim values.
    pub values: Matrix,
}

/// One demonstration.
#[derive(Debug, Clone)]
pub struct Episode {
    /// Episode index in its dataset.
    pub index: usize,
    /// Proprioceptive state per frame (ACT `qpos`, LeRobot `observation.state`).
    pub state: Matrix,
    /// Actions per frame, T × A.
    pub action: Matrix,
    /// Other per-frame vectors, kept through export.
    pub extra: Vec<Feature>,
    /// Camera streams, read lazily.
    pub cameras: Vec<CameraStream>,
    /// Ground-truth phase per frame, where the dataset carries one.
    pub phases: Option<Vec<Phase>>,
    /// The file this episode came from.
    pub source: PathBuf,
    /// For accelerated episodes: which source frames each position shows and acts on.
    pub provenance: Option<Provenance>,
}

/// Where an accelerated episode's positions come from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Provenance {
    /// Source episode index.
    pub episode: usize,
    /// Source frame of each position's observation.
    pub observation: Vec<usize>,
    /// Source frame of each position's action.
    pub action: Vec<usize>,
}

impl Episode {
    /// Number of frames T.
    pub fn len(&self) -> usize {
        self.action.rows
    }
    /// True for an episode without frames.
    pub fn is_empty(&self) -> bool {
        self.action.rows == 0
    }
}

/// A set of episodes with their shared metadata.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// Where it was read from.
    pub root: PathBuf,
    /// Source format.
    pub format: Format,
    /// Frames per second.
    pub fps: f64,
    /// Robot type or environment name, where the format records one.
    pub robot: Option<String>,
    /// Task descriptions (LeRobot), if any.
    pub tasks: Vec<String>,
    /// One name per action dimension, where the format records them (LeRobot's `names`).
    pub action_names: Option<Vec<String>>,
    /// The episodes in index order.
    pub episodes: Vec<Episode>,
}

impl Dataset {
    /// State dimension (from the first episode).
    pub fn state_dim(&self) -> usize {
        self.episodes.first().map_or(0, |e| e.state.cols)
    }
    /// Action dimension.
    pub fn action_dim(&self) -> usize {
        self.episodes.first().map_or(0, |e| e.action.cols)
    }
    /// The action dimensions that command a gripper, where the dataset says: those whose
    /// name contains `gripper` (LeRobot), else ALOHA's layout (each arm 6 joints then its
    /// gripper: 6 and 13 of 14) for ACT HDF5 and 14-dim robomimic, else robomimic's last
    /// dimension (its controllers' gripper command). None when the dataset does not say.
    pub fn gripper_dims(&self) -> Option<Vec<usize>> {
        let a = self.action_dim();
        if let Some(names) = self.action_names.as_ref().filter(|n| n.len() == a) {
            let dims: Vec<usize> = (0..a)
                .filter(|&d| names[d].to_lowercase().contains("gripper"))
                .collect();
            return (!dims.is_empty()).then_some(dims);
        }
        match (self.format, a) {
            (Format::ActHdf5 | Format::Robomimic, 14) => Some(vec![6, 13]),
            (Format::Robomimic, a) if a > 1 => Some(vec![a - 1]),
            _ => None,
        }
    }
    /// Total frames over all episodes.
    pub fn total_frames(&self) -> usize {
        self.episodes.iter().map(Episode::len).sum()
    }
    /// Normalisation statistics of state and action over all frames.
    pub fn stats(&self) -> NormStats {
        NormStats::compute(self)
    }

    /// Checks that every episode agrees with the first on dimensions and feature names, holds
    /// only finite numbers, and has at least `min_len` frames (e.g. the chunk length).
    pub fn validate(&self, min_len: usize) -> Result<(), DataError> {
        let Some(first) = self.episodes.first() else {
            return Err(DataError::invalid(
                &self.root,
                "episodes",
                "at least one episode",
                "none",
            ));
        };
        for ep in &self.episodes {
            let file = &ep.source;
            let dims = [
                ("state", ep.state.cols, first.state.cols),
                ("action", ep.action.cols, first.action.cols),
            ];
            for (field, got, want) in dims {
                if got != want {
                    return Err(DataError::invalid(
                        file,
                        field,
                        format!("dimension {want} (as episode {})", first.index),
                        got,
                    ));
                }
            }
            if ep.state.rows != ep.action.rows {
                return Err(DataError::invalid(
                    file,
                    "state",
                    format!("{} frames (as action)", ep.action.rows),
                    ep.state.rows,
                ));
            }
            if ep.len() < min_len.max(1) {
                return Err(DataError::invalid(
                    file,
                    "action",
                    format!("at least {} frames (the chunk length)", min_len.max(1)),
                    ep.len(),
                ));
            }
            for (field, m) in [("state", &ep.state), ("action", &ep.action)]
                .into_iter()
                .chain(ep.extra.iter().map(|f| (f.name.as_str(), &f.values)))
            {
                if let Some((r, c)) = m.first_non_finite() {
                    return Err(DataError::invalid(
                        file,
                        field,
                        "finite numbers",
                        format!("{} at frame {r}, dim {c}", m.data[r * m.cols + c]),
                    ));
                }
                if m.rows != ep.len() {
                    return Err(DataError::invalid(
                        file,
                        field,
                        format!("{} frames", ep.len()),
                        m.rows,
                    ));
                }
            }
            let names = |e: &Episode| {
                e.extra
                    .iter()
                    .map(|f| (f.name.clone(), f.values.cols))
                    .collect::<Vec<_>>()
            };
            if names(ep) != names(first) {
                return Err(DataError::invalid(
                    file,
                    "features",
                    format!("{:?} (as episode {})", names(first), first.index),
                    format!("{:?}", names(ep)),
                ));
            }
            if let Some(p) = &ep.phases {
                if p.len() != ep.len() {
                    return Err(DataError::invalid(
                        file,
                        "phase labels",
                        format!("{} labels", ep.len()),
                        p.len(),
                    ));
                }
            }
        }
        Ok(())
    }
}

thread_local! {
    static CONTAINING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs a third-party decoder that may panic on corrupt input; a panic becomes
/// [`DataError::Corrupt`] naming `file`.
pub(crate) fn contain_panics<T>(
    file: &Path,
    what: &str,
    f: impl FnOnce() -> Result<T, DataError>,
) -> Result<T, DataError> {
    let was = CONTAINING.with(|c| c.replace(true));
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    CONTAINING.with(|c| c.set(was));
    r.unwrap_or_else(|p| {
        let msg = p
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| p.downcast_ref::<&str>().copied())
            .unwrap_or("a panic");
        Err(DataError::corrupt(
            file,
            what,
            format!("the decoder failed: {msg}"),
        ))
    })
}

/// Keeps the default panic message off stderr for panics [`contain_panics`] turns into errors
/// (the binary installs it once; every other panic prints as before).
pub fn quiet_contained_panics() {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if !CONTAINING.with(|c| c.get()) {
            previous(info);
        }
    }));
}

/// Reads a dataset, detecting its format: a folder with `meta/info.json` is LeRobot (version from
/// `codebase_version`), a folder of `episode_*.hdf5` is ACT/ALOHA, an `.hdf5` file with a `data`
/// group is robomimic.
pub fn read_any(path: &Path) -> Result<Dataset, DataError> {
    let ds = match detect(path)? {
        Format::ActHdf5 => act_hdf5::read(path),
        Format::LerobotV30 | Format::LerobotV21 => lerobot::read(path),
        Format::Robomimic => robomimic::read(path),
    }?;
    unique_ids(&ds)?;
    Ok(ds)
}

/// Episodes are matched by id everywhere (labels, plans, samples), so an id twice — e.g.
/// `episode_1.hdf5` and `episode_01.hdf5` — is an error rather than a guess. Gaps are kept: ids
/// stay as the files name them.
fn unique_ids(ds: &Dataset) -> Result<(), DataError> {
    let mut seen: std::collections::HashMap<usize, &Path> = std::collections::HashMap::new();
    for e in &ds.episodes {
        if let Some(first) = seen.insert(e.index, &e.source) {
            return Err(DataError::invalid(
                &e.source,
                "episode id",
                format!(
                    "an id no other episode has ({} is {})",
                    e.index,
                    first.display()
                ),
                format!("episode {} again", e.index),
            ));
        }
    }
    Ok(())
}

/// Detects the format of `path` without reading the data.
pub fn detect(path: &Path) -> Result<Format, DataError> {
    if path.is_file() {
        return Ok(Format::Robomimic);
    }
    if !path.is_dir() {
        return Err(DataError::invalid(
            path,
            "path",
            "a dataset folder or robomimic .hdf5 file",
            "nothing there",
        ));
    }
    if path.join("meta/info.json").is_file() {
        return lerobot::detect_version(path);
    }
    if !act_hdf5::episode_files(path)?.is_empty() {
        return Ok(Format::ActHdf5);
    }
    Err(DataError::invalid(
        path,
        "layout",
        "meta/info.json (LeRobot) or episode_*.hdf5 files (ACT/ALOHA)",
        "neither",
    ))
}
