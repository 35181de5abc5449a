//! Decoding: seek to the keyframe at or before the first query, decode forward once, keep the
//! frames whose presentation times match the queries (PyAV's path in LeRobot, without holding the
//! frames in between).

use std::path::{Path, PathBuf};

use ff::codec::{self, threading};
use ff::software::scaling;
use ff::util::format::Pixel;
use ff::{decoder, format, frame, media, Packet};
use ffmpeg_next as ff;

use crate::{init, Frame, VideoError};

/// How to decode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecodeOptions {
    /// Resize to `(height, width)` while converting to RGB (swscale bilinear, as PyAV's
    /// `reformat(width, height)`); `None` keeps the stored size.
    pub size: Option<(usize, usize)>,
    /// Decoders run side by side by [`decode_rgb`], each on its own consecutive part of the
    /// queried frames and on one thread; 0: one per core. The pixels do not depend on it.
    pub threads: usize,
}

/// What a video file holds.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoInfo {
    /// The stream's codec as FFmpeg names it (`av1`, `h264`, `hevc`).
    pub codec: String,
    /// The decoder used (`libdav1d`, `h264`, `hevc`).
    pub decoder: String,
    /// The stored pixel format (`yuv420p`).
    pub pix_fmt: String,
    /// Stored width.
    pub width: usize,
    /// Stored height.
    pub height: usize,
    /// Average frame rate.
    pub fps: f64,
    /// Frames the container says it holds, when it says.
    pub frames: Option<usize>,
    /// The stream's duration, seconds, when the container says.
    pub duration_s: Option<f64>,
}

/// The video stream's description, read from the file header only.
pub fn probe(file: &Path) -> Result<VideoInfo, VideoError> {
    Ok(VideoReader::open(file, DecodeOptions::default())?.info)
}

/// An open video, read forward from wherever the last seek left it.
pub struct VideoReader {
    file: PathBuf,
    input: format::context::Input,
    stream: usize,
    time_base: f64,
    start_s: f64,
    decoder: decoder::Video,
    /// The RGB conversion for the current input geometry, and its reused output picture.
    scaler: Option<(Pixel, u32, u32, scaling::Context, frame::Video)>,
    opts: DecodeOptions,
    info: VideoInfo,
}

/// How one forward scan ended.
enum Scan {
    /// Every query found its frame.
    Done,
    /// The seek landed past the first query (its keyframe lies further back).
    Overshot,
}

impl VideoReader {
    /// Opens `file`'s best video stream and its decoder (libdav1d for AV1).
    pub fn open(file: &Path, opts: DecodeOptions) -> Result<VideoReader, VideoError> {
        init();
        let open_err = |reason: String| VideoError::Open {
            file: file.to_path_buf(),
            reason,
        };
        if !file.is_file() {
            return Err(open_err("no such file".into()));
        }
        let input = format::input(&file).map_err(|e| open_err(e.to_string()))?;
        let st = input
            .streams()
            .best(media::Type::Video)
            .ok_or_else(|| open_err("no video stream".into()))?;
        let tb = st.time_base();
        let time_base = f64::from(tb);
        let rate = if st.avg_frame_rate().numerator() > 0 {
            st.avg_frame_rate()
        } else {
            st.rate()
        };
        let mut ctx = codec::context::Context::from_parameters(st.parameters())
            .map_err(|e| open_err(e.to_string()))?;
        // One thread per decoder: Debian 12's libdav1d 1.0.0 deadlocked inside `dav1d_send_data`
        // with its own worker threads (about one run in twenty of the decode benchmark). Cores
        // are used by decoding parts of an episode side by side instead (`decode_rgb`).
        ctx.set_threading(threading::Config {
            kind: threading::Type::Frame,
            count: 1,
            ..Default::default()
        });
        let id = ctx.id();
        // FFmpeg 5.1's native `av1` decoder needs a hardware accelerator; libdav1d is the software one.
        let codec = (id == codec::Id::AV1)
            .then(|| decoder::find_by_name("libdav1d"))
            .flatten()
            .or_else(|| decoder::find(id))
            .ok_or_else(|| {
                open_err(format!(
                    "this FFmpeg build has no decoder for `{}`",
                    id.name()
                ))
            })?;
        let decoder_name = codec.name().to_string();
        let decoder = ctx
            .decoder()
            .open_as(codec)
            .and_then(|o| o.video())
            .map_err(|e| open_err(format!("opening the `{decoder_name}` decoder: {e}")))?;
        let info = VideoInfo {
            codec: id.name().to_string(),
            decoder: decoder_name,
            pix_fmt: decoder
                .format()
                .descriptor()
                .map_or("unknown", |d| d.name())
                .to_string(),
            width: decoder.width() as usize,
            height: decoder.height() as usize,
            fps: f64::from(rate),
            frames: usize::try_from(st.frames()).ok().filter(|&n| n > 0),
            duration_s: (st.duration() > 0).then(|| st.duration() as f64 * time_base),
        };
        let start_s = if st.start_time() == ff::ffi::AV_NOPTS_VALUE {
            0.0
        } else {
            st.start_time() as f64 * time_base
        };
        let stream = st.index();
        Ok(VideoReader {
            file: file.to_path_buf(),
            input,
            stream,
            time_base,
            start_s,
            decoder,
            scaler: None,
            opts,
            info,
        })
    }

    /// The stream's description.
    pub fn info(&self) -> &VideoInfo {
        &self.info
    }

    /// The size frames come out at: the requested one, else the stream's.
    pub fn out_size(&self) -> (usize, usize) {
        self.opts
            .size
            .unwrap_or((self.info.height, self.info.width))
    }

    /// The frames shown at `timestamps` (seconds, any order, repeats allowed): for each, the
    /// frame whose presentation time lies within `tolerance_s` of it (the nearest if several).
    /// One seek and one forward pass for the whole set, so ask for an episode's frames at once
    /// ([`decode_rgb`] does the same on several cores, into one buffer).
    pub fn frames_at(
        &mut self,
        timestamps: &[f64],
        tolerance_s: f64,
    ) -> Result<Vec<Frame>, VideoError> {
        let targets = self.targets(timestamps)?;
        let (h, w) = self.out_size();
        let n = h * w * 3;
        let mut data = vec![0u8; targets.len() * n];
        let mut times = vec![0.0; targets.len()];
        self.read_sorted(&targets, tolerance_s, &mut data, &mut times)?;
        Ok(timestamps
            .iter()
            .map(|t| {
                let k = targets.partition_point(|x| x < t);
                Frame {
                    height: h,
                    width: w,
                    data: data[k * n..(k + 1) * n].to_vec(),
                    time_s: times[k],
                }
            })
            .collect())
    }

    /// The queries sorted and without repeats (the order a forward pass meets them).
    fn targets(&self, timestamps: &[f64]) -> Result<Vec<f64>, VideoError> {
        if let Some(bad) = timestamps.iter().find(|t| !t.is_finite()) {
            return Err(self.decode_err("reading frames", format!("a timestamp of {bad}")));
        }
        let mut targets = timestamps.to_vec();
        targets.sort_by(f64::total_cmp);
        targets.dedup();
        Ok(targets)
    }

    /// Frame k of sorted, distinct `targets` into `out[k·n..(k+1)·n]` (n bytes a frame at
    /// [`Self::out_size`]) and its presentation time into `times[k]`: one seek before the first,
    /// one forward pass (further back if the seek landed past it).
    fn read_sorted(
        &mut self,
        targets: &[f64],
        tolerance_s: f64,
        out: &mut [u8],
        times: &mut [f64],
    ) -> Result<(), VideoError> {
        if targets.is_empty() {
            return Ok(());
        }
        let mut found: Vec<Option<f64>> = vec![None; targets.len()];
        let mut margin = 0.0;
        loop {
            let from = targets[0] - tolerance_s - margin;
            let at_start = from <= self.start_s;
            self.seek(from)?;
            match self.scan(targets, tolerance_s, at_start, &mut found, out)? {
                Scan::Done => break,
                Scan::Overshot => margin = if margin == 0.0 { 1.0 } else { margin * 2.0 },
            }
        }
        for (t, f) in times.iter_mut().zip(found) {
            *t = f.expect("every target found or an error returned");
        }
        Ok(())
    }

    /// Every frame of the stream in presentation order (for tests and checks; training asks
    /// `frames_at` for an episode's timestamps).
    pub fn all_frames(&mut self) -> Result<Vec<Frame>, VideoError> {
        self.seek(self.start_s - 1.0)?;
        let mut out = Vec::new();
        let (height, width) = self.out_size();
        self.decode_forward(|this, decoded, t| {
            let mut data = vec![0u8; height * width * 3];
            this.convert_into(decoded, t, &mut data)?;
            out.push(Frame {
                height,
                width,
                data,
                time_s: t,
            });
            Ok(true)
        })?;
        Ok(out)
    }

    fn seek(&mut self, to_s: f64) -> Result<(), VideoError> {
        // Before the start means the start: FFmpeg's mov demuxer misreads far-negative targets.
        let ts = (to_s.max(self.start_s) / self.time_base).floor() as i64;
        // Seek within the video stream's own time base to the keyframe at or before `ts`
        // (PyAV's `container.seek(ts, backward=True, stream=...)`); ffmpeg-next only offers the
        // all-streams variant in AV_TIME_BASE units.
        // SAFETY: the context pointer is valid for the lifetime of `self.input`.
        let r = unsafe {
            ff::ffi::av_seek_frame(
                self.input.as_mut_ptr(),
                self.stream as i32,
                ts,
                ff::ffi::AVSEEK_FLAG_BACKWARD,
            )
        };
        if r < 0 {
            return Err(self.decode_err(
                &format!("seeking to {to_s:.6} s"),
                ff::Error::from(r).to_string(),
            ));
        }
        self.decoder.flush();
        Ok(())
    }

    /// Feeds packets of the stream and hands each decoded frame with its presentation time to
    /// `on_frame` until it returns false or the stream ends (the decoder drained).
    fn decode_forward(
        &mut self,
        mut on_frame: impl FnMut(&mut Self, &frame::Video, f64) -> Result<bool, VideoError>,
    ) -> Result<(), VideoError> {
        let mut packet = Packet::empty();
        let mut decoded = frame::Video::empty();
        let mut eof = false;
        loop {
            while self.decoder.receive_frame(&mut decoded).is_ok() {
                let Some(pts) = decoded.pts().or(decoded.timestamp()) else {
                    continue;
                };
                let t = pts as f64 * self.time_base;
                if !on_frame(self, &decoded, t)? {
                    return Ok(());
                }
            }
            if eof {
                return Ok(());
            }
            match packet.read(&mut self.input) {
                Ok(()) if packet.stream() == self.stream => {
                    if let Err(e) = self.decoder.send_packet(&packet) {
                        return Err(self.decode_err("decoding", e.to_string()));
                    }
                }
                Ok(()) => {}
                Err(ff::Error::Eof) => {
                    if let Err(e) = self.decoder.send_eof() {
                        return Err(self.decode_err("draining the decoder", e.to_string()));
                    }
                    eof = true;
                }
                Err(e) => return Err(self.decode_err("reading packets", e.to_string())),
            }
        }
    }

    fn scan(
        &mut self,
        targets: &[f64],
        tol: f64,
        at_start: bool,
        found: &mut [Option<f64>],
        out: &mut [u8],
    ) -> Result<Scan, VideoError> {
        let n = out.len() / targets.len();
        let mut next = found
            .iter()
            .position(Option::is_none)
            .unwrap_or(targets.len());
        let mut prev: Option<f64> = None;
        let mut first = true;
        let mut overshot = false;
        let mut missing: Option<VideoError> = None;
        self.decode_forward(|this, decoded, t| {
            if std::mem::take(&mut first) && t > targets[next] + tol && !at_start {
                overshot = true;
                return Ok(false);
            }
            while next < targets.len() && t > targets[next] + tol {
                if found[next].is_none() {
                    let nearest = match prev {
                        Some(p) if (targets[next] - p).abs() < (t - targets[next]).abs() => p,
                        _ => t,
                    };
                    missing = Some(this.no_frame(targets[next], tol, Some(nearest), None));
                    return Ok(false);
                }
                next += 1;
            }
            if next == targets.len() {
                return Ok(false);
            }
            let want = targets[next];
            if (t - want).abs() <= tol
                && found[next].is_none_or(|f| (t - want).abs() < (f - want).abs())
            {
                this.convert_into(decoded, t, &mut out[next * n..(next + 1) * n])?;
                found[next] = Some(t);
                if t >= want {
                    next += 1;
                }
            }
            prev = Some(t);
            Ok(next < targets.len())
        })?;
        if overshot {
            return Ok(Scan::Overshot);
        }
        if let Some(e) = missing {
            return Err(e);
        }
        if let Some(k) = found.iter().position(Option::is_none) {
            let past_end = prev.filter(|&p| targets[k] > p);
            return Err(self.no_frame(targets[k], tol, prev, past_end));
        }
        Ok(Scan::Done)
    }

    /// The decoded picture as packed RGB24 into `dst` (PyAV's `to_ndarray(format="rgb24")`:
    /// swscale, bilinear, no colour-space override), at [`Self::out_size`].
    fn convert_into(
        &mut self,
        decoded: &frame::Video,
        t: f64,
        dst: &mut [u8],
    ) -> Result<(), VideoError> {
        let (w, h) = (decoded.width(), decoded.height());
        let (oh, ow) = self.out_size();
        if self.opts.size.is_none() && (h as usize, w as usize) != (oh, ow) {
            return Err(self.decode_err(
                &format!("the frame at {t:.6} s"),
                format!("it is {w}×{h}, the stream's header says {ow}×{oh}"),
            ));
        }
        let key = (decoded.format(), w, h);
        if self.scaler.as_ref().is_none_or(|s| (s.0, s.1, s.2) != key) {
            let ctx = scaling::Context::get(
                key.0,
                w,
                h,
                Pixel::RGB24,
                ow as u32,
                oh as u32,
                scaling::Flags::BILINEAR,
            )
            .map_err(|e| self.decode_err("setting up the RGB conversion", e.to_string()))?;
            self.scaler = Some((key.0, w, h, ctx, frame::Video::empty()));
        }
        let (_, _, _, scaler, rgb) = self.scaler.as_mut().expect("set above");
        if let Err(e) = scaler.run(decoded, rgb) {
            return Err(self.decode_err("converting to RGB", e.to_string()));
        }
        // Rows one by one: swscale's picture has padded rows (stride ≥ width · 3).
        let rgb = &self.scaler.as_ref().expect("set above").4;
        let (stride, row) = (rgb.stride(0), ow * 3);
        let plane = rgb.data(0);
        for (r, out) in dst.chunks_exact_mut(row).take(oh).enumerate() {
            out.copy_from_slice(&plane[r * stride..r * stride + row]);
        }
        Ok(())
    }

    fn decode_err(&self, what: &str, reason: String) -> VideoError {
        VideoError::Decode {
            file: self.file.clone(),
            what: what.into(),
            reason,
        }
    }

    fn no_frame(&self, t: f64, tol: f64, nearest: Option<f64>, last: Option<f64>) -> VideoError {
        VideoError::NoFrame {
            file: self.file.clone(),
            timestamp: t,
            tolerance_s: tol,
            nearest,
            last,
        }
    }
}

/// Frames packed one after another (`len × height × width × 3` bytes), as training holds them.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbFrames {
    /// Rows of every frame.
    pub height: usize,
    /// Columns of every frame.
    pub width: usize,
    /// The pixels, frame after frame.
    pub data: Vec<u8>,
    /// Each frame's presentation time, seconds.
    pub times: Vec<f64>,
    /// The stream's stored `(height, width)` (before any resize).
    pub stored: (usize, usize),
}

/// Fewest queried frames a decoder working beside others gets: each part pays a seek and the
/// frames from its keyframe on.
const MIN_PART: usize = 8;

/// The frames of `file` shown at `timestamps`, as [`VideoReader::frames_at`] finds them, packed in
/// query order. The sorted queries are cut into up to `opts.threads` consecutive parts, each
/// decoded by its own reader (its own seek and pass) on its own core straight into its part of
/// the output; the pixels are the same however many parts.
pub fn decode_rgb(
    file: &Path,
    timestamps: &[f64],
    tolerance_s: f64,
    opts: DecodeOptions,
) -> Result<RgbFrames, VideoError> {
    let mut first = VideoReader::open(file, opts)?;
    let targets = first.targets(timestamps)?;
    let (height, width) = first.out_size();
    let stored = (first.info.height, first.info.width);
    let n = height * width * 3;
    let mut data = vec![0u8; targets.len() * n];
    advise_huge_pages(&mut data);
    let mut times = vec![0.0; targets.len()];
    let cores = match opts.threads {
        0 => std::thread::available_parallelism().map_or(1, |c| c.get()),
        t => t,
    };
    let parts = cores.min(targets.len() / MIN_PART).max(1);
    if parts == 1 {
        first.read_sorted(&targets, tolerance_s, &mut data, &mut times)?;
    } else {
        drop(first);
        let per = targets.len().div_ceil(parts);
        let results: Vec<Result<(), VideoError>> = std::thread::scope(|scope| {
            let handles: Vec<_> = targets
                .chunks(per)
                .zip(data.chunks_mut(per * n))
                .zip(times.chunks_mut(per))
                .map(|((part, out), at)| {
                    scope.spawn(move || {
                        VideoReader::open(file, opts)?.read_sorted(part, tolerance_s, out, at)
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("a decoder thread panicked"))
                .collect()
        });
        // The earliest part's error is the one a single pass would have met first.
        results.into_iter().collect::<Result<Vec<()>, _>>()?;
    }
    if targets.len() == timestamps.len() && targets.iter().zip(timestamps).all(|(a, b)| a == b) {
        return Ok(RgbFrames {
            height,
            width,
            data,
            times,
            stored,
        });
    }
    let mut ordered = Vec::with_capacity(timestamps.len() * n);
    let mut at = Vec::with_capacity(timestamps.len());
    for t in timestamps {
        let k = targets.partition_point(|x| x < t);
        ordered.extend_from_slice(&data[k * n..(k + 1) * n]);
        at.push(times[k]);
    }
    Ok(RgbFrames {
        height,
        width,
        data: ordered,
        times: at,
        stored,
    })
}

/// Asks the kernel to back a large fresh buffer with huge pages where it allows them
/// (`transparent_hugepage=madvise`): an episode at 640×480 is hundreds of MB, and faulting it in
/// 4 KiB at a time costs a fifth of the decode. A hint only: the pixels do not depend on it.
fn advise_huge_pages(buf: &mut [u8]) {
    const HUGE: usize = 2 << 20;
    let start = buf.as_mut_ptr() as usize;
    let aligned = start.next_multiple_of(HUGE);
    let end = (start + buf.len()) / HUGE * HUGE;
    if end > aligned {
        // SAFETY: the range lies inside `buf`, which this call borrows mutably; madvise with
        // MADV_HUGEPAGE changes no contents and its failure is harmless.
        unsafe {
            libc::madvise(
                aligned as *mut libc::c_void,
                end - aligned,
                libc::MADV_HUGEPAGE,
            );
        }
    }
}
