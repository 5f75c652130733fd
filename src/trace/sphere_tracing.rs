//! Ray–surface intersection without gradients (IDR's ray tracer), for any SDF given as a batch
//! function from points to values:
//! 1. clip each ray to its chord [t₀, t₁] through the bounding sphere;
//! 2. sphere-trace from both ends — the front moves forward by f, the back backward by f — until
//!    |f| < threshold (converged), the two ends cross (nothing in between), or the iterations
//!    run out. A converged front takes the secant step of its last two points onto the surface
//!    (second order where the surface is oblique and sphere tracing slow), and f is evaluated
//!    where the step ends: the step is kept only where |f| did not grow, a step into f < 0 is
//!    a bracket for 4., so a converged hit has |f| < threshold ([`Tracer::polished_hits`]).
//!    The front never steps past the chord's end: what lies beyond is outside the sphere;
//! 3. rays that did not converge: IDR samples what is left between the two ends at n_steps even
//!    points and refines the first sign change (+ → −). Here the rays go on being traced with
//!    steps of at least that spacing Δ = (back − front)/(n_steps − 1): a step of max(f, Δ) from
//!    a point with f > 0 passes no even sample with f ≤ 0 if f is 1-Lipschitz, so the first
//!    sign change is found at the same resolution, from a few evaluations per ray instead of
//!    n_steps. Only a sign change ends such a ray (as in IDR's sampler); when the ends meet, it
//!    is a miss;
//! 4. a step that lands at f < 0 brackets a crossing between its two ends: the first sign change
//!    among even samples of the step at most (t₁ − t₀)/(n_steps − 1) apart (no samples for a
//!    short step, the usual overshoot of a few ulps of the threshold), then the secant method
//!    (regula falsi with the Illinois rule), all rays together per iteration (IDR steps back by a
//!    line search instead);
//! 5. rays whose two ends crossed (nothing in between) report the point of minimal f along the
//!    chord (what the mask loss uses), unless that minimum is negative — a step jumped the
//!    surface — when the chord is sampled at n_steps points as IDR does. The search reuses the
//!    points sphere tracing visited: their smallest f, then 3 steps of Brent's parabolic
//!    minimisation in the bracket of its two neighbours ([`refine_minima`]). Sphere-tracing
//!    steps are as long as f, so the samples are dense where f is small — near the surface,
//!    where the mask loss's σ(−αf) has its gradient — and if f is 1-Lipschitz the minimum over
//!    a step from tᵢ to tᵢ₊₁ is at least fᵢ₊₁/2, so the visited minimum bounds where the true
//!    one can be. (IDR takes 100 even samples of the chord; this costs 3 evaluations per ray
//!    instead.) A network steeper than a distance can hide a dip inside a step that neither
//!    search would see reliably.
//!    [`trace_surface`] (rendering) skips this search.
//!
//! A ray whose entry point already has f < 0 starts inside the surface; it is reported as a hit
//! at its start.

use glam::DVec3;

use super::occupancy::{clip_intervals, point_at, total_length, OccupancyGrid};
use crate::config::RayTracerConfig;

/// What tracing found along one ray (t is the ray parameter: point = origin + t · dir, dir unit).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Trace {
    /// The ray never enters the bounding sphere.
    OutsideSphere,
    /// A surface point.
    Hit { t: f64 },
    /// No surface inside the sphere; `t` is the sample of minimal f.
    Miss { t: f64, sdf: f64 },
}

impl Trace {
    pub fn t(&self) -> Option<f64> {
        match *self {
            Trace::Hit { t } | Trace::Miss { t, .. } => Some(t),
            Trace::OutsideSphere => None,
        }
    }
}

/// A ray with a sign change: (its index in [`Tracer::rays`], (t, f > 0), (t, f ≤ 0)).
type Bracket = (usize, (f64, f64), (f64, f64));

/// Where the line origin + t dir (dir unit) crosses the sphere of `radius` at the origin, if it
/// does: t_c ∓ √((r − p)(r + p)), with t_c = −origin · dir the closest point to the centre and
/// p = ‖origin + t_c dir‖ its distance. (The usual discriminant (o·d)² − (‖o‖² − r²) cancels
/// catastrophically for an origin far away: at ‖o‖ = 10³ it carries an absolute error of
/// ~10⁻¹⁰, which decides tangent rays and moves their ends by ~10⁻¹⁰/half-chord.)
pub fn line_sphere_crossings(origin: DVec3, dir: DVec3, radius: f64) -> Option<(f64, f64)> {
    let tc = -origin.dot(dir);
    let p = (origin + tc * dir).length();
    if p >= radius {
        return None;
    }
    let s = ((radius - p) * (radius + p)).sqrt();
    Some((tc - s, tc + s))
}

/// [t₀, t₁] of the ray inside the sphere of `radius` at the origin (t₀ ≥ 0), if any.
pub fn sphere_chord(origin: DVec3, dir: DVec3, radius: f64) -> Option<(f64, f64)> {
    let (t0, t1) = line_sphere_crossings(origin, dir, radius)?;
    (t1 > 0.0).then_some((t0.max(0.0), t1))
}

/// Traces every ray (unit directions) against `sdf`, which evaluates a batch of points; a miss
/// reports its minimal-f point along the chord (what the mask loss needs).
pub fn trace_rays(
    sdf: &dyn Fn(&[DVec3]) -> Vec<f64>,
    origins: &[DVec3],
    dirs: &[DVec3],
    config: &RayTracerConfig,
) -> Vec<Trace> {
    trace_with(sdf, origins, dirs, config, None, true)
}

/// [`trace_rays`] for rendering: a ray whose two ends crossed is a miss at once (its `t`, `sdf`
/// are the last front point), without the minimal-f search.
pub fn trace_surface(
    sdf: &dyn Fn(&[DVec3]) -> Vec<f64>,
    origins: &[DVec3],
    dirs: &[DVec3],
    config: &RayTracerConfig,
) -> Vec<Trace> {
    trace_with(sdf, origins, dirs, config, None, false)
}

/// The module's steps in IDR's order: sphere tracing (and the tracing after it), the first
/// crossing in each step that crossed the surface, the minimal-f point of the rays whose ends
/// met (with `minima`, else [`trace_surface`]'s misses), the ray sampler for the rays left, the
/// secant method on every bracket.
///
/// With an `occupancy` grid ([`super::occupancy`]) every phase keeps to the occupied
/// t-intervals of each chord: the two ends start at the first interval's entry and the last
/// one's exit, a step that ends in an empty gap goes on from the next interval (from the
/// previous one for the back end), and the sampler's even samples and the floor are taken over
/// the occupied length only. A ray whose chord crosses no occupied cell is a miss without any
/// evaluation of f, at the grid's own estimate of its minimal-f point
/// ([`OccupancyGrid::minimum_along`]; empty cells have |f| above the grid's margin, where the
/// mask loss's σ(−αf) is flat for large α).
pub fn trace_with(
    sdf: &dyn Fn(&[DVec3]) -> Vec<f64>,
    origins: &[DVec3],
    dirs: &[DVec3],
    config: &RayTracerConfig,
    occupancy: Option<&OccupancyGrid>,
    minima: bool,
) -> Vec<Trace> {
    let mut tracer = Tracer::new(sdf, origins, dirs, config, occupancy, minima);
    let SphereTraced {
        mut brackets,
        ends_met,
        mut unresolved,
        polish,
    } = tracer.sphere_tracing();
    brackets.extend(tracer.polished_hits(&polish));
    // A step that crossed the surface may have crossed more than once (a long step of a steep
    // f): the first sign change in it at the resolution of n_steps samples of the chord.
    let mut brackets = first_crossings(
        sdf,
        |s| tracer.rays[s].ray(),
        &brackets,
        |s| tracer.rays[s].spacing,
    );
    unresolved.extend(tracer.minimal_sdf_misses(&ends_met));
    brackets.extend(tracer.ray_sampler(&unresolved));
    tracer.secant_hits(brackets);
    tracer.result
}

/// When the phases of tracing end, as iteration numbers, and their resolution.
#[derive(Clone, Copy)]
struct Schedule {
    /// The last sphere-tracing iteration: after it, only a sign change ends a ray (IDR's
    /// sampler) and the steps have a floor.
    sphere_tracing_iters: usize,
    /// The last iteration: the rays still traced then go to the ray sampler.
    last_iter: usize,
    /// n_steps, at least 2: IDR's even samples of a chord.
    grid: usize,
    /// |f| below which a front has converged.
    sdf_threshold: f64,
}

/// One ray inside the bounding sphere as it is traced (IDR's ray tracer keeps these as tensors
/// over all rays: its acc_start_dis and acc_end_dis are `front` and `back`).
struct RayState {
    /// The ray's index in the batch traced (and in the result).
    index: usize,
    origin: DVec3,
    /// Unit direction: point = origin + t · dir.
    dir: DVec3,
    /// [t₀, t₁]: the ray inside the bounding sphere.
    chord: (f64, f64),
    /// The parts of the chord that may hold surface, sorted and disjoint: the chord itself, or
    /// its occupied intervals in an occupancy grid (at least one).
    occupied: Vec<(f64, f64)>,
    /// IDR's sampling resolution of the chord, the spacing of n_steps even samples:
    /// (t₁ − t₀)/(n_steps − 1).
    spacing: f64,
    /// t of the front end, traced forward from t₀.
    front: f64,
    /// t of the back end, traced backward from t₁.
    back: f64,
    /// The last front position known to be outside (f > 0) and its f (at first (t₀, 0)): a step
    /// that lands at f < 0 crossed the surface between the two.
    last_outside: (f64, f64),
    /// The least step after the sphere-tracing iterations: the spacing of n_steps even samples
    /// of what was left of the chord then, (back − front)/(n_steps − 1) (0 before).
    floor: f64,
    /// The points the two ends visited, (t, f), for the minimal-f search (empty without it).
    visited: Vec<(f64, f64)>,
}

/// What one iteration found at a ray's two ends.
enum Step {
    /// Nothing yet: both ends moved on.
    Moved,
    /// The ray starts inside or within the threshold at its entry, or the front is exactly on
    /// the surface: the hit's t.
    Converged(f64),
    /// The front converged at (t, f) with 0 < f < threshold; the secant step of its last two
    /// points ends at t = `to`, to be checked ([`Tracer::polished_hits`]).
    Polish { front: (f64, f64), to: f64 },
    /// The front's last step crossed the surface: from (t, f > 0) to (t, f < 0).
    Overshot((f64, f64), (f64, f64)),
    /// The ends crossed without a surface between them: f at the front.
    EndsMet(f64),
    /// The iterations ran out.
    Unresolved,
}

impl RayState {
    /// The ray `index` along its `chord` with its `occupied` parts (at least one), the ends at
    /// the first part's start and the last one's end.
    fn enter(
        index: usize,
        (origin, dir): (DVec3, DVec3),
        chord: (f64, f64),
        occupied: Vec<(f64, f64)>,
        grid: usize,
    ) -> Self {
        let front = occupied[0].0;
        let back = occupied[occupied.len() - 1].1;
        RayState {
            index,
            origin,
            dir,
            chord,
            occupied,
            spacing: (chord.1 - chord.0) / (grid - 1) as f64,
            front,
            back,
            last_outside: (front, 0.0),
            floor: 0.0,
            visited: Vec::new(),
        }
    }

    /// The occupied parts between the two ends (all of them once the ends have met).
    fn left_to_search(&self) -> Vec<(f64, f64)> {
        let left = clip_intervals(&self.occupied, (self.front, self.back));
        if self.front < self.back && !left.is_empty() {
            left
        } else {
            self.occupied.clone()
        }
    }

    /// t, or the start of the next occupied part if t lies in an empty gap before it.
    fn skip_forward(&self, t: f64) -> f64 {
        match self.occupied.iter().find(|p| p.1 >= t) {
            Some(&(start, _)) => t.max(start),
            None => t,
        }
    }

    /// t, or the end of the previous occupied part if t lies in an empty gap after it.
    fn skip_backward(&self, t: f64) -> f64 {
        match self.occupied.iter().rev().find(|p| p.0 <= t) {
            Some(&(_, end)) => t.min(end),
            None => t,
        }
    }

    /// (origin, direction).
    fn ray(&self) -> (DVec3, DVec3) {
        (self.origin, self.dir)
    }

    fn point(&self, t: f64) -> DVec3 {
        self.origin + t * self.dir
    }

    /// Iteration `iter` given f at the two ends: stops the ray, or steps the front forward by
    /// [`front_step`] and the back backward by f (both at least the floor).
    fn advance(&mut self, iter: usize, f_front: f64, f_back: f64, schedule: Schedule) -> Step {
        if iter > 0 && f_front < 0.0 {
            // The step crossed the surface (f is not 1-Lipschitz there, or the step was the
            // floor): the crossing lies in the step, refined by the secant method.
            return Step::Overshot(self.last_outside, (self.front, f_front));
        }
        if f_front < schedule.sdf_threshold
            && (iter <= schedule.sphere_tracing_iters || f_front == 0.0)
        {
            // Converged, or the ray starts inside (f < 0 at the sphere's entry point). After
            // the sphere-tracing iterations only a sign change counts (IDR's sampler). A
            // converged front is |f| short of the surface, |f|/cos θ along the ray: the
            // secant step of its last two points takes it to the surface to second order —
            // where f is smooth along the ray and crosses zero; at grazing incidence the step
            // is long and can end past a closest approach that never crosses, or inside.
            return if iter > 0 && f_front > 0.0 {
                let step = front_step(self.last_outside, (self.front, f_front), self.spacing);
                Step::Polish {
                    front: (self.front, f_front),
                    to: (self.front + step).min(self.chord.1),
                }
            } else {
                Step::Converged(self.front)
            };
        }
        if self.front >= self.back {
            return Step::EndsMet(f_front);
        }
        if iter == schedule.last_iter {
            return Step::Unresolved;
        }
        if iter == schedule.sphere_tracing_iters {
            let left = clip_intervals(&self.occupied, (self.front, self.back));
            self.floor = total_length(&left) / (schedule.grid - 1) as f64;
        }
        let step = front_step(self.last_outside, (self.front, f_front), self.spacing);
        self.last_outside = (self.front, f_front);
        // Not past the chord: otherwise a step ending on a surface outside the sphere would be
        // a hit there (IDR's tracer keeps to the sphere), and one of f = +∞ would end at ∞.
        self.front = self.skip_forward((self.front + step.max(self.floor)).min(self.chord.1));
        if f_back > 0.0 {
            self.back = self.skip_backward(self.back - f_back.max(self.floor));
        }
        Step::Moved
    }
}

/// What sphere tracing leaves to the later phases (indices into [`Tracer::rays`]).
#[derive(Default)]
struct SphereTraced {
    /// Rays whose last step crossed the surface.
    brackets: Vec<Bracket>,
    /// Rays whose ends met without a surface (only with the minimal-f search).
    ends_met: Vec<usize>,
    /// Rays the iterations ran out on.
    unresolved: Vec<usize>,
    /// Converged rays, their front (t, f) and the t their secant step ends at.
    polish: Vec<(usize, (f64, f64), f64)>,
}

/// The rays being traced against `sdf` and what they found.
struct Tracer<'a> {
    sdf: &'a dyn Fn(&[DVec3]) -> Vec<f64>,
    config: &'a RayTracerConfig,
    schedule: Schedule,
    /// Whether rays whose ends met search for their minimal-f point (else they are misses at
    /// their last front point).
    minima: bool,
    /// The rays that enter the bounding sphere, in order.
    rays: Vec<RayState>,
    /// What each ray found (all rays).
    result: Vec<Trace>,
}

impl<'a> Tracer<'a> {
    /// The rays that enter the bounding sphere and cross an occupied cell of `occupancy` (any
    /// ray without one); the others' results are set: outside the sphere, or a miss at the
    /// grid's minimal-f estimate.
    fn new(
        sdf: &'a dyn Fn(&[DVec3]) -> Vec<f64>,
        origins: &[DVec3],
        dirs: &[DVec3],
        config: &'a RayTracerConfig,
        occupancy: Option<&OccupancyGrid>,
        minima: bool,
    ) -> Self {
        let grid = config.n_steps.max(2);
        let schedule = Schedule {
            sphere_tracing_iters: config.sphere_tracing_iters,
            last_iter: config.sphere_tracing_iters + grid,
            grid,
            sdf_threshold: config.sdf_threshold,
        };
        let mut result = vec![Trace::OutsideSphere; origins.len()];
        let mut rays = Vec::with_capacity(origins.len());
        for (i, (&o, &d)) in origins.iter().zip(dirs).enumerate() {
            let Some(chord) = sphere_chord(o, d, config.bounding_sphere) else {
                continue;
            };
            let occupied = match occupancy {
                None => vec![chord],
                Some(g) => g.occupied_intervals(o, d, chord),
            };
            match occupancy {
                Some(g) if occupied.is_empty() => {
                    let (t, sdf) = g.minimum_along(o, d, chord);
                    result[i] = Trace::Miss { t, sdf };
                }
                _ => rays.push(RayState::enter(i, (o, d), chord, occupied, grid)),
            }
        }
        Tracer {
            sdf,
            config,
            schedule,
            minima,
            rays,
            result,
        }
    }

    /// Sphere tracing from both ends of every chord, then, for the rays that did not converge,
    /// tracing with steps of at least the floor until a sign change: f at the two ends of all
    /// rays still traced, in one batch per iteration.
    fn sphere_tracing(&mut self) -> SphereTraced {
        let mut traced = SphereTraced::default();
        let mut active: Vec<usize> = (0..self.rays.len()).collect();
        for iter in 0..=self.schedule.last_iter {
            if active.is_empty() {
                break;
            }
            let (f_front, f_back) = self.sdf_at_ends(&active);
            let mut still = Vec::with_capacity(active.len());
            for (k, &s) in active.iter().enumerate() {
                let ray = &mut self.rays[s];
                if self.minima {
                    ray.visited.push((ray.front, f_front[k]));
                    ray.visited.push((ray.back, f_back[k]));
                }
                match ray.advance(iter, f_front[k], f_back[k], self.schedule) {
                    Step::Moved => still.push(s),
                    Step::Converged(t) => self.result[ray.index] = Trace::Hit { t },
                    Step::Polish { front, to } => traced.polish.push((s, front, to)),
                    Step::Overshot(lo, hi) => traced.brackets.push((s, lo, hi)),
                    Step::EndsMet(_) if self.minima => traced.ends_met.push(s),
                    Step::EndsMet(sdf) => {
                        self.result[ray.index] = Trace::Miss { t: ray.front, sdf }
                    }
                    Step::Unresolved => traced.unresolved.push(s),
                }
            }
            active = still;
        }
        traced
    }

    /// The converged rays (s, front (t, f), t of the secant step), in one batch: f at the end
    /// of the step decides where the hit is, so that every converged hit has |f| ≤ f(front) <
    /// threshold, or is refined from a bracket:
    /// - |f(step)| ≤ f(front): a hit at the end of the step (the usual case, |f| of second
    ///   order);
    /// - f(step) < −f(front): the step crossed the surface; returned as a bracket for the
    ///   secant method;
    /// - otherwise (f rose again: a ray passing within the threshold of the surface beyond its
    ///   closest approach, or NaN): a hit at the front.
    fn polished_hits(&mut self, polish: &[(usize, (f64, f64), f64)]) -> Vec<Bracket> {
        if polish.is_empty() {
            return Vec::new();
        }
        let points: Vec<DVec3> = polish
            .iter()
            .map(|&(s, _, to)| self.rays[s].point(to))
            .collect();
        let values = (self.sdf)(&points);
        let mut brackets = Vec::new();
        for (&(s, front, to), &f) in polish.iter().zip(&values) {
            let t = if f.abs() <= front.1 {
                to
            } else if f < 0.0 {
                brackets.push((s, front, (to, f)));
                continue;
            } else {
                front.0
            };
            self.result[self.rays[s].index] = Trace::Hit { t };
        }
        brackets
    }

    /// f at the front and at the back of the rays `active`, in one batch.
    fn sdf_at_ends(&self, active: &[usize]) -> (Vec<f64>, Vec<f64>) {
        let rays = active.iter().map(|&s| &self.rays[s]);
        let points: Vec<DVec3> = (rays.clone().map(|r| r.point(r.front)))
            .chain(rays.map(|r| r.point(r.back)))
            .collect();
        let mut f = (self.sdf)(&points);
        let f_back = f.split_off(active.len());
        (f, f_back)
    }

    /// The rays whose ends met (no surface): a miss at their minimal-f point along the chord
    /// (IDR's minimal_sdf_points, here from the points the ends visited: [`refine_minima`]).
    /// Returns those whose minimum is negative, their ends reset to the chord, for the ray
    /// sampler.
    fn minimal_sdf_misses(&mut self, ends_met: &[usize]) -> Vec<usize> {
        if ends_met.is_empty() {
            return Vec::new();
        }
        let samples: Vec<Vec<(f64, f64)>> = ends_met
            .iter()
            .map(|&s| std::mem::take(&mut self.rays[s].visited))
            .collect();
        let chords: Vec<(f64, f64)> = ends_met.iter().map(|&s| self.rays[s].chord).collect();
        let minima = refine_minima(
            self.sdf,
            |r| self.rays[ends_met[r]].ray(),
            samples,
            &chords,
            MISS_MINIMUM,
        );
        let mut jumped = Vec::new();
        for (&s, (t, f)) in ends_met.iter().zip(minima) {
            let ray = &mut self.rays[s];
            if f < 0.0 {
                // A step jumped over the surface (f steeper than a distance): search the chord.
                (ray.front, ray.back) = (ray.occupied[0].0, ray.occupied[ray.occupied.len() - 1].1);
                jumped.push(s);
            } else {
                self.result[ray.index] = Trace::Miss { t, sdf: f };
            }
        }
        jumped
    }

    /// IDR's ray sampler: n_steps even samples of what is left of each unresolved ray between
    /// its traced ends (sphere tracing skips no surface, so the first crossing lies there; the
    /// whole chord once they met), of its occupied parts only, in one batch. The first sign change (+ → −) is a bracket for
    /// the secant method; a ray without one is a miss at its sample of minimal f.
    fn ray_sampler(&mut self, unresolved: &[usize]) -> Vec<Bracket> {
        if unresolved.is_empty() {
            return Vec::new();
        }
        let grid = self.schedule.grid;
        let intervals: Vec<Vec<(f64, f64)>> = unresolved
            .iter()
            .map(|&s| self.rays[s].left_to_search())
            .collect();
        let ray = |r: usize| self.rays[unresolved[r]].ray();
        let (ts, fs) = sample_intervals(self.sdf, ray, &intervals, grid);
        let mut brackets = Vec::new();
        for (r, &s) in unresolved.iter().enumerate() {
            let at = |k: usize| (ts[r * grid + k], fs[r * grid + k]);
            match (1..grid).find(|&k| at(k - 1).1 > 0.0 && at(k).1 <= 0.0) {
                Some(k) => brackets.push((s, at(k - 1), at(k))),
                None => {
                    let (_, t, f) = minimum_of(&ts, &fs, r, grid);
                    self.result[self.rays[s].index] = Trace::Miss { t, sdf: f };
                }
            }
        }
        brackets
    }

    /// The crossing in each bracket by the secant method: a hit.
    fn secant_hits(&mut self, mut brackets: Vec<Bracket>) {
        let ts = secant(
            self.sdf,
            |s| self.rays[s].ray(),
            &mut brackets,
            self.config.n_secant_steps,
            0.1 * self.config.sdf_threshold,
        );
        for ((s, _, _), t) in brackets.iter().zip(ts) {
            self.result[self.rays[*s].index] = Trace::Hit { t };
        }
    }
}

/// The front's next step from (t, f) with the previous point (t_prev, f_prev) (at the first
/// iteration the same point, so that run = 0 leaves plain sphere tracing):
/// f (sphere tracing), or, where f falls more slowly than a distance along the ray (an oblique
/// surface, where sphere tracing converges only linearly, by a factor 1 − cos θ per step), the
/// secant step to the zero of the line through the two points, f (t − t_prev)/(f_prev − f), at
/// most max(f, `spacing`): a step beyond f can only pass a crossing narrower than IDR's
/// sampling resolution. A step that lands at f < 0 is bracketed like any overshoot.
fn front_step(prev: (f64, f64), at: (f64, f64), spacing: f64) -> f64 {
    let (t, f) = at;
    let fall = prev.1 - f;
    let run = t - prev.0;
    if fall > 0.0 && run > 0.0 && fall < run {
        (f * run / fall).min(f.max(spacing))
    } else {
        f
    }
}

/// `count` even samples of each ray r's sorted disjoint intervals `intervals[r]` (at least
/// one; even in the length of their concatenation, [`point_at`]) along its ray `ray(r)` =
/// (origin, direction): their t and f, `count` per ray, in one batch.
fn sample_intervals(
    sdf: &dyn Fn(&[DVec3]) -> Vec<f64>,
    ray: impl Fn(usize) -> (DVec3, DVec3),
    intervals: &[Vec<(f64, f64)>],
    count: usize,
) -> (Vec<f64>, Vec<f64>) {
    let ts: Vec<f64> = intervals
        .iter()
        .flat_map(|pieces| (0..count).map(move |s| point_at(pieces, s, count)))
        .collect();
    let points: Vec<DVec3> = ts
        .iter()
        .enumerate()
        .map(|(k, &t)| {
            let (o, d) = ray(k / count);
            o + t * d
        })
        .collect();
    let values = sdf(&points);
    (ts, values)
}

/// The sample of minimal f among interval r's `count` samples: (its index in the interval, t, f).
fn minimum_of(ts: &[f64], fs: &[f64], r: usize, count: usize) -> (usize, f64, f64) {
    let k = (r * count..(r + 1) * count)
        .min_by(|&a, &b| fs[a].total_cmp(&fs[b]))
        .expect("count >= 2");
    (k - r * count, ts[k], fs[k])
}

/// The point of minimal f on each ray's sorted disjoint intervals (at least one; e.g. a single
/// [a, b], or its occupied parts) as (t, f), searched at the resolution of `n` even samples
/// (IDR's minimal-SDF sampling) with fewer evaluations: n/4 even samples of their length, then
/// 6 golden-section steps in the two coarse intervals around the best one (to within
/// 0.618⁵ · 2 (b − a)/(n/4 − 1) ≈ 0.72 (b − a)/(n − 4), under IDR's spacing, of the minimum of
/// a unimodal f there, kinks included: the minimum inside a solid); a dip narrower than the
/// coarse spacing can be missed.
pub fn minimal_sdf_points(
    sdf: &dyn Fn(&[DVec3]) -> Vec<f64>,
    origins: &[DVec3],
    dirs: &[DVec3],
    intervals: &[Vec<(f64, f64)>],
    n: usize,
) -> Vec<(f64, f64)> {
    let coarse = (n / 4).max(2);
    let ray = |r: usize| (origins[r], dirs[r]);
    let (ts, fs) = sample_intervals(sdf, ray, intervals, coarse);
    let samples = (0..intervals.len())
        .map(|r| {
            let k = r * coarse..(r + 1) * coarse;
            ts[k.clone()]
                .iter()
                .copied()
                .zip(fs[k].iter().copied())
                .collect()
        })
        .collect();
    let spans: Vec<(f64, f64)> = intervals
        .iter()
        .map(|p| (p[0].0, p[p.len() - 1].1))
        .collect();
    refine_minima(sdf, ray, samples, &spans, MinimumSearch::Golden(6))
}

/// How [`refine_minima`] searches a bracket, and for how many evaluations per ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MinimumSearch {
    /// Brent's parabolic steps (golden-section where the parabola is refused): for the minimum
    /// of f along a ray that passes a surface, smooth (f ≈ f* + c (t − t*)²) and found to
    /// second order in the first step.
    Parabolic(usize),
    /// Golden-section steps only: for the minimum inside a solid (at its medial axis f has a
    /// kink, where parabolas converge only linearly); k steps narrow the bracket to at most
    /// 0.618^(k−1) of its width (the first step can leave it whole when the best sample is an
    /// end; from then on the best point sits at the golden section).
    Golden(usize),
}

/// The search of a miss's minimum ([`Tracer::minimal_sdf_misses`]): 3 evaluations per ray.
pub const MISS_MINIMUM: MinimumSearch = MinimumSearch::Parabolic(3);

/// For each ray r: the sample of `samples[r]` ((t, f) pairs, at least one inside
/// `intervals[r]`; those outside are dropped, and samples at the same t merged) with the
/// smallest f, improved by the steps of `search` (Brent's minimisation without derivatives),
/// all rays in one batch per step: with a < x < b the bracket of the best sample x and its two neighbours (f(x) ≤ f(a),
/// f(b)), the next point is the vertex of the parabola through the three,
///   u = x − ½ [(x − a)² (f(x) − f(b)) − (x − b)² (f(x) − f(a))]
///           / [(x − a) (f(x) − f(b)) − (x − b) (f(x) − f(a))],
/// where that is a minimum strictly inside the bracket and not within 10⁻³ (b − a) of x
/// ([`MinimumSearch::Parabolic`]), else the golden-section point 0.382 into the longer of
/// [a, x] and [x, b] (also when x is an end of the interval); u replaces x or the end on its
/// side so that the bracket keeps its least f in the middle. Returns (t, f) of the smallest
/// value seen.
pub fn refine_minima(
    sdf: &dyn Fn(&[DVec3]) -> Vec<f64>,
    ray: impl Fn(usize) -> (DVec3, DVec3),
    samples: Vec<Vec<(f64, f64)>>,
    intervals: &[(f64, f64)],
    search: MinimumSearch,
) -> Vec<(f64, f64)> {
    let (steps, parabolic) = match search {
        MinimumSearch::Parabolic(k) => (k, true),
        MinimumSearch::Golden(k) => (k, false),
    };
    // (a, x, b) per ray, each (t, f).
    let mut brackets: Vec<[(f64, f64); 3]> = samples
        .into_iter()
        .zip(intervals)
        .map(|(mut s, &(a, b))| {
            // A last sphere-tracing step can pass the interval's end.
            s.retain(|x| x.0 >= a && x.0 <= b);
            s.sort_by(|x, y| x.0.total_cmp(&y.0));
            // Both ends can visit the same t (the ends meeting): a copy of the best sample as
            // its own neighbour would hide the side beyond it.
            s.dedup_by(|x, y| x.0 == y.0);
            let j = (0..s.len())
                .min_by(|&x, &y| s[x].1.total_cmp(&s[y].1))
                .expect("at least one sample per ray");
            let lo = if j > 0 { s[j - 1] } else { s[j] };
            [lo, s[j], s.get(j + 1).copied().unwrap_or(s[j])]
        })
        .collect();
    for _ in 0..steps {
        let ts: Vec<f64> = brackets.iter().map(|b| brent_point(b, parabolic)).collect();
        let points: Vec<DVec3> = ts
            .iter()
            .enumerate()
            .map(|(r, &t)| {
                let (o, d) = ray(r);
                o + t * d
            })
            .collect();
        let values = sdf(&points);
        for ((bracket, &t), &f) in brackets.iter_mut().zip(&ts).zip(&values) {
            let [a, x, b] = *bracket;
            let u = (t, f);
            *bracket = match (f < x.1, t > x.0) {
                (true, true) => [x, u, b],
                (true, false) => [a, u, x],
                (false, true) => [a, x, u],
                (false, false) => [u, x, b],
            };
        }
    }
    brackets.into_iter().map(|[_, x, _]| x).collect()
}

/// The next point of [`refine_minima`] for the bracket (a, x, b): the parabola's vertex (if
/// `parabolic`), or the golden-section point.
fn brent_point(&[a, x, b]: &[(f64, f64); 3], parabolic: bool) -> f64 {
    const GOLDEN: f64 = 0.381_966_011_250_105;
    let (p, q) = (
        (x.0 - a.0).powi(2) * (x.1 - b.1) - (x.0 - b.0).powi(2) * (x.1 - a.1),
        (x.0 - a.0) * (x.1 - b.1) - (x.0 - b.0) * (x.1 - a.1),
    );
    let width = b.0 - a.0;
    // Both ends above x by more than f32 rounding (the networks' f has ~7 digits): else the
    // parabola is rounding noise, and a bracket shifted by 10⁻¹⁵ (a scene at another scale)
    // would step elsewhere. q < 0: the parabola opens upwards.
    let noise = 1e-6 * (1.0 + x.1.abs());
    let curved = a.1 - x.1 > noise && b.1 - x.1 > noise && q < 0.0;
    let u = x.0 - 0.5 * p / q;
    if parabolic && curved && u > a.0 && u < b.0 && (u - x.0).abs() > 1e-3 * width {
        u
    } else if b.0 - x.0 >= x.0 - a.0 {
        x.0 + GOLDEN * (b.0 - x.0)
    } else {
        x.0 - GOLDEN * (x.0 - a.0)
    }
}

/// Each bracket (i, lo, hi) on its ray `ray(i)` = (origin, direction) narrowed to the first sign
/// change among even samples of it no further apart than `spacing(i)`, in one batch (brackets
/// already that narrow cost nothing).
fn first_crossings(
    sdf: &dyn Fn(&[DVec3]) -> Vec<f64>,
    ray: impl Fn(usize) -> (DVec3, DVec3),
    brackets: &[Bracket],
    spacing: impl Fn(usize) -> f64,
) -> Vec<Bracket> {
    let counts: Vec<usize> = brackets
        .iter()
        .map(|&(i, lo, hi)| {
            let parts = (hi.0 - lo.0) / spacing(i);
            if parts.is_finite() && parts > 1.0 {
                parts.ceil() as usize
            } else {
                1
            }
        })
        .collect();
    let ts: Vec<f64> = brackets
        .iter()
        .zip(&counts)
        .flat_map(|(&(_, lo, hi), &c)| {
            (1..c).map(move |j| lo.0 + (hi.0 - lo.0) * j as f64 / c as f64)
        })
        .collect();
    let points: Vec<DVec3> = brackets
        .iter()
        .zip(&counts)
        .flat_map(|(&(i, _, _), &c)| (1..c).map(move |_| i))
        .zip(&ts)
        .map(|(i, &t)| {
            let (o, d) = ray(i);
            o + t * d
        })
        .collect();
    let fs = if points.is_empty() {
        Vec::new()
    } else {
        sdf(&points)
    };
    let mut offset = 0;
    brackets
        .iter()
        .zip(&counts)
        .map(|(&(i, lo, hi), &c)| {
            let inner = (offset..offset + c - 1).map(|k| (ts[k], fs[k]));
            offset += c - 1;
            let sequence: Vec<(f64, f64)> = std::iter::once(lo).chain(inner).chain([hi]).collect();
            // The ends change sign, so the search finds one (the last pair is a fallback).
            let s = (1..sequence.len())
                .find(|&s| sequence[s - 1].1 > 0.0 && sequence[s].1 <= 0.0)
                .unwrap_or(sequence.len() - 1);
            (i, sequence[s - 1], sequence[s])
        })
        .collect()
}

/// Secant refinement of a root of f in each bracket (index, (t_lo, f_lo > 0), (t_hi, f_hi ≤ 0))
/// along its ray `ray(index)` = (origin, direction), keeping the bracket (regula falsi, as IDR),
/// all rays evaluated together per iteration; a bracket ends early once its guess has
/// |f| < `tolerance`. With the Illinois rule — an end kept twice in a row has its f halved — so
/// that a curved f does not pin one end and slow convergence to linear (IDR's brackets are 1/100
/// of the chord; an overshooting sphere-tracing step gives wider ones). An end with an infinite
/// (or NaN) f makes the guess the midpoint (regula falsi's would be NaN or that end); a guess
/// where f is NaN ends its bracket, as nothing says on which side the root is.
/// Returns the t of least |f| seen on each ray, the ends included (the last guess, where the
/// method converged).
fn secant(
    sdf: &dyn Fn(&[DVec3]) -> Vec<f64>,
    ray: impl Fn(usize) -> (DVec3, DVec3),
    brackets: &mut [Bracket],
    steps: usize,
    tolerance: f64,
) -> Vec<f64> {
    let guess = |lo: (f64, f64), hi: (f64, f64)| {
        // lo.0 + (hi.0 − lo.0) f_lo/(f_lo − f_hi): between the ends, as f_lo > 0 ≥ f_hi.
        let falsi = lo.0 + (hi.0 - lo.0) * lo.1 / (lo.1 - hi.1);
        if lo.1.is_finite() && hi.1.is_finite() && falsi.is_finite() {
            falsi
        } else {
            0.5 * (lo.0 + hi.0)
        }
    };
    // The point of least |f| so far, (t, |f|); NaN never compares less.
    let mut best: Vec<(f64, f64)> = brackets
        .iter()
        .map(|&(_, lo, hi)| {
            if lo.1.abs() <= hi.1.abs() || hi.1.is_nan() {
                (lo.0, lo.1.abs())
            } else {
                (hi.0, hi.1.abs())
            }
        })
        .collect();
    let mut ts = vec![0.0; brackets.len()];
    // Which end each bracket replaced last (+1 lo, −1 hi, 0 none yet).
    let mut replaced = vec![0i8; brackets.len()];
    // Brackets still refined.
    let mut open: Vec<usize> = (0..brackets.len()).collect();
    for _ in 0..steps {
        if open.is_empty() {
            break;
        }
        for &r in &open {
            ts[r] = guess(brackets[r].1, brackets[r].2);
        }
        let points: Vec<DVec3> = open
            .iter()
            .map(|&r| {
                let (o, d) = ray(brackets[r].0);
                o + ts[r] * d
            })
            .collect();
        let values = sdf(&points);
        let mut still = Vec::with_capacity(open.len());
        for (&r, &f) in open.iter().zip(&values) {
            if f.is_nan() {
                continue;
            }
            if f.abs() < best[r].1 {
                best[r] = (ts[r], f.abs());
            }
            let (_, lo, hi) = &mut brackets[r];
            let last = &mut replaced[r];
            if f > 0.0 {
                *lo = (ts[r], f);
                if *last == 1 {
                    hi.1 *= 0.5;
                }
                *last = 1;
            } else {
                *hi = (ts[r], f);
                if *last == -1 {
                    lo.1 *= 0.5;
                }
                *last = -1;
            }
            if f.abs() >= tolerance {
                still.push(r);
            }
        }
        open = still;
    }
    best.into_iter().map(|(t, _)| t).collect()
}
