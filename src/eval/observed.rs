//! The observed parts of a reference surface, in place of DTU's observation masks (ObsMask):
//! DTU scores only what its structured-light scans saw from the camera positions, so the back
//! of an object that no camera sees counts neither way. For a scene with a reference *mesh*
//! (e.g. `idr synth`'s gt_mesh.ply, whose `--layout dtu` cameras see one side) the same rule
//! is applied by ray casting against the reference:
//! - a point p is **seen** by a view when it projects into the view's image in front of the
//!   camera c and the reference surface crosses the segment from c to p nowhere nearer to c
//!   than ‖p − c‖ − s, for a slack s;
//! - reference points count when some view sees them with s = the sampling density d (they lie
//!   on the surface; the slack absorbs the hit on their own triangle);
//! - predicted points count when some view sees them with s = max_dist: a point hidden behind
//!   the reference surface by more than the Chamfer cut-off from every view is in a part no
//!   camera observed (a wrong back is dropped), while a point in front of the reference — a
//!   floater — or just behind it — a surface too deep — is seen and scored.

use glam::{DMat4, DVec3};
use rayon::prelude::*;

use crate::camera::Camera;
use crate::data::Scene;
use crate::mesh::bvh::Bvh;
use crate::mesh::TriMesh;

/// The views of a scene and its reference surface, in the scene's normalised space.
#[derive(Clone, Debug)]
pub struct Observation {
    /// World → normalised space (the inverse of the scene's `scale_mat`).
    to_normalised: DMat4,
    /// World units per normalised unit (`scale_mat` is a similarity).
    scale: f64,
    /// Each view's camera (normalised space) and image size.
    views: Vec<(Camera, u32, u32)>,
    /// The reference surface in normalised space.
    reference: Bvh,
}

impl Observation {
    /// The `views` (cameras in normalised space, image sizes), `scale_mat` (normalised →
    /// world) and the `reference` mesh (world); an error when the reference has no faces (a
    /// point cloud hides nothing) or there are no views.
    pub fn new(
        views: Vec<(Camera, u32, u32)>,
        scale_mat: DMat4,
        reference: &TriMesh,
    ) -> Result<Self, String> {
        if reference.faces.is_empty() {
            return Err(
                "the observed parts need a reference mesh (a point cloud has no faces to hide what is behind them)"
                    .into(),
            );
        }
        if views.is_empty() {
            return Err("the observed parts need at least one view".into());
        }
        let to_normalised = scale_mat.inverse();
        let scale = scale_mat.transform_vector3(DVec3::X).length();
        Ok(Observation {
            to_normalised,
            scale,
            views,
            reference: Bvh::new(&reference.transformed(&to_normalised)),
        })
    }

    /// [`Observation::new`] with the views of `scene`.
    pub fn of_scene(scene: &Scene, reference: &TriMesh) -> Result<Self, String> {
        let views = scene
            .views
            .iter()
            .map(|v| (v.camera, v.image.width, v.image.height))
            .collect();
        Self::new(views, scene.scale_mat, reference)
    }

    /// Whether some view sees the world point `p` with the reference surface no nearer to
    /// its camera than ‖p − c‖ − `slack` (world units) along the way.
    pub fn sees(&self, p: DVec3, slack: f64) -> bool {
        let x = self.to_normalised.transform_point3(p);
        let slack = slack / self.scale;
        self.views.iter().any(|(camera, width, height)| {
            if camera.pixel_of(x, *width, *height).is_none() {
                return false;
            }
            let c = camera.pose.centre;
            let distance = (x - c).length();
            let reach = distance - slack;
            // A point within the slack of the centre: nothing can hide it.
            !(reach > 0.0 && distance > 0.0)
                || self
                    .reference
                    .first_hit(c, (x - c) / distance, reach)
                    .is_none()
        })
    }

    /// The `points` (world) that some view sees with `slack` ([`Observation::sees`]).
    pub fn seen(&self, points: &[DVec3], slack: f64) -> Vec<DVec3> {
        points
            .par_iter()
            .copied()
            .filter(|&p| self.sees(p, slack))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Pose;

    /// A unit-square-ish wall at z = 0 (two triangles over [−1, 1]²) and a camera at z = 3
    /// looking down at it with a 90° field of view.
    fn wall_and_camera() -> (TriMesh, Camera) {
        let wall = TriMesh {
            positions: vec![
                DVec3::new(-1.0, -1.0, 0.0),
                DVec3::new(1.0, -1.0, 0.0),
                DVec3::new(1.0, 1.0, 0.0),
                DVec3::new(-1.0, 1.0, 0.0),
            ],
            faces: vec![[0, 1, 2], [0, 2, 3]],
            ..TriMesh::default()
        };
        let pose = Pose::look_at(DVec3::new(0.0, 0.0, 3.0), DVec3::ZERO, DVec3::Y).unwrap();
        (
            wall,
            Camera::from_intrinsics(50.0, 50.0, 50.0, 50.0, 0.0, pose),
        )
    }

    #[test]
    fn what_lies_behind_the_reference_by_more_than_the_slack_is_not_seen() {
        let (wall, camera) = wall_and_camera();
        // World = normalised × 2 (a similarity), so slacks are in world units.
        let scale_mat = DMat4::from_scale(DVec3::splat(2.0));
        let world = wall.transformed(&scale_mat);
        let o = Observation::new(vec![(camera, 101, 101)], scale_mat, &world).unwrap();
        let on = DVec3::new(0.4, 0.2, 0.0);
        assert!(o.sees(on, 1e-9), "a point on the wall is seen");
        assert!(o.sees(DVec3::new(0.4, 0.2, 1.0), 0.0), "in front of it");
        // 0.1 world units behind the wall: seen with a slack of 0.2, not with 0.05.
        let behind = DVec3::new(0.4, 0.2, -0.1);
        assert!(o.sees(behind, 0.2));
        assert!(!o.sees(behind, 0.05));
        // Outside the image (beyond the 90° field of view) or behind the camera: never.
        assert!(!o.sees(DVec3::new(5.0, 0.0, 2.0), 10.0));
        assert!(!o.sees(DVec3::new(0.0, 0.0, 8.0), 10.0));
        assert_eq!(
            o.seen(&[on, behind, DVec3::new(5.0, 0.0, 2.0)], 0.05),
            vec![on]
        );
    }

    #[test]
    fn a_point_cloud_or_no_view_is_refused() {
        let (wall, camera) = wall_and_camera();
        let cloud = TriMesh {
            faces: Vec::new(),
            ..wall.clone()
        };
        assert!(
            Observation::new(vec![(camera, 10, 10)], DMat4::IDENTITY, &cloud)
                .unwrap_err()
                .contains("reference mesh")
        );
        assert!(Observation::new(Vec::new(), DMat4::IDENTITY, &wall)
            .unwrap_err()
            .contains("view"));
    }
}
