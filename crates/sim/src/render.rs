//! Offscreen rendering of the `top` camera through EGL (Mesa's software renderer on machines
//! without a GPU). Needs Debian's `libegl1 libegl-mesa0 libgl1-mesa-dri` (`scripts/setup.sh
//! --render`); without them creating a camera fails with one clear error and everything else runs
//! state-only.

use mujoco_rs::prelude::*;
use mujoco_rs::renderer::MjRenderer;
use serde::{Deserialize, Serialize};

use crate::env::{AlohaEnv, AlohaModel};
use crate::error::SimError;

/// Rendering quality.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Quality {
    /// The scene's own settings (shadows 4096, 4× MSAA): gym-aloha's pixels, slow on CPU.
    Scene,
    /// No shadows, no MSAA: several times faster, pixels differ from gym-aloha's.
    Fast,
}

/// An offscreen camera on one model.
pub struct Camera {
    renderer: MjRenderer,
    width: usize,
    height: usize,
}

impl Camera {
    /// The model's `top` camera at `width × height`.
    pub fn top(
        model: &AlohaModel,
        width: usize,
        height: usize,
        quality: Quality,
    ) -> Result<Self, SimError> {
        let m = model.mj_model();
        let id = m
            .name_to_id(MjtObjBase::mjOBJ_CAMERA, "top")
            .ok_or_else(|| SimError::Missing {
                path: model.path().to_path_buf(),
                kind: "camera",
                name: "top".into(),
            })?;
        // Fast: the rendering context comes from a copy of the model without shadow map and MSAA
        // (same layout, so the simulation's data renders through it).
        let fast;
        let source = match quality {
            Quality::Scene => m,
            Quality::Fast => {
                let mut copy = m.clone();
                // SAFETY: plain integer fields of mjVisual, read only when the context is created.
                unsafe {
                    let q = &mut copy.ffi_mut().vis.quality;
                    q.shadowsize = 0;
                    q.offsamples = 0;
                }
                fast = copy;
                &fast
            }
        };
        let renderer = MjRenderer::builder()
            .width(width as u32)
            .height(height as u32)
            .camera(MjvCamera::new_fixed(id))
            .build(source)
            .map_err(|e| SimError::Render(format!("{e:?} — offscreen rendering needs EGL: install Debian's libegl1 libegl-mesa0 libgl1-mesa-dri (scripts/setup.sh --render), or record state-only")))?;
        Ok(Self {
            renderer,
            width,
            height,
        })
    }

    /// Image height.
    pub fn height(&self) -> usize {
        self.height
    }
    /// Image width.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Renders the environment's current state: `height × width × 3` RGB bytes, top row first.
    pub fn capture(&mut self, env: &mut AlohaEnv) -> Result<Vec<u8>, SimError> {
        self.renderer
            .sync_data(env.data_mut())
            .map_err(|e| SimError::Render(format!("{e:?}")))?;
        self.renderer
            .render()
            .map_err(|e| SimError::Render(format!("{e:?}")))?;
        let rgb = self
            .renderer
            .rgb_flat()
            .ok_or_else(|| SimError::Render("RGB output disabled".into()))?;
        Ok(rgb[..self.width * self.height * 3].to_vec())
    }
}
