//! Camera streams, read one frame at a time: a dataset's images never all sit in memory.

use std::path::PathBuf;

use demospeedup_video::{decode_rgb, DecodeOptions, Resizer, VideoError, TOLERANCE_S};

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
            CameraSource::Video { .. } => Ok(Image {
                height: self.height,
                width: self.width,
                data: self.decode_video(&[src], DecodeOptions::default())?,
            }),
        }
    }

    /// Source frames `src` of a video camera, packed, in one seek and forward pass per decoder
    /// (`opts.threads` of them side by side), at `opts.size` if given; the stored size is checked
    /// against the stream's.
    fn decode_video(&self, src: &[usize], opts: DecodeOptions) -> Result<Vec<u8>, DataError> {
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
            e @ (VideoError::Encode { .. } | VideoError::Resize { .. }) => {
                DataError::corrupt(file, "video", e)
            }
        };
        if !file.is_file() {
            return Err(DataError::invalid(
                file,
                format!("camera `{}` of episode {episode}", self.name),
                "its video file (meta/info.json `video_path`)",
                "no such file",
            ));
        }
        let frames = decode_rgb(file, &times, TOLERANCE_S, opts).map_err(map_err)?;
        if frames.stored != (self.height, self.width) {
            return Err(DataError::invalid(
                file,
                format!("camera `{}` video of episode {episode}", self.name),
                format!("{}×{} frames (meta/info.json)", self.height, self.width),
                format!("{}×{}", frames.stored.0, frames.stored.1),
            ));
        }
        Ok(frames.data)
    }

    /// Every frame this stream shows, `len × height × width × 3` bytes (a raw HDF5 camera is
    /// read in one go). Frames of another size than the stream's are an error.
    pub fn read_all(&self) -> Result<Vec<u8>, DataError> {
        self.read_all_with(DecodeOptions::default())
    }

    /// Every frame this stream shows at `opts.size` (`len × h × w × 3` bytes; the stream's size
    /// if none): a video is resized while it decodes, on `opts.threads` decoders, the other
    /// sources read and then resized with the same bilinear filter.
    pub fn read_all_with(&self, opts: DecodeOptions) -> Result<Vec<u8>, DataError> {
        match &self.source {
            CameraSource::Video { .. } => self.read_range_with(0..self.len(), opts),
            _ => self.resized(self.read_stored()?, opts),
        }
    }

    /// Packed frames at the stored size resized to `opts.size`, frame by frame.
    fn resized(&self, frames: Vec<u8>, opts: DecodeOptions) -> Result<Vec<u8>, DataError> {
        let from = (self.height, self.width);
        let Some(to) = opts.size.filter(|&to| to != from) else {
            return Ok(frames);
        };
        let err = |e: VideoError| {
            DataError::invalid(&self.file(), self.name.clone(), "frames to resize", e)
        };
        let mut r = Resizer::new(from, to).map_err(err)?;
        let n = to.0 * to.1 * 3;
        let mut out = vec![0u8; frames.len() / (from.0 * from.1 * 3) * n];
        for (src, dst) in frames
            .chunks_exact(from.0 * from.1 * 3)
            .zip(out.chunks_exact_mut(n))
        {
            r.resize_into(src, dst).map_err(err)?;
        }
        Ok(out)
    }

    /// Every frame at the stored size.
    fn read_stored(&self) -> Result<Vec<u8>, DataError> {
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
        self.read_range_with(rows, DecodeOptions::default())
    }

    /// Frames `rows` at `opts.size`, as [`Self::read_all_with`] reads them.
    pub fn read_range_with(
        &self,
        rows: std::ops::Range<usize>,
        opts: DecodeOptions,
    ) -> Result<Vec<u8>, DataError> {
        let n = self.height * self.width * 3;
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
            return self.decode_video(&src, opts);
        }
        let mut out = Vec::with_capacity(rows.len() * n);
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
        self.resized(out, opts)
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
