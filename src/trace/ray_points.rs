//! The point each training ray contributes to the losses (the training branch of IDR's
//! `RayTracing.forward`), from a gradient-free SDF:
//! - a ray that hits the surface inside the GT mask: its surface point (→ rgb loss);
//! - a ray that hits but lies outside the mask: the point of minimal f between the hit and the
//!   sphere's exit (the mask loss pushes that interior minimum above 0);
//! - a ray that misses: the point of minimal f along its chord (from [`trace_rays`]);
//! - a ray outside the bounding sphere: its point nearest the origin, t = max(−c·v, 0).
//!
//! With an occupancy grid, tracing and the search after a hit outside the mask keep to the
//! occupied cells ([`trace_with`]).

use glam::DVec3;

use super::occupancy::{clip_intervals, OccupancyGrid};
use super::sphere_tracing::{minimal_sdf_points, sphere_chord, trace_with, Trace};
use crate::config::RayTracerConfig;

/// A ray's loss point: x = c + t v, and whether the network's surface was hit there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayPoint {
    pub t: f64,
    pub hit: bool,
}

/// The loss point of every ray; `object_mask[i]` is the GT mask at ray i (all true for scenes
/// without masks); `occupancy`: the grid to skip empty space with, if any.
pub fn ray_points(
    sdf: &dyn Fn(&[DVec3]) -> Vec<f64>,
    origins: &[DVec3],
    dirs: &[DVec3],
    object_mask: &[bool],
    config: &RayTracerConfig,
    occupancy: Option<&OccupancyGrid>,
) -> Vec<RayPoint> {
    let traces = trace_with(sdf, origins, dirs, config, occupancy, true);
    let mut points: Vec<RayPoint> = traces
        .iter()
        .enumerate()
        .map(|(i, trace)| match *trace {
            Trace::Hit { t } => RayPoint { t, hit: true },
            Trace::Miss { t, .. } => RayPoint { t, hit: false },
            Trace::OutsideSphere => RayPoint {
                t: (-origins[i].dot(dirs[i])).max(0.0),
                hit: false,
            },
        })
        .collect();
    // Hits outside the GT mask: search between the hit and the sphere's exit (its occupied
    // parts: the hit's own cell is one).
    let outside: Vec<usize> = (0..points.len())
        .filter(|&i| points[i].hit && !object_mask[i])
        .collect();
    if !outside.is_empty() {
        let o: Vec<DVec3> = outside.iter().map(|&i| origins[i]).collect();
        let d: Vec<DVec3> = outside.iter().map(|&i| dirs[i]).collect();
        let intervals: Vec<Vec<(f64, f64)>> = outside
            .iter()
            .map(|&i| {
                let chord = sphere_chord(origins[i], dirs[i], config.bounding_sphere);
                let exit = chord.map_or(points[i].t, |c| c.1);
                let rest = (points[i].t, exit.max(points[i].t));
                let occupied = match (occupancy, chord) {
                    (Some(g), Some(chord)) => {
                        clip_intervals(&g.occupied_intervals(origins[i], dirs[i], chord), rest)
                    }
                    _ => Vec::new(),
                };
                if occupied.is_empty() {
                    vec![rest]
                } else {
                    occupied
                }
            })
            .collect();
        let ts = minimal_sdf_points(sdf, &o, &d, &intervals, config.n_steps);
        for (&i, (t, _)) in outside.iter().zip(ts) {
            points[i].t = t;
        }
    }
    points
}
