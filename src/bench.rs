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

/// A fractal asteroid with 20·4^`level` triangles (H = 0.8, σ = 0.1: plenty of
/// self-occlusion and self-shadowing), grey, seen whole by a camera for a width × height image
/// (focal 0.95 × width), lit from the side.
fn asteroid_scene(
    level: usize,
    (width, height): (u32, u32),
) -> (
    crate::mesh::TriMesh,
    Vec<[f64; 3]>,
    crate::camera::Camera,
    crate::raster::Light,
) {
    use crate::camera::{Camera, Pose};
    use crate::mesh::fractal::{fractal_surface, FractalShape};
    use crate::mesh::prior::FractalPrior;
    use glam::DVec3;

    let prior = FractalPrior {
        hurst: 0.8,
        sigma: 0.1,
        tau: 0.0,
    };
    let (srm, positions) = fractal_surface(FractalShape::Asteroid, &prior, level, 1);
    let mesh = srm.mesh(&positions);
    let albedo = vec![[0.7, 0.6, 0.5]; mesh.positions.len()];
    let pose =
        Pose::look_at(DVec3::new(2.2, -1.6, 1.2), DVec3::ZERO, DVec3::Z).expect("valid pose");
    let f = 0.95 * width as f64;
    let (cx, cy) = ((width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0);
    let camera = Camera::from_intrinsics(f, f, cx, cy, 0.0, pose);
    let light = crate::raster::Light {
        direction: DVec3::new(-0.4, -0.8, 0.6),
        ambient: 0.2,
        direct: 0.8,
    };
    (mesh, albedo, camera, light)
}

/// A 400×300 render of the level-5 asteroid of [`asteroid_scene`] (20 480 triangles), without
/// and with shadows, and the derivative render of an 80×60 crop-sized view.
pub fn bench_render(repeats: usize) -> String {
    use crate::raster::{render, render_with_derivatives, RenderOptions};

    let (w, h) = (400u32, 300u32);
    let (mesh, albedo, camera, light) = asteroid_scene(5, (w, h));
    let time = |shadows: bool| {
        let options = RenderOptions {
            shadows,
            ..RenderOptions::default()
        };
        best_of(repeats, || {
            std::hint::black_box(render(&mesh, &albedo, &camera, w, h, &light, &options));
        })
    };
    let (plain, shadowed) = (time(false), time(true));
    let small = camera.downscaled(5);
    let derivatives = best_of(1, || {
        std::hint::black_box(render_with_derivatives(
            &mesh,
            &albedo,
            &small,
            80,
            60,
            &light,
            &RenderOptions::default(),
        ));
    });
    format!(
        "render: {} triangles, {w}x{h}, best of {repeats}: occlusion {plain:.3} s, occlusion + shadows {shadowed:.3} s; \
         with derivatives (80x60, shadows): {derivatives:.3} s ({} rayon threads)",
        mesh.faces.len(),
        rayon::current_num_threads()
    )
}

/// A fingerprint of a derivative render: FNV-1a over the bits of every pixel's values and
/// (index, value) gradient entries, to see that a change of the renderer left them as they were.
fn fingerprint(der: &crate::raster::Derivatives) -> u64 {
    let mut hash = 0xcbf2_9ce4_8422_2325u64;
    let mut eat = |bits: u64| {
        for byte in bits.to_le_bytes() {
            hash = (hash ^ byte as u64).wrapping_mul(0x0100_0000_01b3);
        }
    };
    for d in der.rgb.iter().flatten().chain(&der.coverage) {
        eat(d.re.to_bits());
        for &(i, v) in &d.eps {
            eat(i as u64);
            eat(v.to_bits());
        }
    }
    hash
}

/// Best of `repeats` runs of `f`: (wall seconds, CPU seconds of the process — all threads —
/// over the same run, NaN where unknown). On a shared machine the CPU time is the steadier.
fn best_of_with_cpu(repeats: usize, mut f: impl FnMut()) -> (f64, f64) {
    (0..repeats.max(1))
        .map(|_| {
            let cpu = cpu_seconds();
            let wall = best_of(1, &mut f);
            let cpu = cpu_seconds().zip(cpu).map_or(f64::NAN, |(b, a)| b - a);
            (wall, cpu)
        })
        .fold((f64::INFINITY, f64::INFINITY), |a, b| {
            (a.0.min(b.0), a.1.min(b.1))
        })
}

/// Seconds per view of the exact renderer on the asteroid of [`asteroid_scene`] at `level`
/// in a width × height view: `render` and `render_with_derivatives`, without and with shadows,
/// and with shadows and the pose derivatives (best of `repeats`, wall and CPU), with the mean
/// gradient length per pixel value and the fingerprint of each derivative render.
pub fn bench_raster(width: u32, height: u32, level: usize, repeats: usize) -> String {
    use crate::raster::{render, render_with_derivatives, RenderOptions};

    let (mesh, albedo, camera, light) = asteroid_scene(level, (width, height));
    let mut lines = vec![format!(
        "raster: asteroid level {level}, {} triangles, {width}x{height}, best of {repeats}, {} rayon threads",
        mesh.faces.len(),
        rayon::current_num_threads()
    )];
    for (shadows, pose_derivatives) in [(false, false), (true, false), (true, true)] {
        let options = RenderOptions {
            shadows,
            pose_derivatives,
            ..RenderOptions::default()
        };
        let (plain, plain_cpu) = best_of_with_cpu(repeats, || {
            std::hint::black_box(render(
                &mesh, &albedo, &camera, width, height, &light, &options,
            ));
        });
        let mut der = None;
        let (dual, dual_cpu) = best_of_with_cpu(repeats, || {
            der = Some(render_with_derivatives(
                &mesh, &albedo, &camera, width, height, &light, &options,
            ));
        });
        let (_, der) = der.expect("ran at least once");
        let entries: usize = der.rgb.iter().flatten().map(|d| d.eps.len()).sum();
        lines.push(format!(
            "  shadows {shadows}, pose derivatives {pose_derivatives}: render {plain:.4} s/view ({plain_cpu:.2} CPU s), \
             render_with_derivatives {dual:.3} s/view ({dual_cpu:.2} CPU s) \
             ({:.1} gradient entries per pixel value, fingerprint {:016x})",
            entries as f64 / (3 * der.rgb.len()) as f64,
            fingerprint(&der)
        ));
    }
    lines.join("\n")
}

/// Chamfer (both directions, k-d trees built and queried) of 10⁶ against 10⁶ random points on
/// two concentric spheres of radii 10 and 10.5.
pub fn bench_chamfer() -> String {
    use crate::eval::chamfer::chamfer;
    use crate::mesh::sampling::sample_surface;
    use crate::mesh::shapes::sphere;
    let n = 1_000_000;
    let a = sample_surface(&sphere(10.0, 5), n, 1);
    let b = sample_surface(&sphere(10.5, 5), n, 2);
    let mut result = None;
    let seconds = best_of(1, || result = Some(chamfer(&a, &b, 20.0)));
    let r = result.expect("ran once");
    format!(
        "chamfer: {n} vs {n} points: {seconds:.2} s (overall {:.4}, expected ≈ 0.5; {} rayon threads)",
        r.overall.unwrap_or(f64::NAN),
        rayon::current_num_threads()
    )
}

/// Peak resident memory of this process so far (Linux VmHWM), in MiB.
pub fn peak_memory_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// CPU seconds (user + system, all threads) this process has used (Linux /proc/self/stat,
/// clock ticks of 1/100 s). Unlike wall time it does not count time the machine gave to others.
pub fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name: state is field 3, utime 14, stime 15.
    let after = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = after.split_whitespace().collect();
    let ticks = |k: usize| fields.get(k - 3)?.parse::<f64>().ok();
    Some((ticks(14)? + ticks(15)?) / 100.0)
}

/// Where [`bench_step`] starts from: trained networks, their Adam state, the learning rate.
pub struct StepStart {
    pub model: crate::field::model::IdrModel,
    pub optimizer: burn::optim::ModuleOptimizer,
    pub learning_rate: f64,
}

/// Training steps on `scene` with `config` from `start` (new networks at the config's learning
/// rate when `None`; the trainer's own step — forward, backward, NaN guard, Adam, weight
/// average — nothing written): the mean time of the whole step and of its tracing phase over
/// `steps` steps after one warm-up step, the CPU seconds per wall second, the SDF evaluations
/// per traced ray, and the peak memory. With `ray_tracer.occupancy` the grid is built and
/// rebuilt as in training ([`crate::train::occupancy`], no visual hull), its time in the
/// steps', its evaluations reported apart. A step the NaN guard rejects is counted and left out
/// of the means.
pub fn bench_step(
    scene: &crate::data::Scene,
    config: &crate::config::RunConfig,
    start: Option<StepStart>,
    steps: usize,
    device: &burn::tensor::Device,
) -> crate::Result<String> {
    use crate::field::model::IdrModel;
    use crate::train::sampling::PixelSampler;
    use crate::train::step::loss_switches;
    use crate::train::update::{network_optimizer, train_step, Learned, Schedule, StepScene};

    let StepStart {
        model,
        optimizer,
        learning_rate,
    } = start.unwrap_or_else(|| StepStart {
        model: IdrModel::new(config, device),
        optimizer: network_optimizer(config),
        learning_rate: config.train.learning_rate,
    });
    let average = (config.train.weight_average > 0.0).then(|| model.clone());
    let mut learned = Learned {
        model,
        optimizer,
        cameras: None,
        average,
    };
    let switches = loss_switches(config, scene);
    let sampler = PixelSampler::new(
        &scene.views,
        config.train.boundary_fraction,
        config.train.boundary_band_px,
    );
    let rays = switches.rays_per_step(config);
    let (mut trace_s, mut step_s, mut surface, mut traced) = (0.0, 0.0, 0usize, 0usize);
    // The rays the accepted steps traced (a small image can give fewer than `rays`).
    let mut traced_rays = 0usize;
    let (mut rejected, mut accepted) = (0, 0usize);
    // The trainer's grids: the masks' visual hull carved first.
    let mut occupancy = crate::train::occupancy::OccupancySchedule::new(
        crate::train::occupancy::session_hull(scene, &config.ray_tracer)?,
    );
    let mut cpu_start = None;
    for s in 0..=steps {
        if s == 1 {
            cpu_start = cpu_seconds();
        }
        let t1 = Instant::now();
        let grid = occupancy.grid_for(s, &learned.model.sdf, &config.ray_tracer);
        // The trainer's step (NaN guard, rollback snapshot, weight average), every hash-grid
        // level on: the cost of a step at the end of the level schedule.
        let schedule = Schedule {
            step: s,
            attempt: 0,
            alpha: config.loss.alpha,
            cos_anneal_ratio: 1.0,
            learning_rate,
            geometry_frozen: false,
            active_levels: config.sdf.hashgrid.levels,
        };
        let data = StepScene {
            scene,
            sampler: &sampler,
            occupancy: grid,
        };
        let result = train_step(&mut learned, data, config, switches, schedule, device);
        if s > 0 {
            step_s += t1.elapsed().as_secs_f64();
        }
        let Ok(values) = result else {
            rejected += 1;
            continue;
        };
        occupancy.record(values.drifted_points);
        if s > 0 {
            accepted += 1;
            trace_s += values.trace_seconds;
            surface += values.surface_rays;
            traced += values.trace_points;
            traced_rays += values.rays;
        }
    }
    // Wall and CPU time per timed step; the tracing's figures per accepted step.
    let n = steps.max(1) as f64;
    let cpu = cpu_seconds()
        .zip(cpu_start)
        .map_or(f64::NAN, |(b, a)| (b - a) / n);
    let accepted = accepted.max(1) as f64;
    let all_rays = traced_rays.max(1) as f64;
    let grid = if config.ray_tracer.occupancy {
        format!(
            "; {}: {:.1} per ray (the build before the first step included)",
            occupancy.summary(),
            occupancy.build_points as f64 / all_rays
        )
    } else {
        String::new()
    };
    let (tracing, surface_rays) = match switches.renderer {
        crate::config::RendererKind::Volume => (
            format!(
                "sampling ({} + {} samples per ray, {} up-sampling rounds, background: {})",
                config.volume.n_samples,
                config.volume.n_importance,
                config.volume.up_sample_steps,
                match learned.model.background {
                    Some(_) => format!(
                        "field {:?}, {} samples per ray",
                        config.volume.background_field.hidden,
                        config.volume.background_field.samples
                    ),
                    None => "constant".into(),
                }
            ),
            "rays in the sphere",
        ),
        _ => ("tracing".to_string(), "surface rays"),
    };
    Ok(format!(
        "step ({:?} renderer): sdf {:?} ({}) + appearance {:?}, feature {}, {} px/step, {} threads: {:.3} s/step \
         ({cpu:.2} CPU s/step, {:.2} cores busy; {} parts; {tracing} {:.3} s of it, {:.1} SDF evaluations per ray{grid}), {:.0} {surface_rays}/step, peak \
         memory {:.0} MiB{}",
        switches.renderer,
        config.sdf.hidden,
        match config.sdf.encoding {
            crate::config::SdfEncoding::Fourier => format!("Fourier, {} octaves", config.sdf.multires),
            crate::config::SdfEncoding::Hashgrid => {
                let h = &config.sdf.hashgrid;
                format!(
                    "hash grid {} levels × 2^{} × {}, N {}–{}",
                    h.levels, h.log2_table_size, h.features, h.base_resolution, h.max_resolution
                )
            }
        },
        config.appearance.hidden,
        config.feature_size,
        rays,
        rayon::current_num_threads(),
        step_s / n,
        cpu / (step_s / n),
        config.train.parallel_parts,
        trace_s / accepted,
        traced as f64 / all_rays,
        surface as f64 / accepted,
        peak_memory_mib().unwrap_or(f64::NAN),
        match rejected {
            0 => String::new(),
            r => format!("; {r} steps rejected by the NaN guard"),
        }
    ))
}

/// One Gauss-Newton iteration of `idr fit` on a fractal asteroid at subdivision `level`
/// (H = 0.8, σ = 0.05) seen in `views` views of w × h with shadows, from the sphere that covers
/// the masks (convex: no cast shadow) or, `from_truth`, from the asteroid itself (every cast
/// shadow of a fitted surface): the forward renders of all views, the linearisation (derivative
/// renders and the sparse Jacobian), 10 CG iterations on the normal equations, and a whole
/// damped iteration.
pub fn bench_fit(
    views: usize,
    (w, h): (u32, u32),
    level: usize,
    from_truth: bool,
) -> Result<String> {
    use crate::fit::gauss_newton::{GaussNewtonSettings, Problem};
    use crate::fit::init::{sphere_positions, sphere_radius_from_masks};
    use crate::fit::likelihood::{observations, ImageModel};
    use crate::fit::map::initial_state;
    use crate::fit::state::{level_meshes, AlbedoModel, Unknowns};
    use crate::mesh::fractal::{fractal_surface, FractalShape};
    use crate::mesh::prior::FractalPrior;
    use crate::raster::Light;
    use crate::synth::{synthesize, AlbedoPattern, CameraLayout, SynthSettings};
    use glam::DVec3;

    if views == 0 || level > 7 || w == 0 || h == 0 {
        return Err(crate::error::Error::Invalid(
            "bench fit: need --views >= 1, --level <= 7 and a non-empty image".into(),
        ));
    }
    let prior = FractalPrior {
        hurst: 0.8,
        sigma: 0.05,
        tau: 0.05,
    };
    let (srm, positions) = fractal_surface(FractalShape::Asteroid, &prior, level, 1);
    let light = Light {
        direction: DVec3::new(0.3, -0.5, 0.8),
        ambient: 0.3,
        direct: 0.7,
    };
    let settings = SynthSettings {
        views,
        layout: CameraLayout::Dtu,
        width: w,
        height: h,
        albedo: AlbedoPattern::Constant,
        light,
        light_frame: crate::raster::LightFrame::World,
        shadows: true,
        psf: 0.0,
        noise: 0.01,
        seed: 0,
    };
    let scene = synthesize(&srm.mesh(&positions), &settings)?;
    let obs = observations(&scene.views);
    let meshes = level_meshes(12, &icosahedron().faces, level);
    let start = if from_truth {
        let inverse = scene.scale_mat.inverse();
        positions
            .iter()
            .map(|&p| inverse.transform_point3(p))
            .collect()
    } else {
        sphere_positions(&meshes[level], sphere_radius_from_masks(&obs)?)
    };
    let state = initial_state(start, [0.5; 3], light, &obs);
    let problem = Problem {
        mesh: &meshes[level],
        observations: &obs,
        image: ImageModel {
            noise: 0.01,
            psf: 0.0,
            shadows: true,
        },
        prior,
        local_sigma: None,
        normaliser: true,
        unknowns: Unknowns {
            vertices: state.positions.len(),
            albedo: AlbedoModel::Constant,
            light: false,
            cameras: 0,
            centres: 0,
        },
        centre_sigma: None,
        albedo_sigma: None,
    };
    let t = Instant::now();
    let energy = problem.energy(&state)?;
    let forward_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let (j_data, j_prior, gradient) = problem.linearise(&state)?;
    let linearise_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let diagonal = j_data.column_squares();
    let b: Vec<f64> = gradient.iter().map(|g| -g).collect();
    let apply = |v: &[f64]| {
        let mut out = j_data.normal_mul(v);
        for (o, p) in out.iter_mut().zip(j_prior.normal_mul(v)) {
            *o += p;
        }
        out
    };
    std::hint::black_box(crate::fit::cg::conjugate_gradient(
        apply, &b, &diagonal, 10, 0.0,
    ));
    let cg_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let mut damping = GaussNewtonSettings::default().damping;
    let step = problem.iterate(
        &state,
        &energy,
        &mut damping,
        &GaussNewtonSettings::default(),
    )?;
    let iteration_s = t.elapsed().as_secs_f64();
    Ok(format!(
        "fit: level {level} ({} vertices, {} faces), {views} views of {w}x{h}, shadows, from the {}; \
         forward renders {forward_s:.2} s, linearise {linearise_s:.2} s (J: {} rows, {} non-zeros), \
         10 CG iterations {cg_s:.2} s; one damped Gauss-Newton iteration {iteration_s:.2} s \
         ({} CG iterations, accepted: {}, E {:.4e} -> {:.4e}); peak memory {} MiB",
        state.positions.len(),
        meshes[level].faces[level].len(),
        if from_truth { "truth" } else { "sphere" },
        j_data.rows(),
        j_data.nonzeros(),
        step.cg_iterations,
        step.accepted(),
        energy.total,
        step.energy.total,
        peak_memory_mib().map_or("n/a".to_string(), |m| format!("{m:.0}")),
    ))
}
