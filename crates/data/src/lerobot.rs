//! LeRobotDataset v3.0 (read, write) and v2.1 (read) — `shared/reference/formats.md` §2a–2b.
//!
//! v3.0: `meta/info.json`, `meta/episodes/chunk-*/file-*.parquet` (one row per episode),
//! `data/chunk-*/file-*.parquet` (frames of many episodes), `meta/tasks.parquet`,
//! `meta/stats.json`. v2.1: `meta/episodes.jsonl` and one data parquet per episode.
//! `observation.state` → state, `action` → action, other float vector features → extras, an
//! int feature `phase` → ground-truth labels; video features are recorded with their file and
//! start timestamp (frame decoding comes later; asking for a frame says so).
//! Checks: every frame's timestamp is `frame_index / fps` within 1e-4 s (LeRobot's tolerance),
//! frame indices run 0..T−1, lengths agree with the episode metadata.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{FixedSizeListBuilder, Float32Builder, ListBuilder, StringBuilder};
use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type, Int64Type};
use arrow_array::{
    Array, ArrayRef, Float32Array, Float64Array, Int64Array, RecordBatch, StringArray,
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use serde_json::{json, Value};

use crate::atomic::{write_atomic, AtomicDir};
use demospeedup_video::{EncodeOptions, VideoWriter};

use crate::camera::{CameraSource, CameraStream, LEROBOT_IMAGE_PREFIX};
use crate::error::DataError;
use crate::{Dataset, Episode, Feature, FeatureStats, Format, Matrix, Phase};

/// LeRobot's timestamp tolerance (seconds).
pub const TOLERANCE_S: f64 = 1e-4;

const DEFAULT_COLUMNS: [&str; 5] = [
    "timestamp",
    "frame_index",
    "episode_index",
    "index",
    "task_index",
];

fn read_json(path: &Path) -> Result<Value, DataError> {
    let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| DataError::corrupt(path, "JSON", e))
}

/// v3.0 or v2.1, from `meta/info.json`'s `codebase_version`.
pub fn detect_version(root: &Path) -> Result<Format, DataError> {
    let path = root.join("meta/info.json");
    let info = read_json(&path)?;
    match info["codebase_version"].as_str() {
        Some("v3.0") => Ok(Format::LerobotV30),
        Some("v2.1") => Ok(Format::LerobotV21),
        other => Err(DataError::invalid(
            &path,
            "codebase_version",
            "\"v3.0\" or \"v2.1\"",
            format!("{other:?}"),
        )),
    }
}

/// Fills `{name}` / `{name:03d}` placeholders of LeRobot's path templates.
fn format_template(template: &str, values: &[(&str, String)]) -> String {
    let mut out = String::new();
    let mut rest = template;
    while let Some(start) = rest.find('{') {
        out.push_str(&rest[..start]);
        let Some(end) = rest[start..].find('}') else {
            out.push_str(&rest[start..]);
            return out;
        };
        let spec = &rest[start + 1..start + end];
        let (name, fmt) = spec.split_once(':').unwrap_or((spec, ""));
        let value = values
            .iter()
            .find(|(k, _)| *k == name)
            .map(|(_, v)| v.clone())
            .unwrap_or_default();
        let width: usize = fmt
            .trim_end_matches('d')
            .trim_start_matches('0')
            .parse::<usize>()
            .unwrap_or(0)
            // A corrupt template's width (`{episode_index:099999999999d}`) would abort the
            // formatter; past 64 digits no real path exists, and the missing file is the error.
            .min(64);
        out.push_str(&format!("{value:0>width$}"));
        rest = &rest[start + end + 1..];
    }
    out.push_str(rest);
    out
}

fn read_parquet(path: &Path) -> Result<Vec<RecordBatch>, DataError> {
    let file = std::fs::File::open(path).map_err(|e| DataError::io(path, e))?;
    // The parquet and arrow decoders panic on some corrupt files (an RLE run past its buffer, an
    // integer width of 2^24 in the schema): contained here and reported as a corrupt file.
    crate::contain_panics(path, "parquet file", || {
        let reader = ParquetRecordBatchReaderBuilder::try_new(file)
            .and_then(|b| b.build())
            .map_err(|e| DataError::corrupt(path, "parquet file", e))?;
        reader
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| DataError::corrupt(path, "parquet data", e))
    })
}

/// A column as i64 values.
fn int_column(batch: &RecordBatch, name: &str, path: &Path) -> Result<Vec<i64>, DataError> {
    let col = batch
        .column_by_name(name)
        .ok_or_else(|| DataError::invalid(path, name, "a column", "missing"))?;
    if let Some(a) = col.as_primitive_opt::<Int64Type>() {
        return Ok(a.values().to_vec());
    }
    let cast = arrow_cast_int(col)
        .ok_or_else(|| DataError::invalid(path, name, "an integer column", col.data_type()))?;
    Ok(cast)
}

fn arrow_cast_int(col: &ArrayRef) -> Option<Vec<i64>> {
    use arrow_array::types::{Int32Type, UInt32Type, UInt64Type};
    if let Some(a) = col.as_primitive_opt::<Int32Type>() {
        return Some(a.values().iter().map(|&v| v as i64).collect());
    }
    if let Some(a) = col.as_primitive_opt::<UInt32Type>() {
        return Some(a.values().iter().map(|&v| v as i64).collect());
    }
    col.as_primitive_opt::<UInt64Type>()
        .map(|a| a.values().iter().map(|&v| v as i64).collect())
}

fn float_column(batch: &RecordBatch, name: &str, path: &Path) -> Result<Vec<f64>, DataError> {
    let col = batch
        .column_by_name(name)
        .ok_or_else(|| DataError::invalid(path, name, "a column", "missing"))?;
    if let Some(a) = col.as_primitive_opt::<Float32Type>() {
        return Ok(a.values().iter().map(|&v| v as f64).collect());
    }
    if let Some(a) = col.as_primitive_opt::<Float64Type>() {
        return Ok(a.values().to_vec());
    }
    Err(DataError::invalid(
        path,
        name,
        "a float column",
        col.data_type(),
    ))
}

/// A vector column (fixed-size or variable list of float32/float64) as a matrix of `dim` columns.
fn vector_column(
    batch: &RecordBatch,
    name: &str,
    dim: usize,
    path: &Path,
) -> Result<Matrix, DataError> {
    let col = batch
        .column_by_name(name)
        .ok_or_else(|| DataError::invalid(path, name, "a column", "missing"))?;
    let (values, lens): (ArrayRef, Vec<usize>) = match col.data_type() {
        DataType::FixedSizeList(_, n) => {
            let a = col.as_fixed_size_list();
            (
                a.values()
                    .slice(a.value_offset(0) as usize, a.len() * *n as usize),
                vec![*n as usize; a.len()],
            )
        }
        DataType::List(_) => {
            let a = col.as_list::<i32>();
            let offsets = a.value_offsets();
            let start = offsets[0] as usize;
            let end = offsets[a.len()] as usize;
            (
                a.values().slice(start, end - start),
                offsets.windows(2).map(|w| (w[1] - w[0]) as usize).collect(),
            )
        }
        DataType::Float32 | DataType::Float64 if dim == 1 => (col.clone(), vec![1; col.len()]),
        other => {
            return Err(DataError::invalid(
                path,
                name,
                format!("a list of {dim} floats per frame"),
                other,
            ))
        }
    };
    if let Some(bad) = lens.iter().position(|&l| l != dim) {
        return Err(DataError::invalid(
            path,
            name,
            format!("{dim} values per frame (info.json shape)"),
            format!("{} at row {bad}", lens[bad]),
        ));
    }
    if values.null_count() > 0 || col.null_count() > 0 {
        return Err(DataError::invalid(
            path,
            name,
            "no null values",
            format!("{} nulls", values.null_count() + col.null_count()),
        ));
    }
    let data: Vec<f32> = if let Some(a) = values.as_primitive_opt::<Float32Type>() {
        a.values().to_vec()
    } else if let Some(a) = values.as_primitive_opt::<Float64Type>() {
        a.values().iter().map(|&v| v as f32).collect()
    } else {
        return Err(DataError::invalid(
            path,
            name,
            "float32 or float64 values",
            values.data_type(),
        ));
    };
    Ok(Matrix::new(col.len(), dim, data))
}

/// What info.json says about one feature.
struct FeatureInfo {
    name: String,
    dtype: String,
    shape: Vec<usize>,
    names: Option<Vec<String>>,
}

fn features(info: &Value, path: &Path) -> Result<Vec<FeatureInfo>, DataError> {
    let obj = info["features"]
        .as_object()
        .ok_or_else(|| DataError::invalid(path, "features", "an object", "missing"))?;
    obj.iter()
        .map(|(name, f)| {
            let dtype = f["dtype"]
                .as_str()
                .ok_or_else(|| {
                    DataError::invalid(
                        path,
                        format!("features.{name}.dtype"),
                        "a string",
                        &f["dtype"],
                    )
                })?
                .to_string();
            let shape = f["shape"]
                .as_array()
                .and_then(|a| {
                    a.iter()
                        .map(|v| v.as_u64().map(|x| x as usize))
                        .collect::<Option<Vec<_>>>()
                })
                .ok_or_else(|| {
                    DataError::invalid(
                        path,
                        format!("features.{name}.shape"),
                        "a list of sizes",
                        &f["shape"],
                    )
                })?;
            // A list, or (LeRobot v2.0's ALOHA sets) an object holding one list: {"motors": […]}.
            let list = f["names"].as_array().or_else(|| {
                let o = f["names"].as_object()?;
                (o.len() == 1).then(|| o.values().next()?.as_array())?
            });
            let names = list.map(|a| {
                a.iter()
                    .filter_map(|v| v.as_str().map(str::to_string))
                    .collect()
            });
            Ok(FeatureInfo {
                name: name.clone(),
                dtype,
                shape,
                names,
            })
        })
        .collect()
}

/// One episode's row of the episode metadata.
struct EpisodeMeta {
    index: usize,
    length: usize,
    data_file: PathBuf,
    videos: BTreeMap<String, (PathBuf, f64)>,
    tasks: Vec<String>,
}

/// Reads a LeRobot v3.0 or v2.1 dataset.
pub fn read(root: &Path) -> Result<Dataset, DataError> {
    let info_path = root.join("meta/info.json");
    let info = read_json(&info_path)?;
    let version = detect_version(root)?;
    let fps = info["fps"]
        .as_f64()
        .filter(|f| *f > 0.0)
        .ok_or_else(|| DataError::invalid(&info_path, "fps", "a positive number", &info["fps"]))?;
    let feats = features(&info, &info_path)?;
    for required in ["observation.state", "action"] {
        if !feats.iter().any(|f| f.name == required) {
            return Err(DataError::invalid(
                &info_path,
                format!("features.{required}"),
                "a feature",
                "missing",
            ));
        }
    }
    let video_keys: Vec<&FeatureInfo> = feats
        .iter()
        .filter(|f| f.dtype == "video" || f.dtype == "image")
        .collect();
    let metas = match version {
        Format::LerobotV30 => episodes_v30(root, &info, &video_keys)?,
        _ => episodes_v21(root, &info, &video_keys)?,
    };
    let dim = |name: &str| {
        feats
            .iter()
            .find(|f| f.name == name)
            .map_or(0, |f| f.shape.iter().product())
    };
    let extras: Vec<&FeatureInfo> = feats
        .iter()
        .filter(|f| {
            !DEFAULT_COLUMNS.contains(&f.name.as_str())
                && f.name != "observation.state"
                && f.name != "action"
                && f.name != "phase"
                && (f.dtype == "float32" || f.dtype == "float64")
        })
        .collect();
    let has_phase = feats.iter().any(|f| f.name == "phase");
    // Group frames by data file, reading each file once.
    let mut by_file: BTreeMap<PathBuf, Vec<usize>> = BTreeMap::new();
    for (i, m) in metas.iter().enumerate() {
        by_file.entry(m.data_file.clone()).or_default().push(i);
    }
    let mut episodes: Vec<Option<Episode>> = (0..metas.len()).map(|_| None).collect();
    for (file, members) in by_file {
        let batches = read_parquet(&file)?;
        let (mut eps, mut frames, mut ts) = (Vec::new(), Vec::new(), Vec::new());
        let mut state_parts = Vec::new();
        let mut action_parts = Vec::new();
        let mut extra_parts: Vec<Vec<Matrix>> = vec![Vec::new(); extras.len()];
        let mut phase_vals = Vec::new();
        for b in &batches {
            eps.extend(int_column(b, "episode_index", &file)?);
            frames.extend(int_column(b, "frame_index", &file)?);
            ts.extend(float_column(b, "timestamp", &file)?);
            state_parts.push(vector_column(
                b,
                "observation.state",
                dim("observation.state"),
                &file,
            )?);
            action_parts.push(vector_column(b, "action", dim("action"), &file)?);
            for (k, f) in extras.iter().enumerate() {
                extra_parts[k].push(vector_column(b, &f.name, f.shape.iter().product(), &file)?);
            }
            if has_phase {
                phase_vals.extend(int_column(b, "phase", &file)?);
            }
        }
        let state = concat(state_parts, dim("observation.state"));
        let action = concat(action_parts, dim("action"));
        let extra_all: Vec<Matrix> = extra_parts
            .into_iter()
            .zip(&extras)
            .map(|(p, f)| concat(p, f.shape.iter().product()))
            .collect();
        for &mi in &members {
            let meta = &metas[mi];
            let rows: Vec<usize> = (0..eps.len())
                .filter(|&r| eps[r] == meta.index as i64)
                .collect();
            if rows.len() != meta.length {
                return Err(DataError::invalid(
                    &file,
                    "episode_index",
                    format!(
                        "{} frames of episode {} (episode metadata length)",
                        meta.length, meta.index
                    ),
                    rows.len(),
                ));
            }
            for (k, &r) in rows.iter().enumerate() {
                if frames[r] != k as i64 {
                    return Err(DataError::invalid(
                        &file,
                        "frame_index",
                        format!("{k} at frame {k} of episode {}", meta.index),
                        frames[r],
                    ));
                }
                let want = k as f64 / fps;
                if (ts[r] - want).abs() > TOLERANCE_S {
                    return Err(DataError::invalid(
                        &file,
                        "timestamp",
                        format!(
                            "{want:.6} s (frame {k} of episode {} at {fps} fps, ±{TOLERANCE_S} s)",
                            meta.index
                        ),
                        format!("{:.6} s", ts[r]),
                    ));
                }
            }
            let phases = if has_phase {
                Some(
                    rows.iter()
                        .map(|&r| {
                            u8::try_from(phase_vals[r])
                                .ok()
                                .and_then(|v| Phase::try_from(v).ok())
                                .ok_or_else(|| {
                                    DataError::invalid(&file, "phase", "0 or 1", phase_vals[r])
                                })
                        })
                        .collect::<Result<Vec<_>, _>>()?,
                )
            } else {
                None
            };
            let cameras = video_keys
                .iter()
                .map(|f| {
                    let (file, from) = meta.videos.get(&f.name).cloned().unwrap_or_default();
                    let (h, w) = image_size(f);
                    CameraStream {
                        name: f.name.clone(),
                        height: h,
                        width: w,
                        frames: meta.length,
                        source: CameraSource::Video {
                            file,
                            from_timestamp: from,
                            fps,
                            episode: meta.index,
                        },
                        frame_map: None,
                    }
                })
                .collect();
            episodes[mi] = Some(Episode {
                index: meta.index,
                state: state.select_rows(&rows),
                action: action.select_rows(&rows),
                extra: extras
                    .iter()
                    .zip(&extra_all)
                    .map(|(f, m)| Feature {
                        name: f.name.clone(),
                        values: m.select_rows(&rows),
                    })
                    .collect(),
                cameras,
                phases,
                source: file.clone(),
                provenance: None,
            });
        }
    }
    let mut tasks: Vec<String> = Vec::new();
    for m in &metas {
        for t in &m.tasks {
            if !tasks.contains(t) {
                tasks.push(t.clone());
            }
        }
    }
    let ds = Dataset {
        root: root.to_path_buf(),
        format: version,
        fps,
        robot: info["robot_type"].as_str().map(str::to_string),
        tasks,
        action_names: feats
            .iter()
            .find(|f| f.name == "action")
            .and_then(|f| f.names.clone()),
        episodes: episodes.into_iter().flatten().collect(),
    };
    ds.validate(1)?;
    Ok(ds)
}

fn image_size(f: &FeatureInfo) -> (usize, usize) {
    let pos = |n: &str| {
        f.names
            .as_ref()
            .and_then(|names| names.iter().position(|x| x == n))
    };
    match (pos("height"), pos("width")) {
        (Some(h), Some(w)) if h < f.shape.len() && w < f.shape.len() => (f.shape[h], f.shape[w]),
        _ => (
            f.shape.first().copied().unwrap_or(0),
            f.shape.get(1).copied().unwrap_or(0),
        ),
    }
}

fn concat(parts: Vec<Matrix>, cols: usize) -> Matrix {
    let rows = parts.iter().map(|m| m.rows).sum();
    let mut data = Vec::with_capacity(rows * cols);
    for m in parts {
        data.extend(m.data);
    }
    Matrix::new(rows, cols, data)
}

/// info.json's `data_path` (required) and `video_path` (absent without videos) templates.
fn path_templates<'a>(root: &Path, info: &'a Value) -> Result<(&'a str, &'a str), DataError> {
    let data_tpl = info["data_path"].as_str().ok_or_else(|| {
        DataError::invalid(
            &root.join("meta/info.json"),
            "data_path",
            "a path template",
            "missing",
        )
    })?;
    Ok((data_tpl, info["video_path"].as_str().unwrap_or("")))
}

fn episodes_v30(
    root: &Path,
    info: &Value,
    videos: &[&FeatureInfo],
) -> Result<Vec<EpisodeMeta>, DataError> {
    let (data_tpl, video_tpl) = path_templates(root, info)?;
    let dir = root.join("meta/episodes");
    let mut files = Vec::new();
    collect_parquet(&dir, &mut files)?;
    files.sort();
    if files.is_empty() {
        return Err(DataError::invalid(
            &dir,
            "meta/episodes",
            "chunk-*/file-*.parquet files",
            "none",
        ));
    }
    let mut out = Vec::new();
    for f in files {
        for b in read_parquet(&f)? {
            let idx = int_column(&b, "episode_index", &f)?;
            let len = int_column(&b, "length", &f)?;
            let chunk = int_column(&b, "data/chunk_index", &f)?;
            let file_i = int_column(&b, "data/file_index", &f)?;
            let tasks_col = b.column_by_name("tasks");
            for r in 0..b.num_rows() {
                let data_file = root.join(format_template(
                    data_tpl,
                    &[
                        ("chunk_index", chunk[r].to_string()),
                        ("file_index", file_i[r].to_string()),
                    ],
                ));
                let mut vids = BTreeMap::new();
                for v in videos {
                    let c = int_column(&b, &format!("videos/{}/chunk_index", v.name), &f)
                        .unwrap_or_else(|_| vec![0; b.num_rows()]);
                    let fi = int_column(&b, &format!("videos/{}/file_index", v.name), &f)
                        .unwrap_or_else(|_| vec![0; b.num_rows()]);
                    let from = float_column(&b, &format!("videos/{}/from_timestamp", v.name), &f)
                        .unwrap_or_else(|_| vec![0.0; b.num_rows()]);
                    let p = root.join(format_template(
                        video_tpl,
                        &[
                            ("video_key", v.name.clone()),
                            ("chunk_index", c[r].to_string()),
                            ("file_index", fi[r].to_string()),
                        ],
                    ));
                    vids.insert(v.name.clone(), (p, from[r]));
                }
                let tasks = tasks_col.and_then(|c| c.as_list_opt::<i32>()).map(|l| {
                    let v = l.value(r);
                    v.as_any()
                        .downcast_ref::<StringArray>()
                        .map(|s| s.iter().flatten().map(str::to_string).collect())
                        .unwrap_or_default()
                });
                out.push(EpisodeMeta {
                    index: idx[r] as usize,
                    length: len[r] as usize,
                    data_file,
                    videos: vids,
                    tasks: tasks.unwrap_or_default(),
                });
            }
        }
    }
    out.sort_by_key(|m| m.index);
    Ok(out)
}

fn collect_parquet(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), DataError> {
    if !dir.is_dir() {
        return Ok(());
    }
    for entry in std::fs::read_dir(dir).map_err(|e| DataError::io(dir, e))? {
        let p = entry.map_err(|e| DataError::io(dir, e))?.path();
        if p.is_dir() {
            collect_parquet(&p, out)?;
        } else if p.extension().is_some_and(|e| e == "parquet") {
            out.push(p);
        }
    }
    Ok(())
}

fn episodes_v21(
    root: &Path,
    info: &Value,
    videos: &[&FeatureInfo],
) -> Result<Vec<EpisodeMeta>, DataError> {
    let (data_tpl, video_tpl) = path_templates(root, info)?;
    let chunks_size = info["chunks_size"].as_u64().unwrap_or(1000).max(1) as usize;
    let path = root.join("meta/episodes.jsonl");
    let text = std::fs::read_to_string(&path).map_err(|e| DataError::io(&path, e))?;
    let mut out = Vec::new();
    for (line_no, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let v: Value = serde_json::from_str(line)
            .map_err(|e| DataError::corrupt(&path, format!("line {}", line_no + 1), e))?;
        let index = v["episode_index"].as_u64().ok_or_else(|| {
            DataError::invalid(
                &path,
                format!("line {}: episode_index", line_no + 1),
                "an integer",
                &v["episode_index"],
            )
        })? as usize;
        let length = v["length"].as_u64().ok_or_else(|| {
            DataError::invalid(
                &path,
                format!("line {}: length", line_no + 1),
                "an integer",
                &v["length"],
            )
        })? as usize;
        let vals = [
            ("episode_chunk", (index / chunks_size).to_string()),
            ("episode_index", index.to_string()),
        ];
        let data_file = root.join(format_template(data_tpl, &vals));
        let vids = videos
            .iter()
            .map(|f| {
                let mut vv = vals.to_vec();
                vv.push(("video_key", f.name.clone()));
                (
                    f.name.clone(),
                    (root.join(format_template(video_tpl, &vv)), 0.0),
                )
            })
            .collect();
        let tasks = v["tasks"]
            .as_array()
            .map(|a| {
                a.iter()
                    .filter_map(|t| t.as_str().map(str::to_string))
                    .collect()
            })
            .unwrap_or_default();
        out.push(EpisodeMeta {
            index,
            length,
            data_file,
            videos: vids,
            tasks,
        });
    }
    out.sort_by_key(|m| m.index);
    Ok(out)
}

fn vector_array(m: &Matrix) -> ArrayRef {
    let mut b = FixedSizeListBuilder::with_capacity(
        Float32Builder::with_capacity(m.data.len()),
        m.cols as i32,
        m.rows,
    );
    for r in 0..m.rows {
        b.values().append_slice(m.row(r));
        b.append(true);
    }
    Arc::new(b.finish())
}

fn list_f64(rows: &[Vec<f64>]) -> ArrayRef {
    let mut b = ListBuilder::new(arrow_array::builder::Float64Builder::new());
    for r in rows {
        b.values().append_slice(r);
        b.append(true);
    }
    Arc::new(b.finish())
}

fn write_parquet(
    path: &Path,
    batch: &RecordBatch,
    pandas_index: Option<&str>,
) -> Result<(), DataError> {
    let mut schema = (*batch.schema()).clone();
    if let Some(idx) = pandas_index {
        // pandas reads this metadata and restores `idx` as the DataFrame index (LeRobot's tasks table).
        let columns: Vec<Value> = schema.fields().iter().map(|f| json!({"name": f.name(), "field_name": f.name(), "pandas_type": if f.data_type() == &DataType::Utf8 { "unicode" } else { "int64" }, "numpy_type": if f.data_type() == &DataType::Utf8 { "object" } else { "int64" }, "metadata": null})).collect();
        let meta = json!({"index_columns": [idx], "column_indexes": [], "columns": columns, "creator": {"library": "demospeedup"}, "pandas_version": "2.2.0"});
        schema.metadata.insert("pandas".into(), meta.to_string());
    }
    let batch = batch
        .clone()
        .with_schema(Arc::new(schema.clone()))
        .map_err(|e| DataError::corrupt(path, "parquet schema", e))?;
    let mut bytes = Vec::new();
    let mut w = ArrowWriter::try_new(&mut bytes, Arc::new(schema), None)
        .map_err(|e| DataError::corrupt(path, "parquet writer", e))?;
    w.write(&batch)
        .map_err(|e| DataError::corrupt(path, "parquet write", e))?;
    w.close()
        .map_err(|e| DataError::corrupt(path, "parquet footer", e))?;
    write_atomic(path, &bytes)
}

fn batch(path: &Path, cols: Vec<(&str, ArrayRef)>) -> Result<RecordBatch, DataError> {
    let fields: Vec<Field> = cols
        .iter()
        .map(|(n, a)| Field::new(*n, a.data_type().clone(), false))
        .collect();
    RecordBatch::try_new(
        Arc::new(Schema::new(fields)),
        cols.into_iter().map(|(_, a)| a).collect(),
    )
    .map_err(|e| DataError::corrupt(path, "record batch", e))
}

/// One per-episode statistic as a list column of `meta/episodes`.
type StatColumn = fn(&FeatureStats) -> Vec<f64>;

fn stats_json(s: &FeatureStats) -> Value {
    json!({"mean": s.mean, "std": s.std_raw, "min": s.min, "max": s.max, "count": [s.count]})
}

fn feature_json(dim: usize, dtype: &str, names: Option<Vec<String>>) -> Value {
    json!({"dtype": dtype, "shape": [dim], "names": names})
}

/// What the LeRobot writer does with camera streams.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cameras {
    /// Leave them out (a state-only dataset).
    Drop,
    /// Encode each camera as one mp4 holding every episode, as LeRobot v3.0 stores them.
    Encode(EncodeOptions),
}

/// LeRobot's feature key for a camera: `top` becomes `observation.images.top`.
pub fn camera_key(name: &str) -> String {
    if name.starts_with(LEROBOT_IMAGE_PREFIX) {
        name.to_string()
    } else {
        format!("{LEROBOT_IMAGE_PREFIX}{name}")
    }
}

/// One camera's video written: its key, size and per-episode time span.
struct WrittenVideo {
    key: String,
    height: usize,
    width: usize,
    /// `(from_timestamp, to_timestamp)` of each episode inside the file.
    spans: Vec<(f64, f64)>,
    /// Per-channel stats over every frame, pixels scaled to [0, 1] (LeRobot's image stats).
    stats: Value,
}

/// Encodes camera `c` of every episode into one mp4 (episodes back to back, frame j of the file
/// at j / fps), decoding one episode at a time.
fn write_camera_video(
    ds: &Dataset,
    c: usize,
    root: &Path,
    opts: EncodeOptions,
) -> Result<WrittenVideo, DataError> {
    let first = &ds.episodes[0].cameras[c];
    let key = camera_key(&first.name);
    let (h, w) = (first.height, first.width);
    let rel = format!("videos/{key}/chunk-000/file-000.mp4");
    let file = root.join(&rel);
    std::fs::create_dir_all(file.parent().expect("has a parent"))
        .map_err(|e| DataError::io(&file, e))?;
    let venc = |e: demospeedup_video::VideoError| {
        DataError::corrupt(&file, format!("encoding camera `{key}`"), e)
    };
    let mut writer = VideoWriter::create(&file, w, h, ds.fps.round() as u32, opts).map_err(venc)?;
    let (mut sum, mut sq, mut lo, mut hi) = ([0f64; 3], [0f64; 3], [255u8; 3], [0u8; 3]);
    let mut spans = Vec::with_capacity(ds.episodes.len());
    let mut at = 0usize;
    for e in &ds.episodes {
        let cam = e
            .cameras
            .get(c)
            .filter(|s| s.name == first.name)
            .ok_or_else(|| {
                DataError::invalid(
                    &e.source,
                    "cameras",
                    format!("camera `{}` like the first episode", first.name),
                    "none",
                )
            })?;
        if (cam.height, cam.width) != (h, w) {
            return Err(DataError::invalid(
                &e.source,
                format!("camera `{}`", cam.name),
                format!("{h}×{w} images like the first episode's"),
                format!("{}×{}", cam.height, cam.width),
            ));
        }
        let pixels = cam.read_all()?;
        for frame in pixels.chunks_exact(h * w * 3) {
            for px in frame.chunks_exact(3) {
                for ch in 0..3 {
                    let v = px[ch];
                    sum[ch] += v as f64;
                    sq[ch] += (v as f64) * (v as f64);
                    lo[ch] = lo[ch].min(v);
                    hi[ch] = hi[ch].max(v);
                }
            }
            writer.push(frame).map_err(venc)?;
        }
        spans.push((at as f64 / ds.fps, (at + e.len()) as f64 / ds.fps));
        at += e.len();
    }
    writer.finish().map_err(venc)?;
    let n = (at * h * w) as f64;
    let chan = |f: &dyn Fn(usize) -> f64| json!((0..3).map(|ch| [[f(ch)]]).collect::<Vec<_>>());
    let stats = json!({
        "mean": chan(&|ch| sum[ch] / n / 255.0),
        "std": chan(&|ch| ((sq[ch] / n - (sum[ch] / n).powi(2)).max(0.0)).sqrt() / 255.0),
        "min": chan(&|ch| lo[ch] as f64 / 255.0),
        "max": chan(&|ch| hi[ch] as f64 / 255.0),
        "count": [at],
    });
    Ok(WrittenVideo {
        key,
        height: h,
        width: w,
        spans,
        stats,
    })
}

/// Writes a LeRobot v3.0 dataset at `out` (which must not exist), atomically: one data file, one
/// episodes file, tasks, stats, info, and with [`Cameras::Encode`] one mp4 per camera (the
/// frames each position shows, re-encoded; `meta/info.json` video features as LeRobot writes
/// them).
pub fn write_v30(ds: &Dataset, out: &Path, cameras: Cameras) -> Result<PathBuf, DataError> {
    let dir = AtomicDir::new(out)?;
    let root = dir.path();
    let videos: Vec<WrittenVideo> = match (cameras, ds.episodes.first()) {
        (Cameras::Encode(opts), Some(e)) => (0..e.cameras.len())
            .map(|c| write_camera_video(ds, c, root, opts))
            .collect::<Result<_, _>>()?,
        _ => Vec::new(),
    };
    let data_rel = "data/chunk-000/file-000.parquet";
    let data_path = root.join(data_rel);
    let total: usize = ds.total_frames();
    let cat = |f: &dyn Fn(&Episode) -> &Matrix| {
        concat(
            ds.episodes.iter().map(|e| f(e).clone()).collect(),
            ds.episodes.first().map_or(0, |e| f(e).cols),
        )
    };
    let state = cat(&|e| &e.state);
    let action = cat(&|e| &e.action);
    let (mut ts, mut frame, mut epi, mut index) = (
        Vec::with_capacity(total),
        Vec::with_capacity(total),
        Vec::with_capacity(total),
        Vec::with_capacity(total),
    );
    let mut g = 0i64;
    for (i, e) in ds.episodes.iter().enumerate() {
        for k in 0..e.len() {
            ts.push((k as f64 / ds.fps) as f32);
            frame.push(k as i64);
            epi.push(i as i64);
            index.push(g);
            g += 1;
        }
    }
    let mut cols: Vec<(String, ArrayRef)> = vec![
        ("observation.state".into(), vector_array(&state)),
        ("action".into(), vector_array(&action)),
    ];
    let first = ds.episodes.first();
    for (k, f) in first
        .map(|e| e.extra.as_slice())
        .unwrap_or(&[])
        .iter()
        .enumerate()
    {
        let m = concat(
            ds.episodes
                .iter()
                .map(|e| e.extra[k].values.clone())
                .collect(),
            f.values.cols,
        );
        cols.push((f.name.clone(), vector_array(&m)));
    }
    let with_phase = ds.episodes.iter().all(|e| e.phases.is_some()) && !ds.episodes.is_empty();
    if with_phase {
        let v: Vec<i64> = ds
            .episodes
            .iter()
            .flat_map(|e| e.phases.iter().flatten().map(|&p| p as i64))
            .collect();
        cols.push(("phase".into(), Arc::new(Int64Array::from(v))));
    }
    let with_prov = ds.episodes.iter().all(|e| e.provenance.is_some()) && !ds.episodes.is_empty();
    if with_prov {
        let mut se = Vec::new();
        let mut so = Vec::new();
        let mut sa = Vec::new();
        for e in &ds.episodes {
            if let Some(p) = &e.provenance {
                se.extend(std::iter::repeat_n(p.episode as i64, e.len()));
                so.extend(p.observation.iter().map(|&v| v as i64));
                sa.extend(p.action.iter().map(|&v| v as i64));
            }
        }
        cols.push((
            "source.episode_index".into(),
            Arc::new(Int64Array::from(se)),
        ));
        cols.push((
            "source.observation_index".into(),
            Arc::new(Int64Array::from(so)),
        ));
        cols.push(("source.action_index".into(), Arc::new(Int64Array::from(sa))));
    }
    cols.push(("timestamp".into(), Arc::new(Float32Array::from(ts))));
    cols.push(("frame_index".into(), Arc::new(Int64Array::from(frame))));
    cols.push(("episode_index".into(), Arc::new(Int64Array::from(epi))));
    cols.push(("index".into(), Arc::new(Int64Array::from(index))));
    cols.push((
        "task_index".into(),
        Arc::new(Int64Array::from(vec![0i64; total])),
    ));
    write_parquet(
        &data_path,
        &batch(
            &data_path,
            cols.iter().map(|(n, a)| (n.as_str(), a.clone())).collect(),
        )?,
        None,
    )?;

    // Episode metadata with per-episode stats.
    let task = ds
        .tasks
        .first()
        .cloned()
        .unwrap_or_else(|| "demonstration".to_string());
    let n = ds.episodes.len();
    let lengths: Vec<i64> = ds.episodes.iter().map(|e| e.len() as i64).collect();
    let mut from = Vec::with_capacity(n);
    let mut acc = 0i64;
    for l in &lengths {
        from.push(acc);
        acc += l;
    }
    let to: Vec<i64> = from.iter().zip(&lengths).map(|(f, l)| f + l).collect();
    let mut tasks_b = ListBuilder::new(StringBuilder::new());
    for _ in 0..n {
        tasks_b.values().append_value(&task);
        tasks_b.append(true);
    }
    let zeros = || -> ArrayRef { Arc::new(Int64Array::from(vec![0i64; n])) };
    let mut ep_cols: Vec<(String, ArrayRef)> = vec![
        (
            "episode_index".into(),
            Arc::new(Int64Array::from((0..n as i64).collect::<Vec<_>>())),
        ),
        ("tasks".into(), Arc::new(tasks_b.finish())),
        ("length".into(), Arc::new(Int64Array::from(lengths.clone()))),
        ("data/chunk_index".into(), zeros()),
        ("data/file_index".into(), zeros()),
        (
            "dataset_from_index".into(),
            Arc::new(Int64Array::from(from)),
        ),
        ("dataset_to_index".into(), Arc::new(Int64Array::from(to))),
        ("meta/episodes/chunk_index".into(), zeros()),
        ("meta/episodes/file_index".into(), zeros()),
    ];
    for v in &videos {
        let k = &v.key;
        ep_cols.push((format!("videos/{k}/chunk_index"), zeros()));
        ep_cols.push((format!("videos/{k}/file_index"), zeros()));
        for (end, pick) in [("from", 0usize), ("to", 1)] {
            let t: Vec<f64> = v
                .spans
                .iter()
                .map(|s| if pick == 0 { s.0 } else { s.1 })
                .collect();
            ep_cols.push((
                format!("videos/{k}/{end}_timestamp"),
                Arc::new(Float64Array::from(t)),
            ));
        }
    }
    for (name, get) in [
        (
            "observation.state",
            (|e: &Episode| &e.state) as fn(&Episode) -> &Matrix,
        ),
        ("action", |e: &Episode| &e.action),
    ] {
        let per: Vec<FeatureStats> = ds
            .episodes
            .iter()
            .map(|e| FeatureStats::compute([get(e)]))
            .collect();
        let columns: [(&str, StatColumn); 5] = [
            ("mean", |s| s.mean.clone()),
            ("std", |s| s.std_raw.clone()),
            ("min", |s| s.min.clone()),
            ("max", |s| s.max.clone()),
            ("count", |s| vec![s.count as f64]),
        ];
        for (stat, value) in columns {
            ep_cols.push((
                format!("stats/{name}/{stat}"),
                list_f64(&per.iter().map(value).collect::<Vec<_>>()),
            ));
        }
    }
    let ep_path = root.join("meta/episodes/chunk-000/file-000.parquet");
    write_parquet(
        &ep_path,
        &batch(
            &ep_path,
            ep_cols
                .iter()
                .map(|(n, a)| (n.as_str(), a.clone()))
                .collect(),
        )?,
        None,
    )?;

    let tasks_path = root.join("meta/tasks.parquet");
    let tb = batch(
        &tasks_path,
        vec![
            (
                "task_index",
                Arc::new(Int64Array::from(vec![0i64])) as ArrayRef,
            ),
            ("task", Arc::new(StringArray::from(vec![task.clone()]))),
        ],
    )?;
    write_parquet(&tasks_path, &tb, Some("task"))?;

    let stats = ds.stats();
    let mut stats_v =
        json!({"observation.state": stats_json(&stats.state), "action": stats_json(&stats.action)});
    for v in &videos {
        stats_v[&v.key] = v.stats.clone();
    }
    let stats_path = root.join("meta/stats.json");
    write_atomic(
        &stats_path,
        serde_json::to_string_pretty(&stats_v)
            .unwrap_or_default()
            .as_bytes(),
    )?;

    let mut feats = serde_json::Map::new();
    feats.insert(
        "observation.state".into(),
        feature_json(ds.state_dim(), "float32", None),
    );
    feats.insert(
        "action".into(),
        feature_json(ds.action_dim(), "float32", ds.action_names.clone()),
    );
    for f in first.map(|e| e.extra.as_slice()).unwrap_or(&[]) {
        feats.insert(f.name.clone(), feature_json(f.values.cols, "float32", None));
    }
    if with_phase {
        feats.insert("phase".into(), feature_json(1, "int64", None));
    }
    if with_prov {
        for k in [
            "source.episode_index",
            "source.observation_index",
            "source.action_index",
        ] {
            feats.insert(k.into(), feature_json(1, "int64", None));
        }
    }
    let codec = match cameras {
        Cameras::Encode(o) => o.codec.name(),
        Cameras::Drop => "",
    };
    for v in &videos {
        feats.insert(
            v.key.clone(),
            json!({
                "dtype": "video",
                "shape": [v.height, v.width, 3],
                "names": ["height", "width", "channels"],
                "info": {
                    "video.height": v.height,
                    "video.width": v.width,
                    "video.codec": codec,
                    "video.pix_fmt": "yuv420p",
                    "video.is_depth_map": false,
                    "video.fps": ds.fps.round() as i64,
                    "video.channels": 3,
                    "has_audio": false,
                },
            }),
        );
    }
    feats.insert("timestamp".into(), feature_json(1, "float32", None));
    for k in ["frame_index", "episode_index", "index", "task_index"] {
        feats.insert(k.into(), feature_json(1, "int64", None));
    }
    let info = json!({
        "codebase_version": "v3.0",
        "robot_type": ds.robot,
        "total_episodes": n,
        "total_frames": total,
        "total_tasks": 1,
        "chunks_size": 1000,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "fps": ds.fps.round() as i64,
        "splits": {"train": format!("0:{n}")},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": if videos.is_empty() { Value::Null } else { json!("videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4") },
        "features": feats,
    });
    write_atomic(
        &root.join("meta/info.json"),
        serde_json::to_string_pretty(&info)
            .unwrap_or_default()
            .as_bytes(),
    )?;
    dir.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn templates() {
        assert_eq!(
            format_template(
                "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
                &[("chunk_index", "1".into()), ("file_index", "12".into())]
            ),
            "data/chunk-001/file-012.parquet"
        );
        assert_eq!(
            format_template(
                "videos/{video_key}/e_{episode_index:06d}.mp4",
                &[("video_key", "top".into()), ("episode_index", "7".into())]
            ),
            "videos/top/e_000007.mp4"
        );
    }
}
