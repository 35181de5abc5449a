//! Decode throughput: every frame of one video, by presentation time, to packed RGB24; then
//! encode throughput: those frames re-encoded with LeRobot's settings (what `export` does).
//! `cargo run --release -p demospeedup-video --example bench_decode -- FILE [REPEATS] [THREADS]`
//! (scripts/bench_video.py writes FILE with LeRobot's encoder and times PyAV / torchcodec);
//! THREADS is `DecodeOptions::threads` (0, the default: one decoder per core). With
//! `BENCH_DECODE_ONLY` set, the encode step is skipped.

use std::time::Instant;

use demospeedup_video::{decode_rgb, DecodeOptions, TOLERANCE_S};

fn main() {
    let mut args = std::env::args().skip(1);
    let file = args.next().expect("usage: bench_decode FILE [REPEATS]");
    let repeats: usize = args
        .next()
        .map_or(5, |r| r.parse().expect("REPEATS: an integer"));
    let threads: usize = args
        .next()
        .map_or(0, |r| r.parse().expect("THREADS: an integer"));
    let path = std::path::Path::new(&file);
    let info = demospeedup_video::probe(path).expect("a video");
    let n = info.frames.expect("a frame count");
    let ts: Vec<f64> = (0..n).map(|k| k as f64 / info.fps).collect();
    let mut rates = Vec::new();
    let mut last = None;
    for _ in 0..repeats {
        let t0 = Instant::now();
        let opts = DecodeOptions {
            size: None,
            threads,
        };
        let frames = decode_rgb(path, &ts, TOLERANCE_S, opts).expect("decodes");
        assert_eq!(frames.times.len(), n);
        rates.push(n as f64 / t0.elapsed().as_secs_f64());
        last = Some(frames);
    }
    rates.sort_by(f64::total_cmp);
    println!(
        "{{\"decoder\": \"demospeedup ({}, {threads} threads)\", \"file\": \"{file}\", \"frames\": {n}, \"size\": \"{}x{}\", \"fps_median\": {:.1}, \"fps_all\": {:?}}}",
        info.decoder, info.width, info.height, rates[rates.len() / 2], rates
    );

    if std::env::var_os("BENCH_DECODE_ONLY").is_some() {
        return;
    }
    let last = last.expect("one repeat at least");
    let out = std::env::temp_dir().join(format!("bench_encode_{}.mp4", std::process::id()));
    let t0 = Instant::now();
    let mut w = demospeedup_video::VideoWriter::create(
        &out,
        info.width,
        info.height,
        info.fps.round() as u32,
        demospeedup_video::EncodeOptions::default(),
    )
    .expect("an encoder");
    for f in last.data.chunks_exact(last.height * last.width * 3) {
        w.push(f).expect("encodes");
    }
    w.finish().expect("finishes");
    let secs = t0.elapsed().as_secs_f64();
    let _ = std::fs::remove_file(&out);
    println!("{{\"encoder\": \"demospeedup (libsvtav1, preset 12, CRF 30, GOP 2)\", \"frames\": {n}, \"fps\": {:.1}}}", n as f64 / secs);
}
