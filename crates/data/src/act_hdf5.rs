//! ACT / ALOHA HDF5: a folder of `episode_<i>.hdf5` (`tonyzhaozh/act` `record_sim_episodes.py`,
//! `MarkFzp/act-plus-plus` `compress_data.py`).
//!
//! Layout: attr `sim`; `/observations/qpos` (T, 14) → state; `/action` (T, 14);
//! `/observations/qvel` and any other 2-D `/observations/*` → extra features;
//! `/observations/images/<cam>` either (T, H, W, 3) uint8, or with attr `compress` = true
//! (T, max_len) zero-padded JPEG bytes with `/compress_len` (n_cams, T), cameras in name order.
//! We add, where present: attr `fps` (default 50, the ALOHA sim's DT = 0.02 s), `/phase`
//! (T,) ground-truth 0/1 labels, and `/source_episode`, `/source_observation_index`,
//! `/source_action_index` on accelerated exports.

use std::path::{Path, PathBuf};

use hdf5::File;

use crate::atomic::AtomicDir;
use crate::camera::{CameraSource, CameraStream};
use crate::error::DataError;
use crate::{Dataset, Episode, Feature, Format, Matrix, Phase};

/// Frames per second when the file does not say (ALOHA: DT = 0.02 s).
pub const DEFAULT_FPS: f64 = 50.0;

/// `episode_<i>.hdf5` files of a folder, by ascending i.
pub fn episode_files(dir: &Path) -> Result<Vec<(usize, PathBuf)>, DataError> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| DataError::io(dir, e))? {
        let entry = entry.map_err(|e| DataError::io(dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if let Some(i) = name
            .strip_prefix("episode_")
            .and_then(|r| r.strip_suffix(".hdf5"))
            .and_then(|n| n.parse::<usize>().ok())
        {
            out.push((i, entry.path()));
        }
    }
    out.sort();
    Ok(out)
}

/// Reads every episode of an ACT/ALOHA folder (images stay on disk).
pub fn read(dir: &Path) -> Result<Dataset, DataError> {
    let files = episode_files(dir)?;
    if files.is_empty() {
        return Err(DataError::invalid(
            dir,
            "episode_*.hdf5",
            "at least one episode file",
            "none",
        ));
    }
    let mut episodes = Vec::with_capacity(files.len());
    let mut fps = None;
    let mut sim = false;
    for (index, path) in &files {
        let file = File::open(path).map_err(|e| DataError::corrupt(path, "HDF5 file", e))?;
        let ep_fps = read_attr_f64(&file, "fps").unwrap_or(DEFAULT_FPS);
        match fps {
            None => fps = Some(ep_fps),
            Some(f) if (f - ep_fps).abs() > 1e-9 => {
                return Err(DataError::invalid(
                    path,
                    "attrs/fps",
                    format!("{f} (as the first episode)"),
                    ep_fps,
                ));
            }
            _ => {}
        }
        sim |= file
            .attr("sim")
            .and_then(|a| a.read_scalar::<bool>())
            .unwrap_or(false);
        episodes.push(read_episode(&file, *index, path)?);
    }
    let ds = Dataset {
        root: dir.to_path_buf(),
        format: Format::ActHdf5,
        fps: fps.unwrap_or(DEFAULT_FPS),
        robot: sim.then(|| "aloha-sim".to_string()),
        tasks: Vec::new(),
        action_names: None,
        episodes,
    };
    ds.validate(1)?;
    Ok(ds)
}

fn read_attr_f64(file: &File, name: &str) -> Option<f64> {
    file.attr(name).ok()?.read_scalar::<f64>().ok()
}

/// Reads a 2-D float dataset as a matrix.
pub(crate) fn read_matrix(
    group: &hdf5::Group,
    name: &str,
    path: &Path,
) -> Result<Matrix, DataError> {
    let ds = group
        .dataset(name)
        .map_err(|_| DataError::invalid(path, name, "a dataset", "missing"))?;
    let shape = ds.shape();
    if shape.len() != 2 {
        return Err(DataError::invalid(
            path,
            name,
            "2 dimensions (T, D)",
            format!("shape {shape:?}"),
        ));
    }
    let data = read_bounded::<f32>(&ds, path, name)?;
    Ok(Matrix::new(shape[0], shape[1], data))
}

/// The most a dataset may expand to in memory, as a multiple of its file's size: generous for
/// compressed chunks, and it stops a corrupt header that claims petabytes before allocating them.
const MAX_EXPANSION: u64 = 1000;

/// `ds` read as `T`s, after checking that its claimed size is possible for the file it is in.
pub(crate) fn read_bounded<T: hdf5::H5Type>(
    ds: &hdf5::Dataset,
    path: &Path,
    field: &str,
) -> Result<Vec<T>, DataError> {
    let file_len = std::fs::metadata(path)
        .map_err(|e| DataError::io(path, e))?
        .len();
    let bytes = ds
        .shape()
        .iter()
        .try_fold(std::mem::size_of::<T>() as u64, |a, &d| {
            a.checked_mul(d as u64)
        });
    let limit = file_len.max(1 << 20).saturating_mul(MAX_EXPANSION);
    match bytes {
        Some(b) if b <= limit => {}
        _ => {
            return Err(DataError::invalid(
                path,
                field,
                format!("at most {limit} bytes of data ({MAX_EXPANSION}× the file's size)"),
                format!("shape {:?}", ds.shape()),
            ))
        }
    }
    ds.read_raw::<T>()
        .map_err(|e| DataError::corrupt(path, field, e))
}

/// Reads 0/1 phase labels stored as any integer type.
pub(crate) fn read_phases(
    group: &hdf5::Group,
    name: &str,
    path: &Path,
) -> Result<Option<Vec<Phase>>, DataError> {
    let Ok(ds) = group.dataset(name) else {
        return Ok(None);
    };
    let raw = read_bounded::<i64>(&ds, path, name)?;
    raw.iter()
        .enumerate()
        .map(|(t, &v)| {
            u8::try_from(v)
                .ok()
                .and_then(|v| Phase::try_from(v).ok())
                .ok_or_else(|| {
                    DataError::invalid(
                        path,
                        format!("{name}[{t}]"),
                        "0 (precision) or 1 (casual)",
                        v,
                    )
                })
        })
        .collect::<Result<Vec<_>, _>>()
        .map(Some)
}

fn read_episode(file: &File, index: usize, path: &Path) -> Result<Episode, DataError> {
    let obs = file
        .group("observations")
        .map_err(|_| DataError::invalid(path, "observations", "a group", "missing"))?;
    let state = read_matrix(&obs, "qpos", path).map_err(|e| e.with_field("observations/qpos"))?;
    let action = read_matrix(file, "action", path)?;
    let mut extra = Vec::new();
    let mut names = obs
        .member_names()
        .map_err(|e| DataError::corrupt(path, "observations", e))?;
    names.sort();
    for name in names.iter().filter(|n| *n != "qpos" && *n != "images") {
        if obs.dataset(name).map(|d| d.ndim() == 2).unwrap_or(false) {
            extra.push(Feature {
                name: name.clone(),
                values: read_matrix(&obs, name, path)?,
            });
        }
    }
    let compressed = file
        .attr("compress")
        .and_then(|a| a.read_scalar::<bool>())
        .unwrap_or(false);
    let mut cameras = Vec::new();
    if let Ok(images) = obs.group("images") {
        let mut cams = images
            .member_names()
            .map_err(|e| DataError::corrupt(path, "observations/images", e))?;
        cams.sort();
        let lengths = if compressed {
            let ds = file.dataset("compress_len").map_err(|_| {
                DataError::invalid(
                    path,
                    "compress_len",
                    "a dataset (attr compress is true)",
                    "missing",
                )
            })?;
            let shape = ds.shape();
            if shape.len() != 2 || shape[0] != cams.len() {
                return Err(DataError::invalid(
                    path,
                    "compress_len",
                    format!("shape ({}, T)", cams.len()),
                    format!("{shape:?}"),
                ));
            }
            let raw = read_bounded::<f64>(&ds, path, "compress_len")?;
            Some((shape[1], raw))
        } else {
            None
        };
        for (ci, cam) in cams.iter().enumerate() {
            let field = format!("observations/images/{cam}");
            let ds = images
                .dataset(cam)
                .map_err(|e| DataError::corrupt(path, field.clone(), e))?;
            let shape = ds.shape();
            let (frames, height, width, source) = match (&lengths, shape.as_slice()) {
                (None, &[t, h, w, 3]) => (
                    t,
                    h,
                    w,
                    CameraSource::Hdf5Raw {
                        file: path.to_path_buf(),
                        dataset: field.clone(),
                    },
                ),
                (Some((t_len, raw)), &[t, _max]) if *t_len == t => {
                    let lens: Vec<usize> = raw[ci * t..(ci + 1) * t]
                        .iter()
                        .map(|&v| v as usize)
                        .collect();
                    let src = CameraSource::Hdf5Jpeg {
                        file: path.to_path_buf(),
                        dataset: field.clone(),
                        lengths: lens,
                    };
                    // The size is in the JPEG header: decode frame 0 once.
                    let probe = CameraStream {
                        name: cam.clone(),
                        height: 0,
                        width: 0,
                        frames: t,
                        source: src.clone(),
                        frame_map: None,
                    };
                    let (h, w) = if t > 0 {
                        probe.frame(0).map(|i| (i.height, i.width))?
                    } else {
                        (0, 0)
                    };
                    (t, h, w, src)
                }
                (None, s) => {
                    return Err(DataError::invalid(
                        path,
                        field,
                        "(T, H, W, 3) uint8 images",
                        format!("shape {s:?}"),
                    ))
                }
                (Some(_), s) => {
                    return Err(DataError::invalid(
                        path,
                        field,
                        "(T, max_len) JPEG bytes matching compress_len",
                        format!("shape {s:?}"),
                    ))
                }
            };
            if frames != action.rows {
                return Err(DataError::invalid(
                    path,
                    field,
                    format!("{} frames (as action)", action.rows),
                    frames,
                ));
            }
            cameras.push(CameraStream {
                name: cam.clone(),
                height,
                width,
                frames,
                source,
                frame_map: None,
            });
        }
    }
    let phases = read_phases(file, "phase", path)?;
    Ok(Episode {
        index,
        state,
        action,
        extra,
        cameras,
        phases,
        source: path.to_path_buf(),
        provenance: None,
    })
}

fn h5err<'a>(path: &'a Path, what: &str) -> impl Fn(hdf5::Error) -> DataError + 'a {
    let what = what.to_string();
    move |e| DataError::corrupt(path, what.clone(), e)
}

fn write_matrix(group: &hdf5::Group, name: &str, m: &Matrix, path: &Path) -> Result<(), DataError> {
    let ds = group
        .new_dataset::<f32>()
        .shape((m.rows, m.cols))
        .create(name)
        .map_err(h5err(path, name))?;
    ds.write_raw(&m.data).map_err(h5err(path, name))
}

fn write_ints(group: &hdf5::Group, name: &str, v: &[i64], path: &Path) -> Result<(), DataError> {
    let ds = group
        .new_dataset::<i64>()
        .shape(v.len())
        .create(name)
        .map_err(h5err(path, name))?;
    ds.write_raw(v).map_err(h5err(path, name))
}

/// Writes a dataset as an ACT/ALOHA folder at `out` (which must not exist), atomically.
/// Images are written raw (T, H, W, 3), frame by frame. ACT's loader reads `qvel`; a dataset
/// without one gets zeros of the state's width there.
pub fn write(ds: &Dataset, out: &Path) -> Result<PathBuf, DataError> {
    let mut w = Writer::new(out)?;
    for ep in &ds.episodes {
        w.write_episode(ds, ep)?;
    }
    w.commit()
}

/// Writes an ACT/ALOHA folder one episode at a time (so that rendered images of one episode at a
/// time sit in memory), atomically: nothing appears at the destination before [`Writer::commit`].
pub struct Writer {
    dir: AtomicDir,
    next: usize,
}

impl Writer {
    /// Starts a folder at `out` (which must not exist).
    pub fn new(out: &Path) -> Result<Self, DataError> {
        Ok(Self {
            dir: AtomicDir::new(out)?,
            next: 0,
        })
    }
    /// Appends `episode` as `episode_<n>.hdf5`; `meta` supplies fps and the sim flag.
    pub fn write_episode(&mut self, meta: &Dataset, episode: &Episode) -> Result<(), DataError> {
        write_episode(
            meta,
            episode,
            &self.dir.path().join(format!("episode_{}.hdf5", self.next)),
        )?;
        self.next += 1;
        Ok(())
    }
    /// The temporary folder (for files written next to the episodes).
    pub fn path(&self) -> &Path {
        self.dir.path()
    }
    /// Moves the folder into place.
    pub fn commit(self) -> Result<PathBuf, DataError> {
        self.dir.commit()
    }
}

fn write_episode(ds: &Dataset, ep: &Episode, path: &Path) -> Result<(), DataError> {
    let file = File::create(path).map_err(h5err(path, "HDF5 file"))?;
    let sim = ds.robot.as_deref() == Some("aloha-sim");
    file.new_attr::<bool>()
        .create("sim")
        .and_then(|a| a.write_scalar(&sim))
        .map_err(h5err(path, "attrs/sim"))?;
    file.new_attr::<f64>()
        .create("fps")
        .and_then(|a| a.write_scalar(&ds.fps))
        .map_err(h5err(path, "attrs/fps"))?;
    let obs = file
        .create_group("observations")
        .map_err(h5err(path, "observations"))?;
    write_matrix(&obs, "qpos", &ep.state, path)?;
    if !ep.extra.iter().any(|f| f.name == "qvel") {
        write_matrix(
            &obs,
            "qvel",
            &Matrix::new(ep.len(), ep.state.cols, vec![0.0; ep.len() * ep.state.cols]),
            path,
        )?;
    }
    for f in &ep.extra {
        write_matrix(&obs, &f.name, &f.values, path)?;
    }
    write_matrix(&file, "action", &ep.action, path)?;
    if let Some(p) = &ep.phases {
        let v: Vec<i64> = p.iter().map(|&x| x as i64).collect();
        write_ints(&file, "phase", &v, path)?;
    }
    if let Some(prov) = &ep.provenance {
        write_ints(
            &file,
            "source_episode",
            &vec![prov.episode as i64; ep.len()],
            path,
        )?;
        write_ints(
            &file,
            "source_observation_index",
            &prov
                .observation
                .iter()
                .map(|&v| v as i64)
                .collect::<Vec<_>>(),
            path,
        )?;
        write_ints(
            &file,
            "source_action_index",
            &prov.action.iter().map(|&v| v as i64).collect::<Vec<_>>(),
            path,
        )?;
    }
    if !ep.cameras.is_empty() {
        let images = obs
            .create_group("images")
            .map_err(h5err(path, "observations/images"))?;
        for cam in &ep.cameras {
            let name = format!("observations/images/{}", cam.name);
            let t = cam.len();
            let ds = images
                .new_dataset::<u8>()
                .shape((t, cam.height, cam.width, 3))
                .chunk((1, cam.height.max(1), cam.width.max(1), 3))
                .create(cam.name.as_str())
                .map_err(h5err(path, &name))?;
            // Blocks of frames: a video camera decodes each block in one pass.
            for k in (0..t).step_by(WRITE_BLOCK) {
                let end = (k + WRITE_BLOCK).min(t);
                let pixels = cam.read_range(k..end)?;
                let arr =
                    ndarray::Array4::from_shape_vec((end - k, cam.height, cam.width, 3), pixels)
                        .map_err(|e| {
                            DataError::invalid(
                                path,
                                name.clone(),
                                format!("{}×{} images", cam.height, cam.width),
                                e,
                            )
                        })?;
                ds.write_slice(&arr, ndarray::s![k..end, .., .., ..])
                    .map_err(h5err(path, &name))?;
            }
        }
    }
    Ok(())
}

/// Camera frames written per HDF5 slice: few enough to bound memory (64 frames of 640×480 are
/// 59 MB), many enough that a video camera is not reopened and re-sought for every frame.
const WRITE_BLOCK: usize = 64;
