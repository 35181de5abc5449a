//! Our decoder against PyAV (LeRobot's reader) on files written by LeRobot's own encoder paths
//! (fixtures/lerobot_video, scripts/make_video_fixture.py), our encoder round trip, and the bad
//! inputs.

use std::path::{Path, PathBuf};

use demospeedup_video::{
    probe, DecodeOptions, EncodeOptions, Frame, VideoCodec, VideoError, VideoReader, VideoWriter,
    TOLERANCE_S,
};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/lerobot_video")
        .join(name)
}

const DATASET_MP4: &str = "dataset/videos/observation.images.top/chunk-000/file-000.mp4";

/// A little-endian `.npy` (uint8 or float64, C order): (shape, raw bytes).
fn npy(name: &str) -> (Vec<usize>, Vec<u8>) {
    let bytes = std::fs::read(fixture(name)).unwrap();
    let hlen = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let header = std::str::from_utf8(&bytes[10..10 + hlen]).unwrap();
    let shape = header
        .split("'shape': (")
        .nth(1)
        .unwrap()
        .split(')')
        .next()
        .unwrap();
    let shape = shape
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| s.trim().parse().unwrap())
        .collect();
    (shape, bytes[10 + hlen..].to_vec())
}

fn npy_f64(name: &str) -> Vec<f64> {
    npy(name)
        .1
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

fn psnr(a: &[u8], b: &[u8]) -> f64 {
    let mse = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| (x as f64 - y as f64).powi(2))
        .sum::<f64>()
        / a.len() as f64;
    if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    }
}

/// Our frames equal PyAV's for the same file, byte for byte, at the same presentation times.
fn same_as_pyav(file: &str, ours: &[Frame]) {
    let stem = file.trim_end_matches(".mp4");
    let (shape, want) = npy(&format!("{stem}_frames.npy"));
    let times = npy_f64(&format!("{stem}_times.npy"));
    assert_eq!(ours.len(), shape[0], "{file}: frame count");
    let n = shape[1] * shape[2] * 3;
    for (k, f) in ours.iter().enumerate() {
        assert_eq!((f.height, f.width), (shape[1], shape[2]));
        assert!(
            (f.time_s - times[k]).abs() < TOLERANCE_S,
            "{file} frame {k}: {} vs {}",
            f.time_s,
            times[k]
        );
        // Identical, not merely close: same decoder output, same swscale conversion.
        assert!(
            f.data == want[k * n..(k + 1) * n],
            "{file} frame {k} differs from PyAV's"
        );
    }
}

#[test]
fn h264_and_hevc_with_b_frames_decode_as_pyav_does() {
    for file in ["h264_bframes.mp4", "hevc_bframes.mp4"] {
        let mut r = VideoReader::open(&fixture(file), DecodeOptions::default()).unwrap();
        let frames = r.all_frames().unwrap();
        same_as_pyav(file, &frames);
        // Frames asked for out of order, with repeats, after the B-frame reordering.
        let times = npy_f64(&file.replace(".mp4", "_times.npy"));
        let ask = [times[13], times[2], times[13], times[19], times[0]];
        let got = r.frames_at(&ask, TOLERANCE_S).unwrap();
        for (g, &k) in got.iter().zip(&[13usize, 2, 13, 19, 0]) {
            assert_eq!(g.data, frames[k].data, "{file}: frame {k} by timestamp");
        }
    }
}

#[test]
fn lerobot_av1_recording_decodes_to_the_frames_lerobot_serves() {
    let info = probe(&fixture(DATASET_MP4)).unwrap();
    assert_eq!(
        (info.codec.as_str(), info.decoder.as_str()),
        ("av1", "libdav1d")
    );
    assert_eq!(
        (info.width, info.height, info.pix_fmt.as_str()),
        (64, 48, "yuv420p")
    );
    assert!((info.fps - 30.0).abs() < 1e-9);
    assert_eq!(info.frames, Some(24));
    let (shape, want) = npy("dataset_frames.npy");
    let n = shape[1] * shape[2] * 3;
    let mut r = VideoReader::open(&fixture(DATASET_MP4), DecodeOptions::default()).unwrap();
    // The second episode alone (frames 10..24 of the file), then the first.
    for range in [10..24, 0..10] {
        let ts: Vec<f64> = range.clone().map(|k| k as f64 / 30.0).collect();
        let got = r.frames_at(&ts, TOLERANCE_S).unwrap();
        for (f, k) in got.iter().zip(range) {
            assert!(
                f.data == want[k * n..(k + 1) * n],
                "frame {k} differs from LeRobotDataset's"
            );
        }
    }
}

#[test]
fn decoding_is_the_same_on_one_thread_and_many_and_resizes_on_request() {
    let one = VideoReader::open(
        &fixture(DATASET_MP4),
        DecodeOptions {
            size: None,
            threads: 1,
        },
    )
    .unwrap()
    .all_frames()
    .unwrap();
    let many = VideoReader::open(
        &fixture(DATASET_MP4),
        DecodeOptions {
            size: None,
            threads: 4,
        },
    )
    .unwrap()
    .all_frames()
    .unwrap();
    assert_eq!(one, many);
    let small = VideoReader::open(
        &fixture(DATASET_MP4),
        DecodeOptions {
            size: Some((24, 32)),
            threads: 0,
        },
    )
    .unwrap()
    .frames_at(&[5.0 / 30.0], TOLERANCE_S)
    .unwrap();
    assert_eq!(
        (small[0].height, small[0].width, small[0].data.len()),
        (24, 32, 24 * 32 * 3)
    );
    // A 2×2 average of the full frame is close to the bilinear half-size one.
    let full = &one[5];
    let mut avg = Vec::new();
    for r in 0..24 {
        for c in 0..32 {
            for ch in 0..3 {
                let at = |rr: usize, cc: usize| full.data[(rr * 64 + cc) * 3 + ch] as f64;
                avg.push(
                    ((at(2 * r, 2 * c)
                        + at(2 * r + 1, 2 * c)
                        + at(2 * r, 2 * c + 1)
                        + at(2 * r + 1, 2 * c + 1))
                        / 4.0)
                        .round() as u8,
                );
            }
        }
    }
    assert!(psnr(&avg, &small[0].data) > 25.0);
}

#[test]
fn a_timestamp_without_a_frame_is_an_error_naming_it() {
    let mut r = VideoReader::open(&fixture(DATASET_MP4), DecodeOptions::default()).unwrap();
    let between = 2.5 / 30.0;
    match r.frames_at(&[0.0, between], TOLERANCE_S) {
        Err(VideoError::NoFrame {
            timestamp,
            nearest: Some(n),
            last: None,
            ..
        }) => {
            assert_eq!(timestamp, between);
            assert!((n - 2.0 / 30.0).abs() < 1e-9 || (n - 3.0 / 30.0).abs() < 1e-9);
        }
        other => panic!("{other:?}"),
    }
    let err = r.frames_at(&[24.0 / 30.0], TOLERANCE_S).unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("file-000.mp4")
            && text.contains("0.800000 s")
            && text.contains("ends with a frame at 0.766667 s"),
        "{text}"
    );
    // Within the tolerance is found; just outside it is not.
    assert!(r.frames_at(&[3.0 / 30.0 + 0.9e-4], TOLERANCE_S).is_ok());
    assert!(r.frames_at(&[3.0 / 30.0 + 1.1e-4], TOLERANCE_S).is_err());
}

#[test]
fn missing_truncated_and_garbage_files_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.mp4");
    let e = VideoReader::open(&missing, DecodeOptions::default())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("nope.mp4") && e.contains("no such file"), "{e}");

    let garbage = dir.path().join("garbage.mp4");
    std::fs::write(&garbage, vec![7u8; 4096]).unwrap();
    let e = VideoReader::open(&garbage, DecodeOptions::default())
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("garbage.mp4") && e.contains("cannot open"),
        "{e}"
    );

    // PyAV writes the index (moov) last: cutting the file loses it.
    let bytes = std::fs::read(fixture("h264_bframes.mp4")).unwrap();
    let cut = dir.path().join("cut.mp4");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = VideoReader::open(&cut, DecodeOptions::default())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("cut.mp4"), "{e}");

    // The index kept but the frames' bytes zeroed: the decoder's failure, or frames missing.
    let mut broken = bytes.clone();
    let mdat = broken.windows(4).position(|w| w == b"mdat").unwrap();
    for b in &mut broken[mdat + 4..mdat + 4 + 3000] {
        *b = 0;
    }
    let bad = dir.path().join("zeroed.mp4");
    std::fs::write(&bad, &broken).unwrap();
    let mut r = VideoReader::open(&bad, DecodeOptions::default()).unwrap();
    let ts: Vec<f64> = (0..20).map(|k| k as f64 / 30.0).collect();
    match r.frames_at(&ts, TOLERANCE_S) {
        Err(e) => assert!(e.to_string().contains("zeroed.mp4"), "{e}"),
        Ok(frames) => {
            // FFmpeg conceals some damage; then the pixels must differ from the intact file's.
            let intact = VideoReader::open(&fixture("h264_bframes.mp4"), DecodeOptions::default())
                .unwrap()
                .frames_at(&ts, TOLERANCE_S)
                .unwrap();
            assert_ne!(frames, intact);
        }
    }
}

fn pattern(k: usize, h: usize, w: usize) -> Vec<u8> {
    let mut v = Vec::with_capacity(h * w * 3);
    for r in 0..h {
        for c in 0..w {
            v.extend([(c * 3 + k) as u8, (r * 3 + k) as u8, ((r + c) * 2) as u8]);
        }
    }
    v
}

#[test]
fn our_encoder_writes_what_our_decoder_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    for (codec, h) in [(VideoCodec::Av1, 64), (VideoCodec::H264, 48)] {
        let file = dir.path().join(format!("{}.mp4", codec.name()));
        let opts = EncodeOptions {
            codec,
            ..Default::default()
        };
        let mut w = VideoWriter::create(&file, 64, h, 30, opts).unwrap();
        for k in 0..9 {
            w.push(&pattern(k, h, 64)).unwrap();
        }
        w.finish().unwrap();
        let info = probe(&file).unwrap();
        assert_eq!(
            (info.codec.as_str(), info.pix_fmt.as_str()),
            (codec.name(), "yuv420p")
        );
        assert_eq!((info.width, info.height, info.frames), (64, h, Some(9)));
        let frames = VideoReader::open(&file, DecodeOptions::default())
            .unwrap()
            .all_frames()
            .unwrap();
        assert_eq!(frames.len(), 9);
        for (k, f) in frames.iter().enumerate() {
            assert!((f.time_s - k as f64 / 30.0).abs() < TOLERANCE_S);
            let p = psnr(&f.data, &pattern(k, h, 64));
            assert!(p > 30.0, "{codec:?} frame {k}: PSNR {p:.1} dB");
        }
    }
    let refused = |name: &str, w: usize, h: usize| {
        VideoWriter::create(&dir.path().join(name), w, h, 30, EncodeOptions::default())
            .err()
            .unwrap()
            .to_string()
    };
    let e = refused("odd.mp4", 63, 48);
    assert!(e.contains("odd.mp4") && e.contains("even"), "{e}");
    let e = refused("small.mp4", 64, 48);
    assert!(e.contains("at least 64×64") && e.contains("H.264"), "{e}");
    let mut w = VideoWriter::create(
        &dir.path().join("short.mp4"),
        64,
        64,
        30,
        EncodeOptions::default(),
    )
    .unwrap();
    let e = w.push(&[0u8; 10]).unwrap_err().to_string();
    assert!(e.contains("10 bytes"), "{e}");
    let e = w.finish().unwrap_err().to_string();
    assert!(e.contains("short.mp4") && e.contains("no frames"), "{e}");
}
