//! The detail spectrum of a mesh as read from a file, the one path of `idr spectrum`, of the
//! multiscale comparison of `idr eval --gt` and of periodic evaluation:
//! - a mesh that already has subdivision connectivity — the nested vertex numbering and face
//!   order that [`SemiRegularMesh`] gives one of the roots (icosahedron, octahedron, the
//!   terrain grid), as `idr synth` writes its fractal shapes — is used as it is: its own
//!   vertices are the samples, nothing is interpolated;
//! - any other mesh is remeshed semi-regularly ([`super::remesh`]). A remeshed vertex is a point
//!   of the input's piecewise-linear surface, so details at scales near the input's own edge
//!   length ℓ_in are interpolated away: level j is *trusted* only while its mean local scale
//!   ℓ_j ≥ [`TRUSTED_SCALE_PER_EDGE`] · ℓ_in (the finer levels are reported, flagged, and left
//!   out of the power-law fit).

use super::fractal::TERRAIN_ROOT_CELLS;
use super::remesh::{remesh, Projection, Remeshed};
use super::spectrum::{
    detail_loss_level, detail_ratio, spectrum, LevelSpectrum, DETAIL_LOSS_THRESHOLD,
};
use super::subdivision::{icosahedron, octahedron, square_grid, SemiRegularMesh};
use super::TriMesh;

/// Levels with a mean local scale below this many input edge lengths are not trusted (measured
/// on remeshed fractal asteroids against their own spectra: see the README's spectrum
/// section).
pub const TRUSTED_SCALE_PER_EDGE: f64 = 4.0;

/// Where the samples of a spectrum come from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SpectrumSource {
    /// The mesh's own subdivision connectivity, from the named root.
    Native { root: &'static str },
    /// A semi-regular remesh.
    Remeshed {
        projection: Projection,
        /// Finest-level remeshed faces folded against the input.
        folded_faces: usize,
        /// ℓ_in, the input's mean edge length.
        input_edge: f64,
    },
}

/// A spectrum and how far it can be trusted.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshSpectrum {
    pub levels: Vec<LevelSpectrum>,
    pub source: SpectrumSource,
    /// Levels 1..=trusted are resolved by the input (all of them for native connectivity).
    pub trusted: usize,
}

impl MeshSpectrum {
    /// The trusted levels.
    pub fn trusted_levels(&self) -> &[LevelSpectrum] {
        &self.levels[..self.trusted]
    }

    /// One line saying where the samples come from and which levels to trust.
    pub fn describe(&self) -> String {
        let depth = self.levels.len();
        match self.source {
            SpectrumSource::Native { root } => format!(
                "subdivision connectivity of its own ({root} root, {depth} levels): used as it is"
            ),
            SpectrumSource::Remeshed {
                projection,
                input_edge,
                ..
            } => {
                let trust = if self.trusted == depth {
                    "all levels trusted".to_string()
                } else {
                    format!(
                        "levels above {} are finer than {TRUSTED_SCALE_PER_EDGE} input edges and not trusted (left out of the fit)",
                        self.trusted
                    )
                };
                format!(
                    "remeshed to level {depth} by {projection:?} projection (input mean edge {input_edge:.4e}): {trust}"
                )
            }
        }
    }
}

/// The connectivity of `mesh` when its faces are exactly the finest faces that
/// [`SemiRegularMesh`] builds from one of the roots, with as many vertices; the root's name.
pub fn native_subdivision(mesh: &TriMesh) -> Option<(SemiRegularMesh, &'static str)> {
    let roots = [
        ("icosahedron", icosahedron()),
        ("octahedron", octahedron()),
        ("terrain grid", square_grid(TERRAIN_ROOT_CELLS)),
    ];
    roots.into_iter().find_map(|(name, root)| {
        let (f0, f) = (root.faces.len(), mesh.faces.len());
        // F = F₀ · 4^J.
        let depth = (0..=12).find(|&j| f0 << (2 * j) == f)?;
        let srm = SemiRegularMesh::new(root.positions.len(), &root.faces, depth);
        (srm.vertex_count() == mesh.positions.len() && srm.faces[depth] == mesh.faces)
            .then_some((srm, name))
    })
}

/// Mean edge length of `mesh` (each face's three edges; interior edges count twice, which
/// leaves the mean of a closed mesh unchanged); 0 without faces.
pub fn mean_edge_length(mesh: &TriMesh) -> f64 {
    if mesh.faces.is_empty() {
        return 0.0;
    }
    let sum: f64 = (0..mesh.faces.len())
        .map(|f| {
            let [a, b, c] = mesh.triangle(f);
            (b - a).length() + (c - b).length() + (a - c).length()
        })
        .sum();
    sum / (3 * mesh.faces.len()) as f64
}

/// The spectrum of `mesh`: natively when it has subdivision connectivity, else remeshed to
/// `levels` by `projection` (the message says why a mesh cannot be remeshed).
pub fn mesh_spectrum(
    mesh: &TriMesh,
    levels: usize,
    projection: Projection,
) -> Result<MeshSpectrum, String> {
    if let Some((srm, root)) = native_subdivision(mesh) {
        let levels = spectrum(&srm, &mesh.positions);
        return Ok(MeshSpectrum {
            trusted: levels.len(),
            levels,
            source: SpectrumSource::Native { root },
        });
    }
    let Remeshed {
        mesh: srm,
        positions,
        projection,
        folded_faces,
    } = remesh(mesh, levels, projection)?;
    let levels = spectrum(&srm, &positions);
    let input_edge = mean_edge_length(mesh);
    let trusted = levels
        .iter()
        .take_while(|l| l.mean_scale >= TRUSTED_SCALE_PER_EDGE * input_edge)
        .count();
    Ok(MeshSpectrum {
        levels,
        source: SpectrumSource::Remeshed {
            projection,
            folded_faces,
            input_edge,
        },
        trusted,
    })
}

/// A test spectrum against a reference over the levels both trust.
#[derive(Clone, Debug, PartialEq)]
pub struct SpectrumComparison {
    /// mean|d_n|(test) / mean|d_n|(reference), levels 1..=compared.
    pub ratio: Vec<f64>,
    /// The coarsest compared level whose ratio is below [`DETAIL_LOSS_THRESHOLD`], if any.
    pub lost_from: Option<usize>,
    /// The resolved scale: the reference's mean local scale at `lost_from` (details this
    /// size and finer keep less than half the reference's), or, when no level is lost, at the
    /// finest compared level (an upper bound); `None` when no level is compared.
    pub resolved_scale: Option<f64>,
}

/// Compares `test` with `reference` level by level over the levels both trust.
pub fn compare_spectra(test: &MeshSpectrum, reference: &MeshSpectrum) -> SpectrumComparison {
    let compared = test.trusted.min(reference.trusted);
    let ratio = detail_ratio(&test.levels[..compared], &reference.levels[..compared]);
    let lost_from = detail_loss_level(&ratio, DETAIL_LOSS_THRESHOLD);
    let resolved_scale = lost_from
        .or((compared > 0).then_some(compared))
        .map(|j| reference.levels[j - 1].mean_scale);
    SpectrumComparison {
        ratio,
        lost_from,
        resolved_scale,
    }
}
