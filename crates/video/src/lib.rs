//! Camera videos in and out through FFmpeg (Debian's libavcodec: libdav1d for AV1, H.264 and
//! HEVC to decode; libsvtav1 or libx264 to encode).
//!
//! Frames are found by presentation time the way LeRobot finds them (the frame within
//! `tolerance_s` of each query, else an error naming the timestamp), and converted to RGB the way
//! PyAV converts them (swscale, bilinear, the frame's own colour space), so a LeRobot dataset
//! decodes here to the pixels its own loader sees. One job only: no dataset types live here.

mod decode;
mod encode;
mod resize;

use std::path::PathBuf;
use std::sync::Once;

pub use decode::{decode_rgb, probe, DecodeOptions, RgbFrames, VideoInfo, VideoReader};
pub use encode::{EncodeOptions, VideoCodec, VideoWriter};
pub use resize::Resizer;

/// LeRobot's tolerance between a queried timestamp and the frame's presentation time, seconds.
pub const TOLERANCE_S: f64 = 1e-4;

/// One decoded RGB frame, row-major `height × width × 3`.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
    /// `height × width × 3` bytes, packed (no row padding).
    pub data: Vec<u8>,
    /// Presentation time, seconds.
    pub time_s: f64,
}

/// What went wrong, with the file it happened in.
#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    /// The file could not be opened or holds no video stream.
    #[error("{}: cannot open the video: {reason}", file.display())]
    Open {
        /// The video file.
        file: PathBuf,
        /// FFmpeg's words.
        reason: String,
    },
    /// The stream could not be read or decoded (truncated, corrupt, unsupported).
    #[error("{}: {what}: {reason}", file.display())]
    Decode {
        /// The video file.
        file: PathBuf,
        /// What was being done.
        what: String,
        /// FFmpeg's words.
        reason: String,
    },
    /// No frame lies within the tolerance of a queried timestamp.
    #[error("{}: no frame within ±{tolerance_s} s of {timestamp:.6} s ({})", file.display(), nearest_text(*nearest, *last))]
    NoFrame {
        /// The video file.
        file: PathBuf,
        /// The queried presentation time, seconds.
        timestamp: f64,
        /// The tolerance used.
        tolerance_s: f64,
        /// The decoded frame nearest to the query, seconds, if any was decoded.
        nearest: Option<f64>,
        /// The last frame's time when the query lies past the end of the stream.
        last: Option<f64>,
    },
    /// Frames could not be resized.
    #[error("cannot resize {}×{} frames to {}×{}: {reason}", from.1, from.0, to.1, to.0)]
    Resize {
        /// `(height, width)` in.
        from: (usize, usize),
        /// `(height, width)` out.
        to: (usize, usize),
        /// FFmpeg's words, or ours.
        reason: String,
    },
    /// The encoder refused the settings or a frame.
    #[error("{}: cannot encode: {reason}", file.display())]
    Encode {
        /// The video file being written.
        file: PathBuf,
        /// FFmpeg's words, or ours.
        reason: String,
    },
}

impl VideoError {
    /// For `NoFrame`: what the stream holds instead (the nearest frame, or where it ends).
    pub fn found_instead(&self) -> Option<String> {
        match self {
            VideoError::NoFrame { nearest, last, .. } => Some(nearest_text(*nearest, *last)),
            _ => None,
        }
    }
}

fn nearest_text(nearest: Option<f64>, last: Option<f64>) -> String {
    match (last, nearest) {
        (Some(l), _) => format!("the video ends with a frame at {l:.6} s"),
        (None, Some(n)) => format!("the nearest frame is at {n:.6} s"),
        (None, None) => "no frame was decoded".into(),
    }
}

/// Registers FFmpeg once and keeps its log to errors (its warnings would interleave with our
/// progress lines; every failure reaches the caller as a `VideoError`).
fn init() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let _ = ffmpeg_next::init();
        ffmpeg_next::util::log::set_level(ffmpeg_next::util::log::Level::Fatal);
    });
}
