//! robomimic HDF5 (`ARISE-Initiative/robomimic` docs/datasets/overview.md): one file,
//! `data/demo_<i>/{actions, states, obs/<key>}`.
//!
//! State = the low-dimensional `obs/*` keys (2-D float datasets) concatenated in name order;
//! `states` (the simulator state) is kept as the extra feature `states`; 4-D uint8 `obs/*`
//! datasets are cameras. fps = `env_args.env_kwargs.control_freq` when recorded, else 20
//! (robosuite's default control frequency).

use std::path::Path;

use hdf5::File;

use crate::act_hdf5::{read_matrix, read_phases};
use crate::camera::{CameraSource, CameraStream};
use crate::error::DataError;
use crate::{Dataset, Episode, Feature, Format, Matrix};

/// robosuite's default control frequency.
pub const DEFAULT_FPS: f64 = 20.0;

/// Reads a robomimic file.
pub fn read(path: &Path) -> Result<Dataset, DataError> {
    let file = File::open(path).map_err(|e| DataError::corrupt(path, "HDF5 file", e))?;
    let data = file
        .group("data")
        .map_err(|_| DataError::invalid(path, "data", "a group (robomimic layout)", "missing"))?;
    let env_args: Option<serde_json::Value> = data
        .attr("env_args")
        .ok()
        .and_then(|a| a.read_scalar::<hdf5::types::VarLenUnicode>().ok())
        .and_then(|s| serde_json::from_str(s.as_str()).ok());
    let fps = env_args
        .as_ref()
        .and_then(|v| v["env_kwargs"]["control_freq"].as_f64())
        .unwrap_or(DEFAULT_FPS);
    let robot = env_args
        .as_ref()
        .and_then(|v| v["env_name"].as_str())
        .map(str::to_string);
    let mut demos: Vec<(usize, String)> = data
        .member_names()
        .map_err(|e| DataError::corrupt(path, "data", e))?
        .into_iter()
        .filter_map(|n| {
            n.strip_prefix("demo_")
                .and_then(|i| i.parse().ok())
                .map(|i| (i, n.clone()))
        })
        .collect();
    demos.sort();
    if demos.is_empty() {
        return Err(DataError::invalid(
            path,
            "data/demo_*",
            "at least one demo group",
            "none",
        ));
    }
    let mut episodes = Vec::with_capacity(demos.len());
    for (index, name) in demos {
        let g = data
            .group(&name)
            .map_err(|e| DataError::corrupt(path, format!("data/{name}"), e))?;
        let field = |f: &str| format!("data/{name}/{f}");
        let action =
            read_matrix(&g, "actions", path).map_err(|e| e.with_field(&field("actions")))?;
        let obs = g
            .group("obs")
            .map_err(|_| DataError::invalid(path, field("obs"), "a group", "missing"))?;
        let mut keys = obs
            .member_names()
            .map_err(|e| DataError::corrupt(path, field("obs"), e))?;
        keys.sort();
        let (mut cols, mut parts, mut cameras) = (0, Vec::new(), Vec::new());
        for key in &keys {
            let ds = obs
                .dataset(key)
                .map_err(|e| DataError::corrupt(path, field(&format!("obs/{key}")), e))?;
            let shape = ds.shape();
            match *shape.as_slice() {
                [t, h, w, 3] => cameras.push(CameraStream {
                    name: key.clone(),
                    height: h,
                    width: w,
                    frames: t,
                    source: CameraSource::Hdf5Raw {
                        file: path.to_path_buf(),
                        dataset: field(&format!("obs/{key}")),
                    },
                    frame_map: None,
                }),
                [_, _] => {
                    let m = read_matrix(&obs, key, path)
                        .map_err(|e| e.with_field(&field(&format!("obs/{key}"))))?;
                    cols += m.cols;
                    parts.push(m);
                }
                [t] => {
                    let m = read_matrix_1d(&obs, key, t, path, &field(&format!("obs/{key}")))?;
                    cols += 1;
                    parts.push(m);
                }
                _ => {}
            }
        }
        let t = action.rows;
        let mut state = Vec::with_capacity(t * cols);
        for r in 0..t {
            for m in &parts {
                if m.rows != t {
                    return Err(DataError::invalid(
                        path,
                        field("obs"),
                        format!("{t} frames in every low-dim key (as actions)"),
                        m.rows,
                    ));
                }
                state.extend_from_slice(m.row(r));
            }
        }
        let mut extra = Vec::new();
        if g.link_exists("states") {
            extra.push(Feature {
                name: "states".into(),
                values: read_matrix(&g, "states", path)
                    .map_err(|e| e.with_field(&field("states")))?,
            });
        }
        let phases = read_phases(&g, "phase", path)?;
        episodes.push(Episode {
            index,
            state: Matrix::new(t, cols, state),
            action,
            extra,
            cameras,
            phases,
            source: path.to_path_buf(),
            provenance: None,
        });
    }
    let ds = Dataset {
        root: path.to_path_buf(),
        format: Format::Robomimic,
        fps,
        robot,
        tasks: Vec::new(),
        action_names: None,
        episodes,
    };
    ds.validate(1)?;
    Ok(ds)
}

fn read_matrix_1d(
    g: &hdf5::Group,
    key: &str,
    t: usize,
    path: &Path,
    field: &str,
) -> Result<Matrix, DataError> {
    let ds = g
        .dataset(key)
        .map_err(|e| DataError::corrupt(path, field, e))?;
    let data = crate::act_hdf5::read_bounded::<f32>(&ds, path, field)?;
    Ok(Matrix::new(t, 1, data))
}
