//! Camera streams, read one frame at a time: a dataset's images never all sit in memory.

use std::path::PathBuf;

use demospeedup_video::{DecodeOptions, VideoError, VideoReader, TOLERANCE_S};

use crate::error::DataError;

/// LeRobot's prefix for camera features (`observation.images.top`).
pub const LEROBOT_IMAGE_PREFIX: &str = "observation.images.";

/// True when `want` names camera `have`: the same name, or one is LeRobot's key for the other's
/// short name (`observation.images.top` and `top`), so one `--camera` works across formats and
/// in the simulator.
pub fn camera_matches(have: &str, want: &str) -> bool {
    fn short(n: &str) -> &str {
        n.strip_prefix(LEROBOT_IMAGE_PREFIX).unwrap_or(n)
    }
    short(have) == short(want)
}

/// An RGB image, row-major `height × width × 3`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
    /// `height × width × 3` bytes.
    pub data: Vec<u8>,
}

/// Where a stream's frames live.
#[derive(Debug, Clone, PartialEq)]
pub enum CameraSource {
    /// An HDF5 dataset `(T, H, W, 3)` of uint8 (ACT raw images, robomimic `obs/*_image`).
    Hdf5Raw {
        /// The HDF5 file.
        file: PathBuf,
        /// Path of the dataset inside it.
        dataset: String,
    },
    /// ACT's compressed variant: `(T, max_len)` zero-padded JPEG bytes with their lengths.
    Hdf5Jpeg {
        /// The HDF5 file.
        file: PathBuf,
        /// Path of the dataset inside it.
        dataset: String,
        /// Encoded length of each frame (`/compress_len` row).
        lengths: Vec<usize>,
    },
    /// Frames held in memory (`frames × height × width × 3`), e.g. just rendered by the simulator.
    Memory {
        /// The pixels.
        pixels: std::sync::Arc<Vec<u8>>,
    },
    /// A LeRobot video file; frame k of the episode is the one shown at
    /// `from_timestamp + k / fps` (within LeRobot's 1e-4 s).
    Video {
        /// The mp4 file.
        file: PathBuf,
        /// Start of this episode inside the file, seconds.
        from_timestamp: f64,
        /// The dataset's frame rate.
        fps: f64,
        /// The episode's index, for error messages.
        episode: usize,
    },
}

/// One camera of one episode.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraStream {
    /// Camera name (`top`, `observation.images.top`, `agentview_image`).
    pub name: String,
    /// Image height.
    pub height: usize,
    /// Image width.
    pub width: usize,
    /// Number of frames in the source.
    pub frames: usize,
    /// Where they are.
    pub source: CameraSource,
    /// For derived episodes: the source frame shown at each position.
    pub frame_map: Option<Vec<usize>>,
}

impl CameraStream {
    /// Number of frames this stream shows.
    pub fn len(&self) -> usize {
        self.frame_map.as_ref().map_or(self.frames, Vec::len)
    }
    /// True without frames.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The same camera showing source frames `rows` in order (replicate-before-downsample export).
    pub fn remap(&self, rows: &[usize]) -> CameraStream {
        let map = rows
            .iter()
            .map(|&r| self.frame_map.as_ref().map_or(r, |m| m[r]))
            .collect();
        CameraStream {
            frame_map: Some(map),
            ..self.clone()
        }
    }

    /// Decodes frame t (reads only that frame from disk).
    pub fn frame(&self, t: usize) -> Result<Image, DataError> {
        let src = match &self.frame_map {
            Some(m) => *m.get(t).ok_or_else(|| self.out_of_range(t))?,
            None => t,
        };
        if src >= self.frames {
            return Err(self.out_of_range(t));
        }
        match &self.source {
            CameraSource::Hdf5Raw { file, dataset } => {
                let f =
                    hdf5::File::open(file).map_err(|e| DataError::corrupt(file, "HDF5 file", e))?;
                let ds = f
                    .dataset(dataset)
                    .map_err(|e| DataError::corrupt(file, dataset.clone(), e))?;
                let arr = ds
                    .read_slice::<u8, _, ndarray::Ix4>(ndarray::s![src..src + 1, .., .., ..])
                    .map_err(|e| DataError::corrupt(file, format!("{dataset}[{src}]"), e))?;
                Ok(Image {
                    height: self.height,
                    width: self.width,
                    data: arr.iter().copied().collect(),
                })
            }
            CameraSource::Hdf5Jpeg {
                file,
                dataset,
                lengths,
            } => {
                let f =
                    hdf5::File::open(file).map_err(|e| DataError::corrupt(file, "HDF5 file", e))?;
                let ds = f
                    .dataset(dataset)
                    .map_err(|e| DataError::corrupt(file, dataset.clone(), e))?;
                let row = ds
                    .read_slice_2d::<u8, _>(ndarray::s![src..src + 1, ..])
                    .map_err(|e| DataError::corrupt(file, format!("{dataset}[{src}]"), e))?;
                let bytes: Vec<u8> = row.iter().copied().take(lengths[src]).collect();
                let mut dec = jpeg_decoder::Decoder::new(bytes.as_slice());
                let pixels = dec
                    .decode()
                    .map_err(|e| DataError::corrupt(file, format!("{dataset}[{src}] JPEG"), e))?;
                let info = dec.info().ok_or_else(|| {
                    DataError::corrupt(file, format!("{dataset}[{src}] JPEG"), "no header")
                })?;
                let (h, w) = (info.height as usize, info.width as usize);
                let data = match info.pixel_format {
                    jpeg_decoder::PixelFormat::RGB24 => pixels,
                    jpeg_decoder::PixelFormat::L8 => {
                        pixels.iter().flat_map(|&v| [v, v, v]).collect()
                    }
                    other => {
                        return Err(DataError::invalid(
                            file,
                            format!("{dataset}[{src}]"),
                            "an RGB or grey JPEG",
                            format!("{other:?}"),
                        ))
                    }
                };
                Ok(Image {
                    height: h,
                    width: w,
                    data,
                })
            }
            CameraSource::Memory { pixels } => {
                let n = self.height * self.width * 3;
                let data = pixels
                    .get(src * n..(src + 1) * n)
                    .ok_or_else(|| self.out_of_range(t))?
                    .to_vec();
                Ok(Image {
                    height: self.height,
                    width: self.width,
                    data,
                })
            }
            CameraSource::Video { .. } => Ok(self.decode_video(&[src])?.remove(0)),
        }
    }

    /// Source frames `src` of a video camera, in one seek and one forward pass, each checked
    /// against the stream's size.
    fn decode_video(&self, src: &[usize]) -> Result<Vec<Image>, DataError> {
        let CameraSource::Video {
            file,
            from_timestamp,
            fps,
            episode,
        } = &self.source
        else {
            unreachable!("called for video cameras only")
        };
        let at = |k: usize| from_timestamp + k as f64 / fps;
        let times: Vec<f64> = src.iter().map(|&k| at(k)).collect();
        let map_err = |e: VideoError| match e {
            VideoError::NoFrame {
                timestamp,
                tolerance_s,
                ..
            } => {
                let k = src[times.iter().position(|&t| t == timestamp).unwrap_or(0)];
                DataError::invalid(
                    file,
                    format!("{} frame {k} of episode {episode}", self.name),
                    format!("a video frame at {timestamp:.6} s (±{tolerance_s} s)"),
                    e.found_instead().unwrap_or_default(),
                )
            }
            VideoError::Open { reason, .. } => DataError::corrupt(
                file,
                format!("camera `{}` video of episode {episode}", self.name),
                format!("cannot open it: {reason}"),
            ),
            VideoError::Decode { what, reason, .. } => DataError::corrupt(
                file,
                format!("camera `{}` video of episode {episode}, {what}", self.name),
                reason,
            ),
            VideoError::Encode { reason, .. } => DataError::corrupt(file, "video", reason),
        };
        if !file.is_file() {
            return Err(DataError::invalid(
                file,
                format!("camera `{}` of episode {episode}", self.name),
                "its video file (meta/info.json `video_path`)",
                "no such file",
            ));
        }
        let mut reader = VideoReader::open(file, DecodeOptions::default()).map_err(map_err)?;
        let frames = reader.frames_at(&times, TOLERANCE_S).map_err(map_err)?;
        frames
            .into_iter()
            .zip(src)
            .map(|(f, &k)| {
                if (f.height, f.width) != (self.height, self.width) {
                    return Err(DataError::invalid(
                        file,
                        format!("{} frame {k} of episode {episode}", self.name),
                        format!("a {}×{} image (meta/info.json)", self.height, self.width),
                        format!("{}×{}", f.height, f.width),
                    ));
                }
                Ok(Image {
                    height: f.height,
                    width: f.width,
                    data: f.data,
                })
            })
            .collect()
    }

    /// Every frame this stream shows, `len × height × width × 3` bytes (a raw HDF5 camera is
    /// read in one go). Frames of another size than the stream's are an error.
    pub fn read_all(&self) -> Result<Vec<u8>, DataError> {
        let n = self.height * self.width * 3;
        let map = |src: &[u8]| -> Vec<u8> {
            match &self.frame_map {
                Some(m) => m
                    .iter()
                    .flat_map(|&r| &src[r * n..(r + 1) * n])
                    .copied()
                    .collect(),
                None => src[..self.frames * n].to_vec(),
            }
        };
        match &self.source {
            CameraSource::Hdf5Raw { file, dataset } => {
                if let Some(&bad) = self.frame_map.iter().flatten().find(|&&r| r >= self.frames) {
                    return Err(self.out_of_range(bad));
                }
                let f =
                    hdf5::File::open(file).map_err(|e| DataError::corrupt(file, "HDF5 file", e))?;
                let ds = f
                    .dataset(dataset)
                    .map_err(|e| DataError::corrupt(file, dataset.clone(), e))?;
                let arr = crate::act_hdf5::read_bounded::<u8>(&ds, file, dataset)?;
                if arr.len() != self.frames * n {
                    return Err(DataError::invalid(
                        file,
                        dataset.clone(),
                        format!("{} × {}×{}×3 bytes", self.frames, self.height, self.width),
                        format!("{} bytes", arr.len()),
                    ));
                }
                Ok(map(&arr))
            }
            CameraSource::Memory { pixels } if pixels.len() >= self.frames * n => Ok(map(pixels)),
            _ => self.read_range(0..self.len()),
        }
    }

    /// Frames `rows` of this stream, `rows.len() × height × width × 3` bytes: a video decodes
    /// them in one seek and pass (not one open and seek per frame), the other sources frame by
    /// frame. Frames of another size than the stream's are an error.
    pub fn read_range(&self, rows: std::ops::Range<usize>) -> Result<Vec<u8>, DataError> {
        let n = self.height * self.width * 3;
        let mut out = Vec::with_capacity(rows.len() * n);
        if let CameraSource::Video { .. } = self.source {
            let mut src = Vec::with_capacity(rows.len());
            for t in rows {
                let r = self
                    .frame_map
                    .as_ref()
                    .map_or(Some(t), |m| m.get(t).copied());
                src.push(
                    r.filter(|&r| r < self.frames)
                        .ok_or_else(|| self.out_of_range(t))?,
                );
            }
            for img in self.decode_video(&src)? {
                out.extend(img.data);
            }
            return Ok(out);
        }
        for t in rows {
            let img = self.frame(t)?;
            if (img.height, img.width) != (self.height, self.width) {
                return Err(DataError::invalid(
                    &self.file(),
                    format!("{}[{t}]", self.name),
                    format!("a {}×{} image", self.height, self.width),
                    format!("{}×{}", img.height, img.width),
                ));
            }
            out.extend(img.data);
        }
        Ok(out)
    }

    /// The file the frames come from (`<memory>` for rendered ones), for error messages.
    fn file(&self) -> PathBuf {
        match &self.source {
            CameraSource::Hdf5Raw { file, .. }
            | CameraSource::Hdf5Jpeg { file, .. }
            | CameraSource::Video { file, .. } => file.clone(),
            CameraSource::Memory { .. } => PathBuf::from("<memory>"),
        }
    }

    fn out_of_range(&self, t: usize) -> DataError {
        DataError::invalid(
            &self.file(),
            self.name.clone(),
            format!("a frame index < {}", self.len()),
            t,
        )
    }
}
