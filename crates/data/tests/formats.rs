//! Readers against fixtures written by the reference libraries (h5py, pyarrow; see
//! scripts/make_fixtures.py), writer round trips, validation errors, and the accelerated export.

use std::path::{Path, PathBuf};

use demospeedup_core::{Phase, PlanConfig, Walk};
use demospeedup_data::{act_hdf5, export, lerobot, read_any, robomimic, Format, Matrix};
use serde_json::Value;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures")
}

fn expected(name: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(fixtures().join(name)).unwrap()).unwrap()
}

fn sum(m: &Matrix) -> f64 {
    m.data.iter().map(|&v| v as f64).sum()
}

/// Hash of every file under a folder, to prove readers leave sources untouched.
fn tree_digest(p: &Path) -> Vec<(PathBuf, u64, Vec<u8>)> {
    let mut out = Vec::new();
    if p.is_file() {
        let bytes = std::fs::read(p).unwrap();
        out.push((p.to_path_buf(), bytes.len() as u64, bytes));
        return out;
    }
    let mut entries: Vec<_> = std::fs::read_dir(p)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for e in entries {
        out.extend(tree_digest(&e));
    }
    out
}

#[test]
fn reads_act_hdf5_written_by_h5py() {
    let dir = fixtures().join("act_hdf5");
    let before = tree_digest(&dir);
    let ds = read_any(&dir).unwrap();
    assert_eq!(ds.format, Format::ActHdf5);
    assert_eq!(ds.fps, 50.0);
    assert_eq!(ds.robot.as_deref(), Some("aloha-sim"));
    assert_eq!(
        ds.episodes.iter().map(|e| e.len()).collect::<Vec<_>>(),
        vec![12, 15]
    );
    assert_eq!((ds.state_dim(), ds.action_dim()), (14, 14));
    // ALOHA's layout: each arm's 6 joints, then its gripper.
    assert_eq!(ds.gripper_dims(), Some(vec![6, 13]));
    let exp = expected("act_hdf5_expected.json");
    for (i, ep) in ds.episodes.iter().enumerate() {
        let e = &exp[format!("episode_{i}")];
        assert_eq!(ep.state.data[0] as f64, e["qpos_00"].as_f64().unwrap());
        assert!((sum(&ep.action) - e["action_sum"].as_f64().unwrap()).abs() < 1e-3);
        assert_eq!(ep.extra[0].name, "qvel");
        let img = ep.cameras[0].frame(3).unwrap();
        assert_eq!((img.height, img.width), (6, 8));
        assert_eq!(
            img.data[(2 * 8 + 1) * 3] as i64,
            e["top_pixel_3_2_1_0"].as_i64().unwrap()
        );
    }
    assert!(ds.episodes[0].cameras[0].frame(12).is_err());
    assert_eq!(tree_digest(&dir), before, "reading changed the source");
}

#[test]
fn reads_compressed_jpeg_variant() {
    let ds = read_any(&fixtures().join("act_hdf5_compressed")).unwrap();
    let ep = &ds.episodes[0];
    let img = ep.cameras[0].frame(4).unwrap();
    let want: Vec<u8> = expected("act_hdf5_expected.json")["compressed_episode_0"]["top_frame_4"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|row| {
            row.as_array().unwrap().iter().flat_map(|px| {
                px.as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_u64().unwrap() as u8)
            })
        })
        .collect();
    assert_eq!(img.data.len(), want.len());
    // Two JPEG decoders (PIL's libjpeg and ours) may round the IDCT differently by a level or two.
    let max_diff = img
        .data
        .iter()
        .zip(&want)
        .map(|(a, b)| a.abs_diff(*b))
        .max()
        .unwrap();
    assert!(max_diff <= 4, "decoded pixels differ by {max_diff}");
}

#[test]
fn reads_robomimic() {
    let path = fixtures().join("robomimic.hdf5");
    let ds = robomimic::read(&path).unwrap();
    assert_eq!(ds.fps, 20.0);
    assert_eq!(ds.robot.as_deref(), Some("Lift"));
    assert_eq!(ds.episodes.len(), 2);
    let exp = expected("robomimic_expected.json");
    let ep = &ds.episodes[0];
    assert_eq!(ep.state.cols, 5);
    let want: Vec<f64> = exp["demo_0"]["eef_0"]
        .as_array()
        .unwrap()
        .iter()
        .chain(exp["demo_0"]["grip_0"].as_array().unwrap())
        .map(|v| v.as_f64().unwrap())
        .collect();
    for (g, w) in ep.state.row(0).iter().zip(&want) {
        assert!((*g as f64 - w).abs() < 1e-6);
    }
    assert!((sum(&ep.action) - exp["demo_0"]["action_sum"].as_f64().unwrap()).abs() < 1e-4);
    assert_eq!(ep.cameras[0].name, "agentview_image");
    assert_eq!(ep.extra[0].name, "states");
    // robomimic's controllers put the gripper command last.
    assert_eq!(ds.gripper_dims(), Some(vec![ds.action_dim() - 1]));
}

#[test]
fn reads_lerobot_v30_and_v21() {
    let ds = lerobot::read(&fixtures().join("lerobot_v30")).unwrap();
    assert_eq!(ds.format, Format::LerobotV30);
    assert_eq!(
        ds.episodes.iter().map(|e| e.len()).collect::<Vec<_>>(),
        vec![7, 9]
    );
    assert_eq!(ds.tasks, vec!["transfer the cube".to_string()]);
    let exp = expected("lerobot_v30_expected.json");
    let total: f64 = ds.episodes.iter().map(|e| sum(&e.action)).sum();
    assert!((total - exp["action_sum"].as_f64().unwrap()).abs() < 1e-3);
    let want: Vec<f64> = exp["state_1_3"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    for (g, w) in ds.episodes[1].state.row(3).iter().zip(&want) {
        assert!((*g as f64 - w).abs() < 1e-6, "{g} vs {w}");
    }
    let cam = &ds.episodes[1].cameras[0];
    assert_eq!(
        (cam.name.as_str(), cam.height, cam.width),
        ("observation.images.top", 480, 640)
    );
    // The fixture's metadata names an mp4 it does not ship: asking for a frame says so.
    let err = cam.frame(0).unwrap_err().to_string();
    assert!(
        err.contains("file-000.mp4")
            && err.contains("observation.images.top")
            && err.contains("no such file"),
        "{err}"
    );

    let v21 = read_any(&fixtures().join("lerobot_v21")).unwrap();
    assert_eq!(v21.format, Format::LerobotV21);
    assert_eq!(v21.fps, 30.0);
    let total: f64 = v21.episodes.iter().map(|e| sum(&e.action)).sum();
    assert!(
        (total
            - expected("lerobot_v21_expected.json")["action_sum"]
                .as_f64()
                .unwrap())
        .abs()
            < 1e-3
    );
}

fn with_phases(mut ds: demospeedup_data::Dataset) -> demospeedup_data::Dataset {
    for ep in &mut ds.episodes {
        ep.phases = Some(
            (0..ep.len())
                .map(|t| {
                    if (t / 3) % 2 == 0 {
                        Phase::Casual
                    } else {
                        Phase::Precision
                    }
                })
                .collect(),
        );
    }
    ds
}

#[test]
fn act_hdf5_round_trip() {
    let src = with_phases(act_hdf5::read(&fixtures().join("act_hdf5")).unwrap());
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("copy");
    act_hdf5::write(&src, &out).unwrap();
    let back = act_hdf5::read(&out).unwrap();
    assert_eq!(back.episodes.len(), src.episodes.len());
    for (a, b) in src.episodes.iter().zip(&back.episodes) {
        assert_eq!(a.state, b.state);
        assert_eq!(a.action, b.action);
        assert_eq!(a.extra, b.extra);
        assert_eq!(a.phases, b.phases);
        for t in 0..a.len() {
            assert_eq!(
                a.cameras[0].frame(t).unwrap(),
                b.cameras[0].frame(t).unwrap()
            );
        }
    }
    assert_eq!((back.fps, back.robot.clone()), (src.fps, src.robot.clone()));
    // Never overwrite: a second write to the same place is refused, and the first stays intact.
    let err = act_hdf5::write(&src, &out).unwrap_err().to_string();
    assert!(err.contains("does not exist yet"), "{err}");
}

#[test]
fn lerobot_v30_round_trip() {
    let src = with_phases(lerobot::read(&fixtures().join("lerobot_v30")).unwrap());
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("lr");
    // The fixture lists a camera whose mp4 is not there: encoding it fails, and leaves nothing.
    let err = lerobot::write_v30(&src, &out, lerobot::Cameras::Encode(Default::default()))
        .unwrap_err()
        .to_string();
    assert!(err.contains("no such file"), "{err}");
    assert!(!out.exists(), "a refused write left output behind");
    lerobot::write_v30(&src, &out, lerobot::Cameras::Drop).unwrap();
    let back = lerobot::read(&out).unwrap();
    assert_eq!(back.fps, src.fps);
    assert_eq!(back.tasks, src.tasks);
    // The action names survive the round trip; none of the fixture's names a gripper.
    let names: Vec<String> = (0..14).map(|d| format!("a{d}")).collect();
    assert_eq!(src.action_names.as_ref(), Some(&names));
    assert_eq!(back.action_names, src.action_names);
    assert_eq!(back.gripper_dims(), None);
    let mut named = src.clone();
    let mut grippers = names.clone();
    grippers[6] = "left_gripper".into();
    grippers[13] = "right_gripper".into();
    named.action_names = Some(grippers);
    assert_eq!(named.gripper_dims(), Some(vec![6, 13]));
    for (a, b) in src.episodes.iter().zip(&back.episodes) {
        assert_eq!(a.state, b.state);
        assert_eq!(a.action, b.action);
        assert_eq!(a.phases, b.phases);
        assert!(b.cameras.is_empty());
    }
    let stats: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta/stats.json")).unwrap())
            .unwrap();
    let mean0 = stats["action"]["mean"][0].as_f64().unwrap();
    let all: Vec<f64> = src
        .episodes
        .iter()
        .flat_map(|e| {
            (0..e.len())
                .map(|t| e.action.row(t)[0] as f64)
                .collect::<Vec<_>>()
        })
        .collect();
    assert!((mean0 - all.iter().sum::<f64>() / all.len() as f64).abs() < 1e-9);
}

fn write_h5(path: &Path, build: impl FnOnce(&hdf5::File)) {
    let f = hdf5::File::create(path).unwrap();
    build(&f);
}

fn put(f: &hdf5::Group, name: &str, rows: usize, cols: usize, v: f32) {
    f.new_dataset::<f32>()
        .shape((rows, cols))
        .create(name)
        .unwrap()
        .write_raw(&vec![v; rows * cols])
        .unwrap();
}

#[test]
fn validation_errors_name_file_field_and_expectation() {
    let tmp = tempfile::tempdir().unwrap();
    // Missing /action.
    let d1 = tmp.path().join("missing");
    std::fs::create_dir(&d1).unwrap();
    write_h5(&d1.join("episode_0.hdf5"), |f| {
        let obs = f.create_group("observations").unwrap();
        put(&obs, "qpos", 5, 14, 0.0);
    });
    let err = read_any(&d1).unwrap_err().to_string();
    assert!(
        err.contains("episode_0.hdf5") && err.contains("`action`") && err.contains("missing"),
        "{err}"
    );

    // Dimensions that disagree across episodes.
    let d2 = tmp.path().join("dims");
    std::fs::create_dir(&d2).unwrap();
    for (i, a) in [(0, 14), (1, 7)] {
        write_h5(&d2.join(format!("episode_{i}.hdf5")), |f| {
            let obs = f.create_group("observations").unwrap();
            put(&obs, "qpos", 5, 14, 0.0);
            put(f, "action", 5, a, 0.0);
        });
    }
    let err = read_any(&d2).unwrap_err().to_string();
    assert!(
        err.contains("episode_1.hdf5")
            && err.contains("`action`")
            && err.contains("dimension 14")
            && err.contains("found 7"),
        "{err}"
    );

    // NaN.
    let d3 = tmp.path().join("nan");
    std::fs::create_dir(&d3).unwrap();
    write_h5(&d3.join("episode_0.hdf5"), |f| {
        let obs = f.create_group("observations").unwrap();
        put(&obs, "qpos", 5, 14, 0.0);
        put(f, "action", 5, 14, f32::NAN);
    });
    let err = read_any(&d3).unwrap_err().to_string();
    assert!(err.contains("finite") && err.contains("frame 0"), "{err}");

    // Truncated file.
    let d4 = tmp.path().join("truncated");
    std::fs::create_dir(&d4).unwrap();
    let bytes = std::fs::read(fixtures().join("act_hdf5/episode_0.hdf5")).unwrap();
    std::fs::write(d4.join("episode_0.hdf5"), &bytes[..bytes.len() / 3]).unwrap();
    let err = read_any(&d4).unwrap_err().to_string();
    assert!(
        err.contains("episode_0.hdf5") && err.contains("truncated or corrupt"),
        "{err}"
    );

    // Shorter than the chunk.
    let ds = read_any(&fixtures().join("act_hdf5")).unwrap();
    let err = ds.validate(13).unwrap_err().to_string();
    assert!(
        err.contains("episode_0.hdf5")
            && err.contains("at least 13 frames")
            && err.contains("found 12"),
        "{err}"
    );
}

#[test]
fn lerobot_timestamps_off_the_grid_are_refused() {
    use arrow_array::{ArrayRef, Float32Array, RecordBatch};
    use std::sync::Arc;
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("lr");
    let src = lerobot::read(&fixtures().join("lerobot_v30")).unwrap();
    lerobot::write_v30(&src, &out, lerobot::Cameras::Drop).unwrap();
    let data = out.join("data/chunk-000/file-000.parquet");
    let file = std::fs::File::open(&data).unwrap();
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap()
        .build()
        .unwrap();
    let batches: Vec<RecordBatch> = reader.map(|b| b.unwrap()).collect();
    let b = &batches[0];
    let ts_idx = b.schema().index_of("timestamp").unwrap();
    let mut ts: Vec<f32> = b
        .column(ts_idx)
        .as_any()
        .downcast_ref::<Float32Array>()
        .unwrap()
        .values()
        .to_vec();
    ts[2] += 0.005;
    let mut cols: Vec<ArrayRef> = b.columns().to_vec();
    cols[ts_idx] = Arc::new(Float32Array::from(ts));
    let nb = RecordBatch::try_new(b.schema(), cols).unwrap();
    let mut w = parquet::arrow::ArrowWriter::try_new(
        std::fs::File::create(&data).unwrap(),
        b.schema(),
        None,
    )
    .unwrap();
    w.write(&nb).unwrap();
    w.close().unwrap();
    let err = lerobot::read(&out).unwrap_err().to_string();
    assert!(
        err.contains("file-000.parquet") && err.contains("`timestamp`") && err.contains("0.040000"),
        "{err}"
    );
}

#[test]
fn accelerated_export_reproduces_each_frames_plan() {
    let src = act_hdf5::read(&fixtures().join("act_hdf5")).unwrap();
    let labels: Vec<Vec<Phase>> = src
        .episodes
        .iter()
        .map(|e| {
            (0..e.len())
                .map(|t| {
                    if t < 6 {
                        Phase::Casual
                    } else {
                        Phase::Precision
                    }
                })
                .collect()
        })
        .collect();
    let cfg = PlanConfig {
        r_low: 2,
        r_high: 4,
        chunk: 3,
        walk: Walk::Paper,
        lead: 0,
    };
    let (fast, summary) = export::accelerate(&src, &labels, &cfg).unwrap();
    assert_eq!(summary.source_frames, 27);
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("fast");
    act_hdf5::write(&fast, &out).unwrap();
    let back = act_hdf5::read(&out).unwrap();
    assert_eq!(back.episodes.len(), summary.episodes);
    let mut shown = [vec![false; 12], vec![false; 15]];
    for (ep, prov) in back
        .episodes
        .iter()
        .zip(fast.episodes.iter().map(|e| e.provenance.clone().unwrap()))
    {
        let srcep = &src.episodes[prov.episode];
        for p in 0..ep.len() {
            shown[prov.episode][prov.observation[p]] = true;
            assert_eq!(ep.state.row(p), srcep.state.row(prov.observation[p]));
            assert_eq!(ep.action.row(p), srcep.action.row(prov.action[p]));
            assert_eq!(
                ep.cameras[0].frame(p).unwrap(),
                srcep.cameras[0].frame(prov.observation[p]).unwrap()
            );
        }
    }
    assert!(
        shown.iter().flatten().all(|&s| s),
        "an observation frame was dropped"
    );
}
