//! Our decoder against PyAV (LeRobot's reader) on files written by LeRobot's own encoder paths
//! (fixtures/lerobot_video, scripts/make_video_fixture.py), our encoder round trip, and the bad
//! inputs.

use std::path::{Path, PathBuf};

use demospeedup_video::{
    decode_rgb, probe, DecodeOptions, EncodeOptions, Frame, Resizer, VideoCodec, VideoError,
    VideoReader, VideoWriter, TOLERANCE_S,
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

/// Every frame of `file` as PyAV decodes it (`stem_frames.npy`), its times, and its frame size.
fn pyav_reference(file: &str) -> (Vec<f64>, Vec<u8>, usize) {
    if file == DATASET_MP4 {
        let (shape, frames) = npy("dataset_frames.npy");
        let times = (0..shape[0]).map(|k| k as f64 / 30.0).collect();
        return (times, frames, shape[1] * shape[2] * 3);
    }
    let stem = file.trim_end_matches(".mp4");
    let (shape, frames) = npy(&format!("{stem}_frames.npy"));
    (
        npy_f64(&format!("{stem}_times.npy")),
        frames,
        shape[1] * shape[2] * 3,
    )
}

#[test]
fn decoders_side_by_side_give_pyavs_frames_whatever_their_number() {
    for file in [DATASET_MP4, "h264_bframes.mp4", "hevc_bframes.mp4"] {
        let (times, want, n) = pyav_reference(file);
        // 1, 2 and 3 parts (each of ≥ 8 frames), each with its own seek into the B-frames.
        for threads in [1, 2, 3] {
            let opts = DecodeOptions {
                size: None,
                threads,
            };
            let got = decode_rgb(&fixture(file), &times, TOLERANCE_S, opts).unwrap();
            assert_eq!((got.height * got.width * 3, got.stored), (n, (48, 64)));
            assert!(
                got.data == want,
                "{file}, {threads} decoders: not PyAV's frames"
            );
            for (g, t) in got.times.iter().zip(&times) {
                assert!((g - t).abs() < TOLERANCE_S, "{file}: {g} vs {t}");
            }
            // A query past the end is the same error from the last part as from one pass.
            let mut past = times.clone();
            past.push(5.0);
            match decode_rgb(&fixture(file), &past, TOLERANCE_S, opts) {
                Err(VideoError::NoFrame {
                    timestamp, last, ..
                }) => assert_eq!((timestamp, last.is_some()), (5.0, true), "{file}"),
                other => panic!("{file}: expected NoFrame past the end, got {other:?}"),
            }
            // Out of order, with repeats: each query its frame.
            let order = [13usize, 2, 13, 19, 0, 7];
            let ask: Vec<f64> = order.iter().map(|&k| times[k]).collect();
            let got = decode_rgb(&fixture(file), &ask, TOLERANCE_S, opts).unwrap();
            for (i, &k) in order.iter().enumerate() {
                assert!(
                    got.data[i * n..(i + 1) * n] == want[k * n..(k + 1) * n],
                    "{file}, {threads} decoders: query {i} is not frame {k}"
                );
            }
        }
    }
}

/// Each 2×2 block of packed RGB frames `h × w` averaged (rounded).
fn box_half(frames: &[u8], h: usize, w: usize) -> Vec<u8> {
    let mut out = Vec::new();
    for f in frames.chunks_exact(h * w * 3) {
        for r in 0..h / 2 {
            for c in 0..w / 2 {
                for ch in 0..3 {
                    let at = |rr: usize, cc: usize| f[(rr * w + cc) * 3 + ch] as u32;
                    let sum = at(2 * r, 2 * c)
                        + at(2 * r + 1, 2 * c)
                        + at(2 * r, 2 * c + 1)
                        + at(2 * r + 1, 2 * c + 1);
                    out.push(((sum + 2) / 4) as u8);
                }
            }
        }
    }
    out
}

#[test]
fn resizing_while_decoding_gives_pyavs_resized_frames() {
    let (times, _, _) = pyav_reference(DATASET_MP4);
    let (shape, want) = npy("dataset_frames_32x24.npy");
    assert_eq!(&shape[1..], &[24, 32, 3]);
    for threads in [1, 2] {
        let opts = DecodeOptions {
            size: Some((24, 32)),
            threads,
        };
        let got = decode_rgb(&fixture(DATASET_MP4), &times, TOLERANCE_S, opts).unwrap();
        assert_eq!((got.height, got.width, got.stored), (24, 32, (48, 64)));
        // PyAV's `to_ndarray(width=32, height=24)`: swscale's bilinear filter while converting.
        // Identical to PyAV's `to_ndarray(width=32, height=24)`: the same swscale bilinear
        // filter while converting from YUV.
        assert!(
            got.data == want,
            "{threads} decoders: not PyAV's resized frames"
        );
    }
    // The same filter on RGB frames (HDF5 cameras, renders): close to a 2×2 average (35 dB
    // here); the YUV path differs more on these sharp synthetic edges (its chroma is scaled
    // from the subsampled planes): 26 dB between the two.
    let full = decode_rgb(
        &fixture(DATASET_MP4),
        &times,
        TOLERANCE_S,
        DecodeOptions::default(),
    )
    .unwrap();
    let mut r = Resizer::new((48, 64), (24, 32)).unwrap();
    let small: Vec<u8> = full
        .data
        .chunks_exact(48 * 64 * 3)
        .flat_map(|f| r.resize(f).unwrap())
        .collect();
    let box_avg = box_half(&full.data, 48, 64);
    assert!(psnr(&small, &box_avg) > 33.0);
    assert!(psnr(&small, &want) > 24.0);
    assert!(matches!(
        r.resize(&[0u8; 10]),
        Err(VideoError::Resize { .. })
    ));
    assert!(Resizer::new((48, 64), (0, 32)).is_err());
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
