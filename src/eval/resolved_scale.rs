//! The multiscale comparison of seed 000 for a reconstruction: the predicted mesh and the
//! ground truth, each through [`mesh_spectrum`] (the GT's own subdivision connectivity when it
//! has one, else a semi-regular remesh), their per-level mean |normal detail| and the
//! *resolved scale*: the GT's local scale at the coarsest level where the reconstruction keeps
//! less than half the GT's detail ([`compare_spectra`]). Only closed genus-0 surfaces have such
//! spectra; anything else is "not available (reason)", never an error.

use crate::mesh::mesh_spectrum::{
    compare_spectra, mesh_spectrum, MeshSpectrum, SpectrumComparison,
};
use crate::mesh::remesh::Projection;
use crate::mesh::topology::{euler_characteristic, is_closed, largest_component};
use crate::mesh::TriMesh;

/// Remesh levels of the comparison in periodic evaluation: level 5 has 10 242 vertices, which
/// keeps one comparison within about a second on a coarse extraction (README, evaluation).
pub const PERIODIC_LEVELS: usize = 5;

/// The outcome of a comparison.
#[derive(Clone, Debug, PartialEq)]
pub enum Multiscale {
    Compared {
        test: MeshSpectrum,
        comparison: SpectrumComparison,
    },
    /// Why there is no comparison ("genus 1", "the reference is a point cloud", ...).
    NotAvailable(String),
}

impl Multiscale {
    /// The resolved scale, when compared.
    pub fn resolved_scale(&self) -> Option<f64> {
        match self {
            Multiscale::Compared { comparison, .. } => comparison.resolved_scale,
            Multiscale::NotAvailable(_) => None,
        }
    }
}

/// Why `mesh` has no spectrum before remeshing is tried: no faces, or a closed genus g ≠ 0.
fn precheck(mesh: &TriMesh, what: &str) -> Option<String> {
    if mesh.faces.is_empty() {
        return Some(format!("{what} is a point cloud"));
    }
    if is_closed(mesh) {
        let genus = (2 - euler_characteristic(mesh)) / 2;
        if genus != 0 {
            return Some(format!("genus {genus}"));
        }
    }
    None
}

/// The spectrum of the ground truth (as it is: a GT must be one closed genus-0 surface),
/// remeshed to `levels` if it has no subdivision connectivity; the message says why not.
pub fn reference_spectrum(reference: &TriMesh, levels: usize) -> Result<MeshSpectrum, String> {
    if let Some(reason) = precheck(reference, "the reference") {
        return Err(reason);
    }
    mesh_spectrum(reference, levels, Projection::Auto)
}

/// The comparison of `predicted` (its largest connected component: extraction floaters are
/// left out) with the reference's spectrum, remeshed to `levels`.
pub fn multiscale(predicted: &TriMesh, reference: &MeshSpectrum, levels: usize) -> Multiscale {
    let surface = largest_component(predicted);
    if let Some(reason) = precheck(&surface, "the prediction") {
        return Multiscale::NotAvailable(reason);
    }
    match mesh_spectrum(&surface, levels, Projection::Auto) {
        Ok(test) => Multiscale::Compared {
            comparison: compare_spectra(&test, reference),
            test,
        },
        Err(reason) => Multiscale::NotAvailable(reason),
    }
}
