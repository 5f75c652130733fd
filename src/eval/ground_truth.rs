//! The ground truth that periodic evaluation scores a training run against (the Chamfer column
//! of RUN/eval.csv): the reference's evaluation points, the Chamfer settings, and the culling by
//! the scene's masks that `idr eval --data` applies, measured through the same
//! [`mesh_chamfer`] so that both give one figure for one mesh; and the reference's detail
//! spectrum at [`PERIODIC_LEVELS`] for the resolved-scale column ([`super::resolved_scale`]).

use glam::DVec3;

use super::chamfer::{evaluation_points, mesh_chamfer, ChamferOptions, Culling};
use super::mask_culling::MaskCulling;
use super::observed::{Observation, ObservedReference};
use super::resolved_scale::{multiscale, reference_spectrum, Multiscale, PERIODIC_LEVELS};
use crate::mesh::mesh_spectrum::MeshSpectrum;
use crate::mesh::TriMesh;

/// A reference surface, sampled once, with the settings every evaluation against it uses.
#[derive(Clone, Debug)]
pub struct GroundTruth {
    /// Evaluation points of the reference (world).
    pub points: Vec<DVec3>,
    pub options: ChamferOptions,
    /// The masks that cull the predicted points, when the scene has them.
    pub culling: Option<MaskCulling>,
    /// With it, both point sets are restricted to the parts the scene's views observed (the
    /// reference's points already are).
    pub observed: Option<ObservedReference>,
    /// The reference's spectrum, or why it has none.
    pub spectrum: Result<MeshSpectrum, String>,
}

impl GroundTruth {
    /// `reference` (mesh or point cloud, world) sampled with `options` (its points restricted
    /// to what `observed` sees, when given), its spectrum taken.
    pub fn new(
        reference: &TriMesh,
        options: ChamferOptions,
        culling: Option<MaskCulling>,
        observed: Option<Observation>,
    ) -> Self {
        let sampled = evaluation_points(reference, &options);
        let observed = observed.and_then(|o| ObservedReference::new(&o, &sampled, options.density));
        GroundTruth {
            points: match &observed {
                Some(o) => o.points().to_vec(),
                None => sampled,
            },
            options,
            culling: culling.filter(|c| !c.is_empty()),
            observed,
            spectrum: reference_spectrum(reference, PERIODIC_LEVELS),
        }
    }

    /// The multiscale comparison of `predicted` (world) with the reference.
    pub fn multiscale(&self, predicted: &TriMesh) -> Multiscale {
        match &self.spectrum {
            Ok(reference) => multiscale(predicted, reference, PERIODIC_LEVELS),
            Err(reason) => Multiscale::NotAvailable(reason.clone()),
        }
    }

    /// The overall Chamfer distance of `predicted` (world), culled; `None` when undefined.
    pub fn chamfer(&self, predicted: &TriMesh) -> Option<f64> {
        mesh_chamfer(
            predicted,
            &self.points,
            &self.options,
            Culling {
                masks: self.culling.as_ref(),
                observed: self.observed.as_ref(),
            },
        )
        .result
        .overall
    }
}
