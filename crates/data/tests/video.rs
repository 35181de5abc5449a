//! LeRobot camera videos through the dataset reader: a v3.0 dataset recorded by LeRobot 0.4.4
//! itself (two episodes in one AV1 mp4; scripts/make_video_fixture.py) yields the frames
//! `LeRobotDataset` serves, and every broken video is one clear error.

use std::path::{Path, PathBuf};

use demospeedup_data::{read_any, DataError, DecodeOptions, Resizer};

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/lerobot_video")
}

const MP4: &str = "videos/observation.images.top/chunk-000/file-000.mp4";

/// A fixture `.npy` of uint8 frames with the given shape, its raw bytes.
fn npy_frames(name: &str, shape: &str) -> Vec<u8> {
    let bytes = std::fs::read(fixture().join(name)).unwrap();
    let hlen = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let header = std::str::from_utf8(&bytes[10..10 + hlen]).unwrap();
    assert!(
        header.contains("'|u1'") && header.contains(shape),
        "{name}: {header}"
    );
    bytes[10 + hlen..].to_vec()
}

/// LeRobotDataset's frames, (24, 48, 64, 3) uint8.
fn lerobot_frames() -> Vec<u8> {
    npy_frames("dataset_frames.npy", "(24, 48, 64, 3)")
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dst = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &dst);
        } else {
            std::fs::copy(e.path(), dst).unwrap();
        }
    }
}

#[test]
fn a_lerobot_recording_decodes_to_the_frames_lerobotdataset_serves() {
    let ds = read_any(&fixture().join("dataset")).unwrap();
    assert_eq!(
        ds.episodes.iter().map(|e| e.len()).collect::<Vec<_>>(),
        vec![10, 14]
    );
    let want = lerobot_frames();
    let n = 48 * 64 * 3;
    let mut k = 0;
    for ep in &ds.episodes {
        let cam = &ep.cameras[0];
        assert_eq!(
            (cam.name.as_str(), cam.height, cam.width),
            ("observation.images.top", 48, 64)
        );
        let all = cam.read_all().unwrap();
        assert_eq!(all.len(), ep.len() * n);
        assert!(
            all == want[k * n..(k + ep.len()) * n],
            "episode {} differs",
            ep.index
        );
        // One frame alone, found by seeking, is the same frame.
        let t = ep.len() - 3;
        assert!(cam.frame(t).unwrap().data == want[(k + t) * n..(k + t + 1) * n]);
        // A remapped stream (an accelerated export) shows the source frames it names.
        let remapped = cam.remap(&[4, 4, 0, 9]).read_all().unwrap();
        for (pos, src) in [4usize, 4, 0, 9].into_iter().enumerate() {
            assert!(remapped[pos * n..(pos + 1) * n] == want[(k + src) * n..(k + src + 1) * n]);
        }
        k += ep.len();
    }
}

fn broken_copy(edit: impl FnOnce(&Path)) -> (tempfile::TempDir, DataError) {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    copy_dir(&fixture().join("dataset"), &root);
    edit(&root.join(MP4));
    let ds = read_any(&root).unwrap();
    let err = ds.episodes[1].cameras[0].read_all().unwrap_err();
    (dir, err)
}

#[test]
fn a_missing_video_names_the_file_and_the_camera() {
    let (_d, e) = broken_copy(|mp4| std::fs::remove_file(mp4).unwrap());
    let e = e.to_string();
    assert!(
        e.contains("file-000.mp4")
            && e.contains("observation.images.top")
            && e.contains("no such file"),
        "{e}"
    );
}

#[test]
fn a_video_shorter_than_the_episode_names_the_frame_episode_and_timestamp() {
    // A 20-frame video where the dataset's 24 frames should be: episode 1 runs off its end.
    let short = fixture().join("h264_bframes.mp4");
    let (_d, e) = broken_copy(|mp4| {
        std::fs::copy(&short, mp4).unwrap();
    });
    let e = e.to_string();
    assert!(
        e.contains("file-000.mp4")
            && e.contains("observation.images.top frame 10 of episode 1")
            && e.contains("0.666667 s")
            && e.contains("ends with a frame at 0.633333 s"),
        "{e}"
    );
}

#[test]
fn a_truncated_or_undecodable_video_is_one_error() {
    let (_d, e) = broken_copy(|mp4| {
        let b = std::fs::read(mp4).unwrap();
        std::fs::write(mp4, &b[..b.len() / 3]).unwrap();
    });
    let text = e.to_string();
    assert!(
        text.contains("file-000.mp4") && text.contains("observation.images.top"),
        "{text}"
    );
    let (_d, e) = broken_copy(|mp4| std::fs::write(mp4, b"not a video at all").unwrap());
    let text = e.to_string();
    assert!(
        text.contains("file-000.mp4") && text.contains("cannot open"),
        "{text}"
    );
}

#[test]
fn a_camera_is_named_by_its_lerobot_key_or_its_short_name() {
    use demospeedup_data::camera_matches;
    assert!(camera_matches("observation.images.top", "top"));
    assert!(camera_matches("top", "observation.images.top"));
    assert!(camera_matches("top", "top"));
    assert!(!camera_matches("observation.images.top", "wrist"));
    assert!(!camera_matches(
        "observation.images.top",
        "observation.images.wrist"
    ));
    assert!(!camera_matches("observation.images.top", "images.top"));
}

/// LeRobot v2.1 keeps one mp4 per episode and camera (`video_path` with `episode_index`), each
/// starting at 0 s: a v2.1 dataset given the fixture's H.264 file as both episodes' camera reads
/// each episode's frames from the start of its own file.
#[test]
fn v21_reads_one_video_per_episode() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("v21");
    let fixtures = fixture().join("..");
    copy_dir(&fixtures.join("lerobot_v21"), &root);
    let info_path = root.join("meta/info.json");
    let mut info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&info_path).unwrap()).unwrap();
    info["features"]["observation.images.top"] = serde_json::json!({
        "dtype": "video", "shape": [48, 64, 3], "names": ["height", "width", "channels"]
    });
    std::fs::write(&info_path, info.to_string()).unwrap();
    for ep in 0..2 {
        let mp4 = root.join(format!(
            "videos/chunk-000/observation.images.top/episode_{ep:06}.mp4"
        ));
        std::fs::create_dir_all(mp4.parent().unwrap()).unwrap();
        std::fs::copy(fixture().join("h264_bframes.mp4"), &mp4).unwrap();
    }
    let pyav = npy_frames("h264_bframes_frames.npy", "(20, 48, 64, 3)");
    let n = 48 * 64 * 3;
    let ds = read_any(&root).unwrap();
    for ep in &ds.episodes {
        let all = ep.cameras[0].read_all().unwrap();
        assert_eq!(all.len(), ep.len() * n);
        assert!(all == pyav[..ep.len() * n], "episode {}", ep.index);
    }
}

/// A LeRobot video dataset written as ACT/ALOHA HDF5 keeps every decoded frame (the writer
/// decodes the video in blocks, not one seek per frame).
#[test]
fn a_video_dataset_written_as_act_hdf5_keeps_its_frames() {
    let ds = read_any(&fixture().join("dataset")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("act");
    demospeedup_data::act_hdf5::write(&ds, &out).unwrap();
    let back = read_any(&out).unwrap();
    let want = lerobot_frames();
    let n = 48 * 64 * 3;
    let mut k = 0;
    for ep in &back.episodes {
        let all = ep.cameras[0].read_all().unwrap();
        assert!(
            all == want[k * n..(k + ep.len()) * n],
            "episode {}",
            ep.index
        );
        k += ep.len();
    }
    assert_eq!(k, 24);
}

#[test]
fn frames_resize_for_training_while_a_video_decodes_and_after_an_hdf5_read() {
    let ds = read_any(&fixture().join("dataset")).unwrap();
    let want = npy_frames("dataset_frames_32x24.npy", "(24, 24, 32, 3)");
    let small = DecodeOptions {
        size: Some((24, 32)),
        threads: 2,
    };
    let n = 24 * 32 * 3;
    let mut k = 0;
    for ep in &ds.episodes {
        // The video resized while it decodes: PyAV's `to_ndarray(width=32, height=24)` frames.
        let cam = &ep.cameras[0];
        assert!(cam.read_all_with(small).unwrap() == want[k * n..(k + ep.len()) * n]);
        let remapped = cam.remap(&[3, 1, 1]).read_all_with(small).unwrap();
        for (pos, src) in [3usize, 1, 1].into_iter().enumerate() {
            assert!(remapped[pos * n..(pos + 1) * n] == want[(k + src) * n..(k + src + 1) * n]);
        }
        k += ep.len();
    }
    // An HDF5 camera is read, then resized frame by frame with the same filter on RGB.
    let dir = tempfile::tempdir().unwrap();
    demospeedup_data::act_hdf5::write(&ds, &dir.path().join("act")).unwrap();
    let back = read_any(&dir.path().join("act")).unwrap();
    let cam = &back.episodes[1].cameras[0];
    let full = cam.read_all().unwrap();
    let mut r = Resizer::new((48, 64), (24, 32)).unwrap();
    let by_hand: Vec<u8> = full
        .chunks_exact(48 * 64 * 3)
        .flat_map(|f| r.resize(f).unwrap())
        .collect();
    assert!(cam.read_all_with(small).unwrap() == by_hand);
    assert!(cam.read_range_with(2..5, small).unwrap() == by_hand[2 * n..5 * n]);
    // Asking for the stored size is no resize at all.
    let same = DecodeOptions {
        size: Some((48, 64)),
        threads: 1,
    };
    assert!(cam.read_all_with(same).unwrap() == full);
}
