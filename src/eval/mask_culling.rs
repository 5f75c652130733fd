//! Culling of predicted points by a scene's masks, in place of DTU's observation masks: a
//! point that any view sees (in front of the camera, inside the image) outside its mask dilated
//! by a few pixels is dropped, as NeuS and 2DGS do. `idr eval --data` and the Chamfer column of
//! RUN/eval.csv both cull through [`MaskCulling`], so they agree on the same mesh.

use glam::{DMat4, DVec3};

use crate::camera::Camera;
use crate::data::{Mask, Scene};

/// The dilation, in pixels, that `idr eval --dilation` and periodic evaluation default to.
pub const DEFAULT_DILATION: u32 = 12;

pub use crate::data::image::dilate;

/// A scene's cameras and dilated masks (the views with a mask; views without one cull
/// nothing), ready to cull points in world coordinates.
#[derive(Clone, Debug)]
pub struct MaskCulling {
    /// World → normalised space (the inverse of the scene's `scale_mat`).
    to_normalised: DMat4,
    views: Vec<(Camera, Mask)>,
}

impl MaskCulling {
    /// The masks of `scene` dilated by `dilation` pixels.
    pub fn new(scene: &Scene, dilation: u32) -> Self {
        MaskCulling {
            to_normalised: scene.scale_mat.inverse(),
            views: scene
                .views
                .iter()
                .filter_map(|v| v.mask.as_ref().map(|m| (v.camera, dilate(m, dilation))))
                .collect(),
        }
    }

    /// Whether no view has a mask (nothing is culled).
    pub fn is_empty(&self) -> bool {
        self.views.is_empty()
    }

    /// The world `points` that no view sees outside its dilated mask.
    pub fn cull(&self, points: &[DVec3]) -> Vec<DVec3> {
        use rayon::prelude::*;
        points
            .par_iter()
            .copied()
            .filter(|&p| {
                let x = self.to_normalised.transform_point3(p);
                self.views.iter().all(|(camera, m)| {
                    camera
                        .pixel_of(x, m.width, m.height)
                        .is_none_or(|(c, r)| m.get(c, r))
                })
            })
            .collect()
    }
}
