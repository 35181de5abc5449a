//! Encoding with LeRobot's settings (`encode_video_frames`: libsvtav1, yuv420p, GOP 2, CRF 30,
//! preset 12, through PyAV), RGB converted to YUV by swscale as PyAV's reformatter does.

use std::path::{Path, PathBuf};

use ff::codec::{self, threading};
use ff::software::scaling;
use ff::util::format::Pixel;
use ff::{encoder, format, frame, Dictionary, Packet, Rational};
use ffmpeg_next as ff;

use crate::{init, VideoError};

/// The codecs LeRobot writes (hardware encoders aside).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VideoCodec {
    /// AV1 by libsvtav1, LeRobot's default.
    Av1,
    /// H.264 by libx264, what users switch to when SVT-AV1 starves their recording loop.
    H264,
}

impl VideoCodec {
    /// The codec's name as FFmpeg (and LeRobot's `info.json`) writes it.
    pub fn name(self) -> &'static str {
        match self {
            VideoCodec::Av1 => "av1",
            VideoCodec::H264 => "h264",
        }
    }

    fn encoder(self) -> &'static str {
        match self {
            VideoCodec::Av1 => "libsvtav1",
            VideoCodec::H264 => "libx264",
        }
    }

    /// Parses `av1` / `libsvtav1` / `h264` / `libx264`.
    pub fn parse(s: &str) -> Option<VideoCodec> {
        match s {
            "av1" | "libsvtav1" => Some(VideoCodec::Av1),
            "h264" | "libx264" => Some(VideoCodec::H264),
            _ => None,
        }
    }
}

/// Encoder settings; `Default` is LeRobot's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EncodeOptions {
    /// The codec.
    pub codec: VideoCodec,
    /// Constant rate factor (quality; lower is better).
    pub crf: u32,
    /// Keyframe interval: 2 makes any frame a short decode from its keyframe (random access for
    /// training).
    pub gop: u32,
    /// SVT-AV1's speed preset (LeRobot: 12, the fastest); ignored for H.264.
    pub preset: u32,
    /// Encoder threads; 0 lets the encoder choose.
    pub threads: usize,
}

impl Default for EncodeOptions {
    fn default() -> Self {
        EncodeOptions {
            codec: VideoCodec::Av1,
            crf: 30,
            gop: 2,
            preset: 12,
            threads: 0,
        }
    }
}

/// An mp4 being written, one RGB frame at a time at a constant frame rate.
pub struct VideoWriter {
    file: PathBuf,
    output: format::context::Output,
    encoder: encoder::Video,
    scaler: scaling::Context,
    stream: usize,
    codec_tb: Rational,
    width: usize,
    height: usize,
    next_pts: i64,
    flushed: bool,
}

impl VideoWriter {
    /// Creates `file` (its container from the extension, `.mp4`) for `width × height` frames at
    /// `fps`.
    pub fn create(
        file: &Path,
        width: usize,
        height: usize,
        fps: u32,
        opts: EncodeOptions,
    ) -> Result<VideoWriter, VideoError> {
        init();
        let err = |reason: String| VideoError::Encode {
            file: file.to_path_buf(),
            reason,
        };
        if width == 0 || height == 0 || width % 2 == 1 || height % 2 == 1 || fps == 0 {
            return Err(err(format!(
                "yuv420p needs an even, non-zero width and height and a positive frame rate (got {width}×{height} at {fps} fps)"
            )));
        }
        if opts.codec == VideoCodec::Av1 && (width < 64 || height < 64) {
            return Err(err(format!(
                "libsvtav1 (SVT-AV1 1.4, Debian 12's) encodes frames of at least 64×64 (got {width}×{height}); use H.264 for smaller cameras"
            )));
        }
        let name = opts.codec.encoder();
        let codec = encoder::find_by_name(name)
            .ok_or_else(|| err(format!("this FFmpeg build has no `{name}` encoder")))?;
        let mut output = format::output(&file).map_err(|e| err(e.to_string()))?;
        let global_header = output
            .format()
            .flags()
            .contains(format::flag::Flags::GLOBAL_HEADER);
        let codec_tb = Rational(1, fps as i32);
        let mut ctx = codec::context::Context::new_with_codec(codec);
        ctx.set_threading(threading::Config {
            kind: threading::Type::Frame,
            count: opts.threads,
            ..Default::default()
        });
        let mut enc = ctx.encoder().video().map_err(|e| err(e.to_string()))?;
        enc.set_width(width as u32);
        enc.set_height(height as u32);
        enc.set_format(Pixel::YUV420P);
        enc.set_time_base(codec_tb);
        enc.set_frame_rate(Some(Rational(fps as i32, 1)));
        if global_header {
            enc.set_flags(codec::Flags::GLOBAL_HEADER);
        }
        let mut dict = Dictionary::new();
        dict.set("g", &opts.gop.to_string());
        dict.set("crf", &opts.crf.to_string());
        match opts.codec {
            VideoCodec::Av1 => dict.set("preset", &opts.preset.to_string()),
            // No B-frames: with them a GOP-2 frame can decode only from the keyframe *after* it,
            // and PyAV's keyframe seek in LeRobot then misses it (FrameTimestampError). LeRobot
            // leaves x264's default (3) here; our H.264 files load in LeRobot without errors.
            VideoCodec::H264 => dict.set("bf", "0"),
        }
        let encoder = enc
            .open_with(dict)
            .map_err(|e| err(format!("opening `{name}`: {e}")))?;
        let stream = {
            let mut ost = output.add_stream(codec).map_err(|e| err(e.to_string()))?;
            ost.set_parameters(&encoder);
            // The muxer's time-base hint, as PyAV's `add_stream(codec, rate)` gives it.
            ost.set_time_base(codec_tb);
            ost.index()
        };
        output.write_header().map_err(|e| err(e.to_string()))?;
        let scaler = scaling::Context::get(
            Pixel::RGB24,
            width as u32,
            height as u32,
            Pixel::YUV420P,
            width as u32,
            height as u32,
            scaling::Flags::BILINEAR,
        )
        .map_err(|e| err(e.to_string()))?;
        Ok(VideoWriter {
            file: file.to_path_buf(),
            output,
            encoder,
            scaler,
            stream,
            codec_tb,
            width,
            height,
            next_pts: 0,
            flushed: false,
        })
    }

    /// Appends one packed RGB24 frame (`height × width × 3` bytes).
    pub fn push(&mut self, rgb: &[u8]) -> Result<(), VideoError> {
        let row = self.width * 3;
        if rgb.len() != row * self.height {
            return Err(self.err(format!(
                "frame {} holds {} bytes, expected {}×{}×3 = {}",
                self.next_pts,
                rgb.len(),
                self.height,
                self.width,
                row * self.height
            )));
        }
        let mut src = frame::Video::new(Pixel::RGB24, self.width as u32, self.height as u32);
        let stride = src.stride(0);
        let plane = src.data_mut(0);
        for (r, line) in rgb.chunks_exact(row).enumerate() {
            plane[r * stride..r * stride + row].copy_from_slice(line);
        }
        let mut yuv = frame::Video::empty();
        if let Err(e) = self.scaler.run(&src, &mut yuv) {
            return Err(self.err(e.to_string()));
        }
        yuv.set_pts(Some(self.next_pts));
        self.next_pts += 1;
        if let Err(e) = self.encoder.send_frame(&yuv) {
            return Err(self.err(e.to_string()));
        }
        self.write_packets()
    }

    /// Flushes the encoder and writes the container's index. Without it the file is unusable;
    /// a video without frames is an error.
    pub fn finish(mut self) -> Result<(), VideoError> {
        if self.next_pts == 0 {
            return Err(self.err("no frames to write".into()));
        }
        self.flushed = true;
        if let Err(e) = self.encoder.send_eof() {
            return Err(self.err(e.to_string()));
        }
        self.write_packets()?;
        self.output
            .write_trailer()
            .map_err(|e| self.err(e.to_string()))
    }

    fn write_packets(&mut self) -> Result<(), VideoError> {
        let stream_tb = self
            .output
            .stream(self.stream)
            .expect("the stream added at creation")
            .time_base();
        let mut packet = Packet::empty();
        while self.encoder.receive_packet(&mut packet).is_ok() {
            packet.set_stream(self.stream);
            // FFmpeg 5.1's encoders leave the duration unset; the mp4 muxer then ends the edit
            // list at the last frame's start and demuxers drop that frame.
            if packet.duration() == 0 {
                packet.set_duration(1);
            }
            packet.rescale_ts(self.codec_tb, stream_tb);
            if let Err(e) = packet.write_interleaved(&mut self.output) {
                return Err(self.err(e.to_string()));
            }
        }
        Ok(())
    }

    fn err(&self, reason: String) -> VideoError {
        VideoError::Encode {
            file: self.file.clone(),
            reason,
        }
    }
}

impl Drop for VideoWriter {
    /// A writer dropped unfinished (an error upstream) still ends the encoder's stream: SVT-AV1
    /// hangs in its teardown otherwise. The file is left without its index; callers write into a
    /// staging folder they discard.
    fn drop(&mut self) {
        if self.flushed {
            return;
        }
        // SVT-AV1 1.4 also blocks on a stream ended before its first frame: give it one.
        if self.next_pts == 0 {
            let _ = self.push(&vec![0; self.width * self.height * 3]);
        }
        if self.encoder.send_eof().is_ok() {
            let mut packet = Packet::empty();
            while self.encoder.receive_packet(&mut packet).is_ok() {}
        }
    }
}
