//! Visibility by occluder subtraction: the part of a triangle that no nearer triangle hides.
//!
//! On a plane, the inverse depth 1/z (in the image) or the height h = X·ℓ (in light space) is
//! an affine function of the point, so the part of an occluder O in front of the target T is
//! O clipped by one half-plane — a convex polygon — and visible(T) = T − ∪_O (O ∩ {u :
//! f_O(u) > f_T(u)}) is exact, even for intersecting triangles. The work is done cell by cell
//! of a [`Bins`] grid: T is clipped to each cell it touches and only the occluders binned in
//! that cell are subtracted — except for a pass given a first pass's hiders ([`Cover`]), which
//! subtracts just those from the whole of T.

use super::bins::{overlaps, Bins};
use super::plane::eval_affine;
use super::polygon::{
    area_value, bounds, clip_convex, cut_by_line, subtract_convex, Polygon, MIN_AREA,
};
use super::real::{Real, V2};

/// Relative margin by which an occluder's inverse depth (or light height) must exceed the
/// target's to hide it, relative to the larger rounding scale of the two faces
/// ([`Occluder::rounding_scale`]): rounding noise along shared edges is ignored. Per pair,
/// so a face near the camera does not widen the margin — and the bands where intersecting
/// faces both show — everywhere else.
pub(super) const DEPTH_TOLERANCE: f64 = 1e-11;

/// A triangle that can hide others.
pub(super) trait Occluder<R> {
    /// Its polygon, the affine plane it is compared by (larger is in front) and the polygon's
    /// bounding box.
    fn parts(&self) -> (&Polygon<R>, &[R; 3], &[f64; 4]);
    /// The size its plane's rounding is relative to: the largest inverse depth at its image
    /// corners, or the largest coordinate of its world corners (light heights).
    fn rounding_scale(&self) -> f64;
}

/// The triangles of one space (image or light plane), by face index (`None`: not there),
/// binned.
pub(super) struct Occluders<O> {
    pub(super) triangles: Vec<Option<O>>,
    pub(super) bins: Bins,
}

/// The parts of a triangle that no other triangle covers.
pub(super) struct Uncovered<R> {
    /// Convex pieces: cell by cell, or of the whole polygon when only `among` is subtracted.
    pub(super) pieces: Vec<Polygon<R>>,
    /// Whether no occluder was subtracted at all: then the pieces are the whole triangle.
    pub(super) whole: bool,
}

impl<O> Occluders<O> {
    /// The parts of face `index` (`poly`, with affine `plane` of rounding scale `scale`) that
    /// no other triangle covers; with only the occluders in `among` considered, when given (then
    /// without the grid cells: the whole polygon less each of them, so parts outside the grid
    /// are kept — the light-space grid covers every caster; in the image they lie outside the
    /// image, where the pixel loop does not reach), and, with `hiders`, the occluders
    /// whose subtraction removed area (by more than [`MIN_AREA`]) recorded there, sorted. With
    /// a first pass's hiders as `among` the same parts are left (up to how they are split into
    /// pieces: the occluders that only split a piece, or touch it, are not among them, nor are
    /// the cells) for far less work.
    pub(super) fn uncovered_among<R: Real>(
        &self,
        index: usize,
        poly: &[V2<R>],
        plane: &[R; 3],
        scale: f64,
        among: Option<&[u32]>,
        hiders: Option<&mut Vec<u32>>,
    ) -> Uncovered<R>
    where
        O: Occluder<R>,
    {
        let target = Occludee {
            index,
            poly,
            plane,
            scale,
        };
        uncovered_by_cells(self, &target, among, hiders)
    }
}

/// How much of a face a first pass in values leaves uncovered ([`Occluders::cover`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) enum Cover {
    /// No occluder is subtracted: the whole face.
    Whole,
    /// Part of it; the occluders that removed area, sorted (the only ones a pass in R needs).
    Partly(Vec<u32>),
    /// Nothing.
    Covered,
}

impl<O: Occluder<f64>> Occluders<O> {
    /// [`Self::uncovered_among`] in values, as a first pass that spares a pass in derivatives the
    /// faces wholly uncovered or covered, and the occluders that do not hide a part of the
    /// others (its decisions are those of the pass in R, bit for bit).
    pub(super) fn cover(
        &self,
        index: usize,
        poly: &[V2<f64>],
        plane: &[f64; 3],
        scale: f64,
    ) -> Cover {
        let mut hiders = Vec::new();
        let u = self.uncovered_among(index, poly, plane, scale, None, Some(&mut hiders));
        if u.whole {
            Cover::Whole
        } else if u.pieces.is_empty() {
            Cover::Covered
        } else {
            Cover::Partly(hiders)
        }
    }
}

/// The triangle whose uncovered parts are sought: index, polygon, affine plane (inverse depth
/// or light height) and the rounding scale of that plane.
struct Occludee<'t, R> {
    index: usize,
    poly: &'t [V2<R>],
    plane: &'t [R; 3],
    scale: f64,
}

/// Subtracts from `pieces` (parts of `target`, within `piece_bbox`) the parts of the
/// occluders that lie in front of the target's plane (larger by more than the pair's margin);
/// planes within the margin of each other at the target's corners count as coincident, and the
/// lower face index is in front. Also says whether any occluder was subtracted.
fn subtract_nearer<R: Real, O: Occluder<R>>(
    mut pieces: Vec<Polygon<R>>,
    target: &Occludee<R>,
    piece_bbox: &[f64; 4],
    candidates: &[u32],
    occluders: &[Option<O>],
    mut hiders: Option<&mut Vec<u32>>,
) -> (Vec<Polygon<R>>, bool) {
    let mut subtracted = false;
    let (target_poly, target_plane) = (target.poly, target.plane);
    for &o in candidates {
        let o = o as usize;
        if o == target.index {
            continue;
        }
        let Some(occluder) = &occluders[o] else {
            continue;
        };
        let (poly, plane, bbox) = occluder.parts();
        if !overlaps(bbox, piece_bbox) {
            continue;
        }
        let margin = DEPTH_TOLERANCE * target.scale.max(occluder.rounding_scale());
        // The difference of the planes, in values (what the decisions need) and, only when
        // the occluder is cut, in R.
        let diff_value = |k: usize| plane[k].value() - target_plane[k].value();
        let diff = [diff_value(0), diff_value(1), diff_value(2)];
        let at_corners: Vec<f64> = target_poly
            .iter()
            .map(|p| eval_affine(&diff, &V2::new(p.x.value(), p.y.value())))
            .collect();
        let coplanar = at_corners.iter().all(|v| v.abs() <= margin);
        let region = if coplanar {
            // Coincident planes: the lower index is in front, so exactly one of the two shows.
            if o > target.index {
                continue;
            }
            poly.clone()
        } else {
            if at_corners.iter().all(|&v| v <= 0.0) {
                continue;
            }
            // Only where O is in front by more than rounding: a shared edge of two faces gives
            // an empty region, not a sliver of noise.
            let exact = || {
                let d = |k: usize| plane[k].clone() - target_plane[k].clone();
                [d(0), d(1), d(2) - R::constant(margin)]
            };
            cut_by_line(
                poly.clone(),
                [diff[0], diff[1], diff[2] - margin],
                exact,
                false,
            )
            .0
        };
        if region.is_empty() || area_value(&region) <= MIN_AREA {
            continue;
        }
        match hiders.as_deref_mut() {
            Some(hiders) => {
                let before = total_area(&pieces);
                pieces = subtract_convex(pieces, &region);
                if before - total_area(&pieces) > MIN_AREA {
                    hiders.push(o as u32);
                }
            }
            None => pieces = subtract_convex(pieces, &region),
        }
        subtracted = true;
        if pieces.is_empty() {
            break;
        }
    }
    (pieces, subtracted)
}

/// The parts of `target` that no occluder covers, computed cell by cell: the polygon is
/// clipped to each grid cell it touches and only the occluders binned in that cell are
/// subtracted, which keeps the work local.
fn uncovered_by_cells<R: Real, O: Occluder<R>>(
    occluders: &Occluders<O>,
    target: &Occludee<R>,
    among: Option<&[u32]>,
    mut hiders: Option<&mut Vec<u32>>,
) -> Uncovered<R> {
    let poly = target.poly;
    if let Some(among) = among {
        // A first pass's few hiders: subtracted from the whole polygon, without the cells
        // (which only keep the candidates local, and would split the result into more pieces).
        let (pieces, subtracted) = subtract_nearer(
            vec![poly.to_vec()],
            target,
            &bounds(poly),
            among,
            &occluders.triangles,
            hiders,
        );
        return Uncovered {
            pieces,
            whole: !subtracted,
        };
    }
    let mut pieces = Vec::new();
    let mut whole = true;
    for (cell, ids) in occluders.bins.cells_of::<R>(&bounds(poly)) {
        let piece = clip_convex(poly, &cell);
        if piece.is_empty() || area_value(&piece) <= MIN_AREA {
            continue;
        }
        let piece_box = bounds(&piece);
        let (rest, subtracted) = subtract_nearer(
            vec![piece],
            target,
            &piece_box,
            ids,
            &occluders.triangles,
            hiders.as_deref_mut(),
        );
        pieces.extend(rest);
        whole &= !subtracted;
    }
    if let Some(hiders) = hiders {
        hiders.sort_unstable();
        hiders.dedup();
    }
    Uncovered { pieces, whole }
}

/// The summed area of the pieces' values.
fn total_area<R: Real>(pieces: &[Polygon<R>]) -> f64 {
    pieces.iter().map(|p| area_value(p)).sum()
}
