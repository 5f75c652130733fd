//! Spatial binning of bounding boxes over a regular grid: the image tiles that hold each
//! triangle's occluder candidates, and the light-space grid of shadow-caster candidates.

use glam::DVec2;

use super::polygon::Polygon;
use super::real::{Real, V2};

/// Image tile size (pixels) for occluder candidates.
const TILE: f64 = 8.0;
/// Bounds of the light-space grid's cells per side (shadow-caster candidates).
const LIGHT_GRID_MIN: usize = 16;
const LIGHT_GRID_MAX: usize = 1024;
/// The light-space grid's cells per side per √F (F faces). At 2 (the first choice) the cells
/// were much smaller than a face of a level-5 asteroid (cells 0.007 wide, faces ~0.03): each
/// face was cut into many cell pieces of ~2 candidate casters; at 1/4 a face meets 1–2 cells
/// of a few dozen candidates, whose box tests are cheaper than the cuts: `idr bench fit --from-truth --views 8` forward renders 1.54 → 0.61 s,
/// linearisation 4.83 → 3.70 s (1/8: the same as 1/4).
const LIGHT_GRID_SCALE: f64 = 0.25;

/// Whether two boxes (min x, min y, max x, max y) overlap.
pub(super) fn overlaps(a: &[f64; 4], b: &[f64; 4]) -> bool {
    a[0] <= b[2] && b[0] <= a[2] && a[1] <= b[3] && b[1] <= a[3]
}

/// The smallest box holding all the boxes.
fn union<'a>(boxes: impl Iterator<Item = &'a [f64; 4]>) -> [f64; 4] {
    boxes.fold(
        [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ],
        |b, t| {
            [
                b[0].min(t[0]),
                b[1].min(t[1]),
                b[2].max(t[2]),
                b[3].max(t[3]),
            ]
        },
    )
}

/// Spatial bins of polygon bounding boxes over a regular grid.
pub(super) struct Bins {
    origin: DVec2,
    cell: f64,
    nx: usize,
    ny: usize,
    cells: Vec<Vec<u32>>,
}

impl Bins {
    fn new(origin: DVec2, cell: f64, nx: usize, ny: usize) -> Self {
        Bins {
            origin,
            cell,
            nx,
            ny,
            cells: vec![Vec::new(); nx * ny],
        }
    }

    /// [`TILE`] × [`TILE`] pixel tiles over a width × height image (pixel centres at
    /// integers, so the image starts at −½), holding each box under its index.
    pub(super) fn image_tiles<'a>(
        (width, height): (u32, u32),
        boxes: impl Iterator<Item = Option<&'a [f64; 4]>>,
    ) -> Self {
        let nx = (width as f64 / TILE).ceil().max(1.0) as usize;
        let ny = (height as f64 / TILE).ceil().max(1.0) as usize;
        let mut bins = Bins::new(DVec2::splat(-0.5), TILE, nx, ny);
        bins.insert_all(boxes);
        bins
    }

    /// A square grid of √F/4 cells per side ([`LIGHT_GRID_SCALE`]; [`LIGHT_GRID_MIN`]
    /// to [`LIGHT_GRID_MAX`], F faces) over the union of the boxes, holding each box under its
    /// index.
    pub(super) fn light_grid<'a>(
        faces: usize,
        boxes: impl Iterator<Item = Option<&'a [f64; 4]>> + Clone,
    ) -> Self {
        let ext = union(boxes.clone().flatten());
        let size = (ext[2] - ext[0]).max(ext[3] - ext[1]).max(1e-12);
        let cells = ((LIGHT_GRID_SCALE * (faces as f64).sqrt()) as usize)
            .clamp(LIGHT_GRID_MIN, LIGHT_GRID_MAX);
        let mut bins = Bins::new(
            DVec2::new(ext[0], ext[1]),
            size / cells as f64 * (1.0 + 1e-9),
            cells,
            cells,
        );
        bins.insert_all(boxes);
        bins
    }

    fn range(&self, bbox: &[f64; 4]) -> Option<(usize, usize, usize, usize)> {
        let to =
            |v: f64, o: f64, n: usize| (((v - o) / self.cell).floor().max(0.0) as usize).min(n - 1);
        if bbox[2] < self.origin.x || bbox[3] < self.origin.y {
            return None;
        }
        let (x0, y0) = (
            to(bbox[0], self.origin.x, self.nx),
            to(bbox[1], self.origin.y, self.ny),
        );
        let (x1, y1) = (
            to(bbox[2], self.origin.x, self.nx),
            to(bbox[3], self.origin.y, self.ny),
        );
        let outside = bbox[0] > self.origin.x + self.cell * self.nx as f64
            || bbox[1] > self.origin.y + self.cell * self.ny as f64;
        (!outside).then_some((x0, y0, x1, y1))
    }

    fn insert(&mut self, id: u32, bbox: &[f64; 4]) {
        if let Some((x0, y0, x1, y1)) = self.range(bbox) {
            for y in y0..=y1 {
                for x in x0..=x1 {
                    self.cells[y * self.nx + x].push(id);
                }
            }
        }
    }

    /// Bins the i-th box (where present) under id i.
    fn insert_all<'a>(&mut self, boxes: impl Iterator<Item = Option<&'a [f64; 4]>>) {
        for (i, bbox) in boxes.enumerate() {
            if let Some(bbox) = bbox {
                self.insert(i as u32, bbox);
            }
        }
    }

    /// The cells the box touches, as (cell square, ids binned there).
    pub(super) fn cells_of<R: Real>(&self, bbox: &[f64; 4]) -> Vec<(Polygon<R>, &[u32])> {
        let Some((x0, y0, x1, y1)) = self.range(bbox) else {
            return Vec::new();
        };
        let mut out = Vec::with_capacity((x1 - x0 + 1) * (y1 - y0 + 1));
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (ax, ay) = (
                    self.origin.x + x as f64 * self.cell,
                    self.origin.y + y as f64 * self.cell,
                );
                let (bx, by) = (ax + self.cell, ay + self.cell);
                let c = |x: f64, y: f64| V2::new(R::constant(x), R::constant(y));
                out.push((
                    vec![c(ax, ay), c(bx, ay), c(bx, by), c(ax, by)],
                    self.cells[y * self.nx + x].as_slice(),
                ));
            }
        }
        out
    }
}
