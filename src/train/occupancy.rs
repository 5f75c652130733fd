//! When training (and `idr bench step`) rebuilds its occupancy grid ([`crate::trace::occupancy`])
//! from the SDF network, and when it must not trust it:
//! - the grid is built at the session's first step and rebuilt every
//!   `ray_tracer.occupancy_refresh_steps` steps, its cells outside the masks' visual hull (given
//!   as plain data, [`crate::fit::hull::hull_cells`]) always empty;
//! - every f the tracing evaluates is checked against the grid's build
//!   ([`OccupancyGrid::drifted`]): once a step has seen f move by more than the grid's margin
//!   somewhere, the grid may have lost surface, and the steps until the next rebuild trace
//!   with the visual hull's cells alone (its other cells occupied: their emptiness came from
//!   f), or without a grid (IDR's tracing) when there are no masks. So the network's grid is
//!   only used while the network has not been seen to move beyond what the occupancy test
//!   allows for — early in training, when Adam's first steps move the surface fastest, that is
//!   rarely more than a step per rebuild — and the hull, which does not depend on f, always.
//!
//! It counts what the grid costs: rebuilds, their SDF evaluations and seconds, and the steps
//! traced with it.

use std::time::Instant;

use glam::DVec3;

use crate::config::RayTracerConfig;
use crate::data::Scene;
use crate::error::Result;
use crate::field::inference::SdfInference;
use crate::field::sdf::SdfNetwork;
use crate::fit::hull::hull_cells;
use crate::trace::occupancy::{occupancy_grid, OccupancyGrid};

/// The cells inside the masks' visual hull that a session's grids keep, carved once per
/// session when `config` has the grid on and the scene has masks; says so in one line.
pub fn session_hull(scene: &Scene, config: &RayTracerConfig) -> Result<Option<Vec<bool>>> {
    if !(config.occupancy && scene.has_masks()) {
        return Ok(None);
    }
    let cells = hull_cells(scene, config.bounding_sphere, config.occupancy_resolution)?;
    let kept = cells.iter().filter(|&&k| k).count();
    println!(
        "occupancy grid: {n}³ cells, refreshed every {} steps ({} SDF evaluations each); {:.1}% of the cells inside the masks' visual hull",
        config.occupancy_refresh_steps,
        cells.len(),
        100.0 * kept as f64 / cells.len() as f64,
        n = config.occupancy_resolution
    );
    Ok(Some(cells))
}

/// The grid of a training session and its bookkeeping.
#[derive(Default)]
pub struct OccupancySchedule {
    /// The cells inside the masks' visual hull, if carved.
    hull: Option<Vec<bool>>,
    /// The grid (None when degenerate) and the step it was built at.
    built: Option<(Option<OccupancyGrid>, usize)>,
    /// The hull's cells alone, with the build's centre values (after a drift).
    hull_grid: Option<OccupancyGrid>,
    /// Whether a step since the build saw f drift beyond the margin.
    drifted: bool,
    pub builds: usize,
    /// SDF evaluations of the builds.
    pub build_points: usize,
    pub build_seconds: f64,
    /// Steps traced with the network's grid, with the hull's alone, and all steps.
    pub steps_with_grid: usize,
    pub steps_with_hull: usize,
    pub steps: usize,
}

impl OccupancySchedule {
    /// A schedule whose grids keep only the cells `hull` allows (all when `None`).
    pub fn new(hull: Option<Vec<bool>>) -> Self {
        OccupancySchedule {
            hull,
            ..OccupancySchedule::default()
        }
    }

    /// The grid to trace step `step` with, rebuilt from `network` when due (module doc); `None`
    /// when `config` has it off, after a drift until the next rebuild, or when the grid is
    /// degenerate.
    pub fn grid_for(
        &mut self,
        step: usize,
        network: &SdfNetwork,
        config: &RayTracerConfig,
    ) -> Option<&OccupancyGrid> {
        if !config.occupancy {
            return None;
        }
        self.steps += 1;
        let due = self
            .built
            .as_ref()
            .is_none_or(|(_, at)| step < *at || step - at >= config.occupancy_refresh_steps);
        if due {
            let start = Instant::now();
            let inference = SdfInference::from_network(network);
            let points = std::cell::Cell::new(0);
            let grid = occupancy_grid(
                &|p: &[DVec3]| {
                    points.set(points.get() + p.len());
                    inference.sdf(p)
                },
                config,
                self.hull.as_deref(),
            );
            self.builds += 1;
            self.build_points += points.get();
            self.build_seconds += start.elapsed().as_secs_f64();
            self.hull_grid = match (&grid, &self.hull) {
                (Some(g), Some(hull)) if hull.contains(&false) => Some(g.only_allowed(hull)),
                _ => None,
            };
            self.built = Some((grid, step));
            self.drifted = false;
        }
        if self.drifted {
            self.steps_with_hull += usize::from(self.hull_grid.is_some());
            return self.hull_grid.as_ref();
        }
        let grid = self.built.as_ref().and_then(|(g, _)| g.as_ref());
        self.steps_with_grid += usize::from(grid.is_some());
        grid
    }

    /// After a step: `drifted_points` of its traced points showed f drift beyond the margin.
    pub fn record(&mut self, drifted_points: usize) {
        self.drifted |= drifted_points > 0;
    }

    /// One line: builds, their cost, the steps traced with the grid and with the hull alone.
    pub fn summary(&self) -> String {
        format!(
            "occupancy grid: {} builds ({} SDF evaluations, {:.1} s), {} of {} steps traced with it{}",
            self.builds,
            self.build_points,
            self.build_seconds,
            self.steps_with_grid,
            self.steps,
            if self.hull.is_some() {
                format!(", {} with the visual hull's cells alone", self.steps_with_hull)
            } else {
                String::new()
            }
        )
    }
}
