//! The observed parts of a reference surface, in place of DTU's observation masks (ObsMask):
//! DTU scores only what its structured-light scans saw from the camera positions, so the back
//! of an object that no camera sees counts neither way. For a scene with a reference *mesh*
//! (e.g. `idr synth`'s gt_mesh.ply, whose `--layout dtu` cameras see one side) the same rule
//! is applied by ray casting against the reference ([`Observation`]):
//! - a point p is **seen** by a view when it projects into the view's image in front of the
//!   camera c and the reference surface crosses the segment from c to p nowhere nearer to c
//!   than ‖p − c‖ − s, for a slack s; a reference point (on the surface) is observed when some
//!   view sees it with s = the sampling density d;
//! - a predicted point counts when the reference point nearest to it is observed
//!   ([`ObservedReference`]): the observed region of space is the observed surface dilated, as
//!   DTU's ObsMask is, so both sets are cut by one rule — the exact surface keeps exactly the
//!   observed reference points and scores 0, a wrong back next to unobserved reference points
//!   is left out, and a floater nearer to an observed part is scored (beyond the cut-off it
//!   leaves the means anyway).

use glam::{DMat4, DVec3};
use rayon::prelude::*;

use super::nearest::PointIndex;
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
    /// world, a similarity) and the `reference` mesh (world); an error when the reference has
    /// no faces (a point cloud hides nothing), there are no views, or `scale_mat` is singular.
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
        // World units per normalised unit: |det|^(1/3) of the linear part.
        let scale = scale_mat.determinant().abs().cbrt();
        if !(scale.is_finite() && scale > 0.0) {
            return Err(format!(
                "the scene's scale_mat is singular (scale {scale}): nothing is in front of a camera"
            ));
        }
        let to_normalised = scale_mat.inverse();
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

    /// Whether some view sees each of `points` (world) with `slack`, in parallel.
    pub fn seen(&self, points: &[DVec3], slack: f64) -> Vec<bool> {
        points.par_iter().map(|&p| self.sees(p, slack)).collect()
    }
}

/// A reference's evaluation points with, for each, whether it is observed: the points a
/// Chamfer evaluation keeps of the reference, and the rule for the predicted points (module
/// doc).
#[derive(Clone)]
pub struct ObservedReference {
    /// All the reference's points (world), and which are observed.
    index: std::sync::Arc<PointIndex>,
    observed: Vec<bool>,
    /// The observed ones.
    points: Vec<DVec3>,
}

impl std::fmt::Debug for ObservedReference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "ObservedReference({} of {} points observed)",
            self.points.len(),
            self.observed.len()
        )
    }
}

impl ObservedReference {
    /// The `reference` points (world, sampled at `density`, which is the slack of the test)
    /// that `observation` observes; `None` for no points.
    pub fn new(observation: &Observation, reference: &[DVec3], density: f64) -> Option<Self> {
        let index = PointIndex::new(reference)?;
        let observed = observation.seen(reference, density);
        let points = reference
            .iter()
            .zip(&observed)
            .filter(|(_, &o)| o)
            .map(|(&p, _)| p)
            .collect();
        Some(ObservedReference {
            index: std::sync::Arc::new(index),
            observed,
            points,
        })
    }

    /// The observed reference points.
    pub fn points(&self) -> &[DVec3] {
        &self.points
    }

    /// How many reference points there were before the cut.
    pub fn sampled(&self) -> usize {
        self.observed.len()
    }

    /// The `predicted` points (world) whose nearest reference point is observed.
    pub fn cull(&self, predicted: &[DVec3]) -> Vec<DVec3> {
        predicted
            .par_iter()
            .copied()
            .filter(|&p| self.observed[self.index.nearest(p).0])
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
            vec![true, false, false]
        );
        // The reference's points: on the wall (observed) and on a hidden plane 0.5 behind it.
        // A predicted point keeps the flag of its nearest reference point: near the wall it
        // counts, near the hidden plane not.
        let reference: Vec<DVec3> = (0..5)
            .flat_map(|i| {
                let x = 0.2 * i as f64 - 0.4;
                [DVec3::new(x, 0.2, 0.0), DVec3::new(x, 0.2, -0.5)]
            })
            .collect();
        let observed = ObservedReference::new(&o, &reference, 1e-3).unwrap();
        assert_eq!((observed.points().len(), observed.sampled()), (5, 10));
        assert!(observed.points().iter().all(|p| p.z == 0.0));
        let predicted = [DVec3::new(0.1, 0.2, -0.05), DVec3::new(0.1, 0.2, -0.45)];
        assert_eq!(observed.cull(&predicted), vec![predicted[0]]);
        assert!(ObservedReference::new(&o, &[], 1e-3).is_none());
    }

    #[test]
    fn a_point_cloud_no_view_or_a_singular_scale_is_refused() {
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
        assert!(Observation::new(vec![(camera, 10, 10)], DMat4::ZERO, &wall)
            .unwrap_err()
            .contains("singular"));
    }
}
