//! Resizing packed RGB frames with the same swscale bilinear filter a video is resized with at
//! decode, so frames from HDF5, from the simulator's renderer and from videos reach a policy
//! trained at a smaller size through one kind of filter.

use ff::frame;
use ff::software::scaling;
use ff::util::format::Pixel;
use ffmpeg_next as ff;

use crate::{init, VideoError};

/// A reusable bilinear resize from one `(height, width)` to another.
pub struct Resizer {
    from: (usize, usize),
    to: (usize, usize),
    scaler: scaling::Context,
    src: frame::Video,
    dst: frame::Video,
}

impl Resizer {
    /// A resizer of packed RGB24 frames `from` → `to`, both `(height, width)`.
    pub fn new(from: (usize, usize), to: (usize, usize)) -> Result<Resizer, VideoError> {
        init();
        let err = |reason: String| VideoError::Resize { from, to, reason };
        if [from.0, from.1, to.0, to.1].contains(&0) {
            return Err(err("a size of zero".into()));
        }
        let scaler = scaling::Context::get(
            Pixel::RGB24,
            from.1 as u32,
            from.0 as u32,
            Pixel::RGB24,
            to.1 as u32,
            to.0 as u32,
            scaling::Flags::BILINEAR,
        )
        .map_err(|e| err(e.to_string()))?;
        Ok(Resizer {
            from,
            to,
            scaler,
            src: frame::Video::new(Pixel::RGB24, from.1 as u32, from.0 as u32),
            dst: frame::Video::empty(),
        })
    }

    /// `from`-sized packed RGB `src` resized into `to`-sized packed `dst`.
    pub fn resize_into(&mut self, src: &[u8], dst: &mut [u8]) -> Result<(), VideoError> {
        let (h, w) = self.from;
        let (oh, ow) = self.to;
        if src.len() != h * w * 3 || dst.len() != oh * ow * 3 {
            return Err(VideoError::Resize {
                from: self.from,
                to: self.to,
                reason: format!(
                    "{} bytes in and {} out, expected {} and {}",
                    src.len(),
                    dst.len(),
                    h * w * 3,
                    oh * ow * 3
                ),
            });
        }
        let stride = self.src.stride(0);
        let plane = self.src.data_mut(0);
        for (r, row) in src.chunks_exact(w * 3).enumerate() {
            plane[r * stride..r * stride + w * 3].copy_from_slice(row);
        }
        self.scaler
            .run(&self.src, &mut self.dst)
            .map_err(|e| VideoError::Resize {
                from: self.from,
                to: self.to,
                reason: e.to_string(),
            })?;
        let stride = self.dst.stride(0);
        let plane = self.dst.data(0);
        for (r, row) in dst.chunks_exact_mut(ow * 3).enumerate() {
            row.copy_from_slice(&plane[r * stride..r * stride + ow * 3]);
        }
        Ok(())
    }

    /// `src` resized, as a new buffer.
    pub fn resize(&mut self, src: &[u8]) -> Result<Vec<u8>, VideoError> {
        let mut out = vec![0u8; self.to.0 * self.to.1 * 3];
        self.resize_into(src, &mut out)?;
        Ok(out)
    }
}
