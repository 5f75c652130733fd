//! `idr bench`: timed runs of the hot paths, printing what they measured (speed is checked
//! here, not in tests, so tests never depend on the machine's speed).

use std::path::Path;
use std::time::Instant;

use crate::data::{load_scene, LoadOptions};
use crate::error::Result;
use crate::mesh::spectrum::spectrum;
use crate::mesh::subdivision::{icosahedron, SemiRegularMesh};
use crate::mesh::wavelet::{forward, inverse};

/// Best of `repeats` runs of `f`, in seconds.
fn best_of(repeats: usize, mut f: impl FnMut()) -> f64 {
    (0..repeats.max(1))
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Scene loading (decode, masks, cameras) of `dir`; returns a report.
pub fn bench_load(dir: &Path, options: &LoadOptions, repeats: usize) -> Result<String> {
    let scene = load_scene(dir, options)?;
    let (w, h) = (scene.views[0].image.width, scene.views[0].image.height);
    let mut failure = None;
    let seconds = best_of(repeats, || {
        if let Err(e) = load_scene(dir, options) {
            failure = Some(e);
        }
    });
    if let Some(e) = failure {
        return Err(e);
    }
    Ok(format!(
        "load {}: {} views of {w}x{h}, best of {repeats}: {seconds:.3} s ({} rayon threads)",
        dir.display(),
        scene.views.len(),
        rayon::current_num_threads()
    ))
}

/// Subdivision, forward + inverse transform and spectrum of an icosphere at `levels`.
pub fn bench_wavelet(levels: usize, repeats: usize) -> String {
    let ico = icosahedron();
    let mut mesh = None;
    let build = best_of(repeats, || {
        mesh = Some(SemiRegularMesh::new(12, &ico.faces, levels))
    });
    let mesh = mesh.expect("built at least once");
    let positions = mesh.subdivide_positions(&ico.positions);
    let mut details = None;
    let fwd = best_of(repeats, || details = Some(forward(&mesh, &positions)));
    let details = details.expect("ran at least once");
    let inv = best_of(repeats, || {
        std::hint::black_box(inverse(&mesh, &details));
    });
    let spec = best_of(repeats, || {
        std::hint::black_box(spectrum(&mesh, &positions));
    });
    format!(
        "wavelet: level-{levels} icosphere, {} vertices, best of {repeats}: hierarchy + stencils {build:.3} s, \
         forward {fwd:.4} s, inverse {inv:.4} s, spectrum (forward + frames + stats) {spec:.4} s",
        positions.len()
    )
}
