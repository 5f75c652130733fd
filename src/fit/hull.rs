//! The visual hull of a scene's masks (Laurentini 1994), carved on a grid: the points of an
//! n³ grid over the cube [−r, r]³ of the bounding sphere, kept when they lie strictly inside
//! the sphere, at least one view sees them, and every view that sees them (the point projects
//! in front of the camera into its image) has them inside its mask. A view whose image a
//! point falls outside of says nothing about it: objects cut off by the image border (DTU)
//! keep their parts outside the frame, and the views that do see those parts carve them.
//!
//! The surface is the boundary between kept and carved grid points — marching cubes on the
//! values −½ (kept) and +½ (carved) at level 0, so its vertices are the midpoints of the grid
//! edges that cross it — reduced to its largest connected component. Points outside the sphere
//! are carved, so the surface is closed. Everything is in the scene's normalised space.

use glam::DVec3;
use rayon::prelude::*;

use crate::data::Scene;
use crate::error::{Error, Result};
use crate::mesh::marching_cubes::{marching_cubes, ScalarGrid};
use crate::mesh::topology::largest_component;
use crate::mesh::TriMesh;

/// A carved visual hull.
#[derive(Clone, Debug)]
pub struct VisualHull {
    /// The hull's surface (normalised space), closed, one connected component.
    pub mesh: TriMesh,
    /// Grid points kept (inside the hull).
    pub kept: usize,
    /// Grid points per axis.
    pub resolution: usize,
}

/// An error naming the scene folder and the first view without a mask, if one has none: `what`
/// needs every view's mask.
fn every_mask(scene: &Scene, what: &str) -> Result<()> {
    match scene.views.iter().find(|v| v.mask.is_none()) {
        Some(view) => Err(Error::data(
            &scene.root,
            format!(
                "view `{}` has no mask: {what} needs every view's mask",
                view.name
            ),
        )),
        None => Ok(()),
    }
}

/// The visual hull of `scene`'s masks on a `resolution`³ grid over the bounding sphere of
/// radius `radius`. Errors (naming the scene folder, and the view where one is at fault): a
/// scene without masks, a view whose mask holds no point of the sphere that it sees, and a
/// hull with no point left.
pub fn visual_hull(scene: &Scene, radius: f64, resolution: usize) -> Result<VisualHull> {
    every_mask(scene, "the visual hull")?;
    let n = resolution.max(2);
    let spacing = 2.0 * radius / (n - 1) as f64;
    let origin = DVec3::splat(-radius);
    let points: Vec<DVec3> = (0..n * n * n)
        .map(|k| {
            origin
                + spacing * DVec3::new((k % n) as f64, ((k / n) % n) as f64, (k / (n * n)) as f64)
        })
        .collect();
    let in_sphere: Vec<bool> = points.iter().map(|p| p.length() < radius).collect();
    let mut kept = in_sphere.clone();
    let mut seen = vec![false; points.len()];
    for view in &scene.views {
        let mask = view.mask.as_ref().expect("checked above");
        // Per point: None when the view does not see it, else whether its mask holds it.
        let verdicts: Vec<Option<bool>> = points
            .par_iter()
            .zip(&in_sphere)
            .map(|(&p, &inside)| {
                inside
                    .then(|| view.camera.pixel_of(p, mask.width, mask.height))
                    .flatten()
                    .map(|(col, row)| mask.get(col, row))
            })
            .collect();
        if !verdicts.contains(&Some(true)) {
            return Err(Error::data(
                &scene.root,
                format!(
                    "view `{}`: its mask holds no point of the bounding sphere (radius {radius}) that the view sees — an empty mask, or a camera that does not look at the object",
                    view.name
                ),
            ));
        }
        for ((k, s), v) in kept.iter_mut().zip(seen.iter_mut()).zip(verdicts) {
            *k &= v != Some(false);
            *s |= v.is_some();
        }
    }
    kept.iter_mut().zip(&seen).for_each(|(k, s)| *k &= *s);
    let count = kept.iter().filter(|&&k| k).count();
    if count == 0 {
        return Err(Error::data(
            &scene.root,
            format!(
                "the visual hull is empty: no point of the {n}³ grid over the bounding sphere lies inside the mask of every view that sees it (masks and cameras disagree?)"
            ),
        ));
    }
    let values: Vec<f64> = kept.iter().map(|&k| if k { -0.5 } else { 0.5 }).collect();
    let grid = ScalarGrid {
        values: &values,
        dims: [n; 3],
        origin,
        spacing: DVec3::splat(spacing),
    };
    Ok(VisualHull {
        mesh: largest_component(&marching_cubes(&grid, 0.0)),
        kept: count,
        resolution: n,
    })
}

/// The cells of the `resolution`³ grid of cubes over [−r, r]³ (x fastest, as
/// [`crate::trace::occupancy`]'s) that may hold a point of `scene`'s visual hull: a cell is
/// ruled out when some view sees all of it — its 8 corners in front of the camera and inside
/// the image — and no mask pixel meets the bounding box of the corners' projections. A
/// perspective projection maps the convex cell into the convex hull of its corners'
/// projections, so every point of a ruled-out cell projects outside that view's mask (at
/// pixel resolution: the pixels whose squares meet the box are counted, with a summed-area
/// table of the mask). Conservative where the point hull is not: every point of the hull lies
/// in a kept cell. Errors: a view without a mask (naming the scene folder).
pub fn hull_cells(scene: &Scene, radius: f64, resolution: usize) -> Result<Vec<bool>> {
    every_mask(scene, "carving the occupancy grid")?;
    let n = resolution;
    let m = n + 1;
    let h = 2.0 * radius / n as f64;
    let corner = |k: usize| {
        DVec3::splat(-radius)
            + h * DVec3::new((k % m) as f64, ((k / m) % m) as f64, (k / (m * m)) as f64)
    };
    let mut kept = vec![true; n * n * n];
    for view in &scene.views {
        let mask = view.mask.as_ref().expect("checked above");
        let (w, ht) = (mask.width as usize, mask.height as usize);
        // sat[(row)(w + 1) + col]: mask pixels above and left of (col, row).
        let mut sat = vec![0u32; (w + 1) * (ht + 1)];
        for row in 0..ht {
            for col in 0..w {
                sat[(row + 1) * (w + 1) + col + 1] = u32::from(mask.data[row * w + col])
                    + sat[row * (w + 1) + col + 1]
                    + sat[(row + 1) * (w + 1) + col]
                    - sat[row * (w + 1) + col];
            }
        }
        // Each grid corner's pixel coordinates, or None when behind the camera or outside the
        // image's pixel squares [−½, w − ½) × [−½, h − ½).
        let pixels: Vec<Option<(f64, f64)>> = (0..m * m * m)
            .into_par_iter()
            .map(|k| {
                let (p, depth) = view.camera.project(corner(k));
                let inside = depth > 0.0
                    && p.x >= -0.5
                    && p.y >= -0.5
                    && p.x < w as f64 - 0.5
                    && p.y < ht as f64 - 0.5;
                inside.then_some((p.x, p.y))
            })
            .collect();
        kept.par_iter_mut().enumerate().for_each(|(k, keep)| {
            if !*keep {
                return;
            }
            let (x, y, z) = (k % n, (k / n) % n, k / (n * n));
            let mut lo = (f64::INFINITY, f64::INFINITY);
            let mut hi = (f64::NEG_INFINITY, f64::NEG_INFINITY);
            for c in 0..8 {
                let index = (z + (c >> 2)) * m * m + (y + ((c >> 1) & 1)) * m + x + (c & 1);
                let Some((u, v)) = pixels[index] else {
                    return;
                };
                lo = (lo.0.min(u), lo.1.min(v));
                hi = (hi.0.max(u), hi.1.max(v));
            }
            // Pixel (col, row) covers [col − ½, col + ½]: the columns round(lo) ..= round(hi).
            let pixel = |t: f64, size: usize| ((t + 0.5).floor().max(0.0) as usize).min(size - 1);
            let (c0, c1) = (pixel(lo.0, w), pixel(hi.0, w) + 1);
            let (r0, r1) = (pixel(lo.1, ht), pixel(hi.1, ht) + 1);
            let count = sat[r1 * (w + 1) + c1] + sat[r0 * (w + 1) + c0]
                - sat[r0 * (w + 1) + c1]
                - sat[r1 * (w + 1) + c0];
            *keep = count > 0;
        });
    }
    Ok(kept)
}
