//! `idr eval`: the Chamfer distance of a mesh against ground truth (DTU protocol), the image
//! metrics, pose errors and Chamfer distance of a training run, or with `--curve` the
//! error-against-run-time curves of several runs; writes eval.json (or the PNG).

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;
use idr::camera::alignment::{pose_errors, PoseErrors};
use idr::data::{load_scene, matching_poses, LoadOptions, Scene};
use idr::eval::chamfer::{evaluation_points, mesh_chamfer, ChamferOptions, Culling};
use idr::eval::curves::plot_eval_curves;
use idr::eval::eval_csv::read_eval_csv;
use idr::eval::mask_culling::{MaskCulling, DEFAULT_DILATION};
use idr::eval::observed::{Observation, ObservedReference};
use idr::eval::resolved_scale::{multiscale, reference_spectrum, Multiscale};
use idr::eval::view_metrics::{exact_view_metrics, mean_of, view_metrics};
use idr::mesh::mesh_spectrum::MeshSpectrum;
use idr::mesh::spectrum::LevelSpectrum;
use idr::mesh::spectrum_report::{describe_comparison, format_table};
use idr::mesh::{read_mesh, TriMesh};
use idr::render::surface::{extract_surface, mesh_colours};
use idr::run::loaded::{load_run, LoadedRun};
use idr::Error;
use serde_json::Value;

use super::{
    culling_scene, observed_summary, read_gt, refuse_existing_file, training_device, view_indices,
};

#[derive(Args)]
pub struct EvalArgs {
    /// Predicted mesh (.ply or .obj, world coordinates), or a run folder of `idr train`
    /// (its surface is extracted and its views rendered for PSNR and mask IoU). With --curve:
    /// the run folders whose error-against-time curves to draw.
    #[arg(required = true, num_args = 1..)]
    pub inputs: Vec<PathBuf>,
    /// Ground truth: a mesh (sampled like the prediction) or a point cloud (used as is).
    #[arg(long)]
    pub gt: Option<PathBuf>,
    /// Draw RUN/eval.csv of each run (PSNR, mask IoU, Chamfer against seconds) into one PNG
    /// (--out, default curves.png).
    #[arg(long)]
    pub curve: bool,
    /// For a run: which views to render (`all` or `train`, or a comma list of indices); default every
    /// 8th.
    #[arg(long)]
    pub views: Option<String>,
    /// For a run: grid resolution of the extraction.
    #[arg(long, default_value_t = 256)]
    pub resolution: usize,
    /// For a run: the camera file (in the run's scene folder, or a path) to measure its poses
    /// against (default: the reference of a run that refined its cameras).
    #[arg(long)]
    pub cameras_ref: Option<PathBuf>,
    /// Scene whose masks cull the predicted points (a point seen outside a dilated mask is dropped).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Camera file of --data.
    #[arg(long)]
    pub cameras: Option<PathBuf>,
    /// Score only what the views of --data observed (DTU's observation masks): GT points no
    /// camera sees are left out, and so are predicted points whose nearest GT point is one of
    /// them; needs a GT mesh.
    #[arg(long, requires_all = ["gt", "data"])]
    pub observed: bool,
    /// Mask dilation for culling, pixels.
    #[arg(long, default_value_t = DEFAULT_DILATION)]
    pub dilation: u32,
    /// Sampling density and thinning radius d (world units); default 0.1% of the GT's
    /// bounding radius (DTU: 0.2 mm).
    #[arg(long)]
    pub density: Option<f64>,
    /// Distances at or above this are left out of the means (world units); default 10% of the
    /// GT's bounding radius (DTU: 20 mm).
    #[arg(long)]
    pub max_dist: Option<f64>,
    /// Subdivision levels of the multiscale comparison with --gt (remeshes of the prediction
    /// and of a GT without subdivision connectivity of its own).
    #[arg(long, default_value_t = 6)]
    pub levels: usize,
    /// Also render the surface with the exact renderer (`idr::raster`), its vertex colours as
    /// radiance — for a run the extracted mesh coloured by its appearance network, for a mesh
    /// file its own colours (with --data) — and report masked PSNR and mask IoU against the
    /// photographs: an evaluation that does not go through the neural renderer.
    #[arg(long)]
    pub exact: bool,
    /// Where to write the JSON result (or the PNG with --curve).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace an existing result file.
    #[arg(long)]
    pub overwrite: bool,
}

pub fn run(args: EvalArgs) -> idr::Result<()> {
    let start = Instant::now();
    if args.curve {
        return curves(&args);
    }
    let [input] = args.inputs.as_slice() else {
        return Err(Error::Invalid(
            "give one mesh or run folder (several only with --curve)".into(),
        ));
    };
    if args.levels == 0 || args.levels > 9 {
        return Err(Error::Invalid("--levels must be between 1 and 9".into()));
    }
    let reference = args
        .gt
        .as_ref()
        .map(|gt| read_reference(gt, &args))
        .transpose()?;
    let is_run = input.join(idr::run::folder::RUN_INFO).is_file();
    let out = args.out.clone().unwrap_or_else(|| {
        if is_run {
            input.join("eval.json")
        } else {
            PathBuf::from("eval.json")
        }
    });
    refuse_existing_file(&out, args.overwrite)?;
    let mut json = serde_json::json!({ "input": input.display().to_string() });
    let mesh = if is_run {
        run_metrics(input, &args, &mut json)?
    } else {
        let mesh = read_mesh(input, true)?;
        if args.exact {
            mesh_exact_metrics(input, &mesh, &args, &mut json)?;
        }
        Some(mesh)
    };
    match (&reference, mesh) {
        (Some(reference), Some(mesh)) => {
            if let Value::Object(fields) = chamfer_report(&mesh, reference, &args)? {
                for (key, value) in fields {
                    json[key] = value;
                }
            }
        }
        (None, _) if !is_run && !args.exact => {
            return Err(Error::Invalid("a mesh is evaluated against --gt GT".into()))
        }
        _ => {}
    }
    json["seconds"] = start.elapsed().as_secs_f64().into();
    std::fs::write(
        &out,
        serde_json::to_string_pretty(&json).expect("plain JSON") + "\n",
    )
    .map_err(|e| Error::io(&out, e))?;
    println!(
        "written {}  ({:.2} s)",
        out.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// `--curve`: the runs' RUN/eval.csv in one PNG, and their last rows printed.
fn curves(args: &EvalArgs) -> idr::Result<()> {
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("curves.png"));
    refuse_existing_file(&out, args.overwrite)?;
    let mut runs = Vec::new();
    for run in &args.inputs {
        let rows = read_eval_csv(&run.join("eval.csv"))?;
        let name = run.file_name().map_or_else(
            || run.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        if let Some(last) = rows.last() {
            let opt = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.4}"));
            println!(
                "{name}: {} evaluations; last at {:.0} s (step {}): PSNR {}, mask IoU {}, Chamfer {}",
                rows.len(),
                last.seconds,
                last.step,
                opt(last.psnr),
                opt(last.mask_iou),
                opt(last.chamfer)
            );
        }
        runs.push((name, rows));
    }
    plot_eval_curves(&out, &runs)?;
    println!("written {}", out.display());
    Ok(())
}

/// A run's view metrics and pose errors, printed and put into `json`; with `--gt` its extracted
/// surface for the Chamfer distance.
fn run_metrics(input: &Path, args: &EvalArgs, json: &mut Value) -> idr::Result<Option<TriMesh>> {
    let device = training_device()?;
    let run = load_run(input, &device)?;
    let scene = run.scene(None)?;
    let views: Vec<usize> = match args.views.as_deref() {
        None => (0..scene.views.len()).step_by(8).collect(),
        Some(spec) => view_indices(spec, scene.views.len())?,
    };
    let metrics = view_metrics(&run.model, &run.config, &scene, &views);
    for m in &metrics {
        let opt = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.3}"));
        println!(
            "view {}: PSNR {} dB, mask IoU {}",
            m.view,
            opt(m.psnr),
            opt(m.mask_iou)
        );
    }
    let (psnr, iou) = (
        mean_of(metrics.iter().map(|m| m.psnr)),
        mean_of(metrics.iter().map(|m| m.mask_iou)),
    );
    println!(
        "{} (step {}): mean PSNR {:.3} dB, mean mask IoU {:.4} over {} views",
        run.checkpoint.display(),
        run.state.step,
        psnr.unwrap_or(f64::NAN),
        iou.unwrap_or(f64::NAN),
        metrics.len()
    );
    json["step"] = run.state.step.into();
    json["views"] = serde_json::to_value(&metrics).expect("plain data");
    if let Some(errors) = run_pose_errors(&run, &scene, args.cameras_ref.as_deref())? {
        json["pose_errors"] = serde_json::to_value(&errors).expect("plain data");
    }
    json["psnr"] = psnr.into();
    json["mask_iou"] = iou.into();
    if !(args.exact || args.gt.is_some()) {
        return Ok(None);
    }
    let mut mesh = extract_surface(
        &run.model,
        &run.config,
        &scene.scale_mat,
        args.resolution,
        true,
    );
    if args.exact {
        mesh.colors = Some(mesh_colours(&run.model, &mesh, &scene.scale_mat));
        json["exact"] = exact_report(&mesh, &scene, &views)?;
    }
    Ok(args.gt.is_some().then_some(mesh))
}

/// `--exact` for a mesh file: its colours rendered in the views of `--data`.
fn mesh_exact_metrics(
    input: &Path,
    mesh: &TriMesh,
    args: &EvalArgs,
    json: &mut Value,
) -> idr::Result<()> {
    let Some(data) = &args.data else {
        return Err(Error::Invalid(
            "--exact on a mesh needs --data DIR: the photographs to compare with".into(),
        ));
    };
    if mesh.colors.is_none() {
        return Err(Error::data(
            input,
            "--exact needs vertex colours, and this mesh has none",
        ));
    }
    let options = LoadOptions {
        cameras: args.cameras.clone(),
        ..LoadOptions::default()
    };
    let scene = load_scene(data, &options)?;
    let views: Vec<usize> = match args.views.as_deref() {
        None => (0..scene.views.len()).step_by(8).collect(),
        Some(spec) => view_indices(spec, scene.views.len())?,
    };
    json["exact"] = exact_report(mesh, &scene, &views)?;
    Ok(())
}

/// The exact renders of a coloured world-space `mesh` in `views` of `scene`: printed, and as JSON.
fn exact_report(mesh: &TriMesh, scene: &Scene, views: &[usize]) -> idr::Result<Value> {
    let normalised = mesh.transformed(&scene.scale_mat.inverse());
    let colours: Vec<[f64; 3]> = mesh
        .colors
        .as_ref()
        .expect("coloured mesh")
        .iter()
        .map(|c| c.map(|v| f64::from(v) / 255.0))
        .collect();
    let metrics = exact_view_metrics(&normalised, &colours, scene, views);
    let (psnr, iou) = (
        mean_of(metrics.iter().map(|m| m.psnr)),
        mean_of(metrics.iter().map(|m| m.mask_iou)),
    );
    println!(
        "exact render of the mesh ({} faces, vertex colours): mean PSNR {:.3} dB, mean mask IoU {:.4} over {} views",
        mesh.faces.len(),
        psnr.unwrap_or(f64::NAN),
        iou.unwrap_or(f64::NAN),
        metrics.len()
    );
    Ok(serde_json::json!({ "views": metrics, "psnr": psnr, "mask_iou": iou }))
}

/// The ground truth of `--gt`: its evaluation points and the Chamfer settings (the flags, or
/// derived from its size), said in one line.
struct Reference {
    path: PathBuf,
    /// The GT as read (its faces hide what is behind them for --observed).
    mesh: TriMesh,
    points: Vec<glam::DVec3>,
    options: ChamferOptions,
    /// Bounding radius r of the GT.
    radius: f64,
    /// The GT's detail spectrum, or why it has none.
    spectrum: Result<MeshSpectrum, String>,
}

/// Reads `--gt` and settles the Chamfer options for it.
fn read_reference(path: &Path, args: &EvalArgs) -> idr::Result<Reference> {
    let (mesh, derived) = read_gt(
        path,
        args.density,
        args.max_dist,
        ["--density", "--max-dist"],
    )?;
    Ok(Reference {
        path: path.to_path_buf(),
        points: evaluation_points(&mesh, &derived.options),
        options: derived.options,
        radius: derived.radius,
        spectrum: reference_spectrum(&mesh, args.levels),
        mesh,
    })
}

/// Chamfer of a mesh against the GT in the DTU protocol, culled by `--data`'s masks if given;
/// prints the figures and returns them as JSON.
fn chamfer_report(
    predicted: &TriMesh,
    reference: &Reference,
    args: &EvalArgs,
) -> idr::Result<Value> {
    let scene = args
        .data
        .as_ref()
        .map(|dir| culling_scene(dir, args.cameras.clone()))
        .transpose()?;
    let culling = scene.as_ref().map(|s| MaskCulling::new(s, args.dilation));
    let options = reference.options;
    let observed = match &scene {
        Some(scene) if args.observed => {
            let observation = Observation::of_scene(scene, &reference.mesh)
                .map_err(|msg| Error::data(&reference.path, msg))?;
            ObservedReference::new(&observation, &reference.points, options.density)
        }
        _ => None,
    };
    if let Some(o) = &observed {
        println!("{}", observed_summary(o));
    }
    let measured = mesh_chamfer(
        predicted,
        observed
            .as_ref()
            .map_or(&reference.points[..], |o| o.points()),
        &options,
        Culling {
            masks: culling.as_ref(),
            observed: observed.as_ref(),
        },
    );
    let result = measured.result;
    let radius = reference.radius;
    let percent = |v: Option<f64>| v.filter(|_| radius > 0.0).map(|v| 100.0 * v / radius);
    let fmt = |v: Option<f64>| {
        v.map_or_else(
            || "n/a (no distance below max-dist)".to_string(),
            |v| format!("{v:.4}"),
        )
    };
    println!(
        "predicted points {} (of {} after thinning{}), reference points {}",
        result.predicted_points,
        measured.sampled,
        if args.data.is_some() {
            " and culling"
        } else {
            ""
        },
        result.reference_points
    );
    println!("accuracy      {}", fmt(result.accuracy));
    println!("completeness  {}", fmt(result.completeness));
    println!(
        "overall       {}  ({} % of the reference's bounding radius {radius:.4})",
        fmt(result.overall),
        fmt(percent(result.overall))
    );
    Ok(serde_json::json!({
        "gt": reference.path.display().to_string(),
        "density": options.density,
        "max_dist": options.max_dist,
        "culled_by": args.data.as_ref().map(|d| d.display().to_string()),
        "observed_only": observed.is_some(),
        "reference_points_sampled": reference.points.len(),
        "chamfer": result,
        "overall_percent_of_radius": percent(result.overall),
        "multiscale": multiscale_report(predicted, reference, args.levels),
    }))
}

/// The multiscale comparison with the GT (seed 000's spectra), printed and as JSON; "not
/// available (reason)" for surfaces that are not closed genus-0 ones.
fn multiscale_report(predicted: &TriMesh, reference: &Reference, levels: usize) -> Value {
    let outcome = match &reference.spectrum {
        Ok(gt) => multiscale(predicted, gt, levels),
        Err(reason) => Multiscale::NotAvailable(reason.clone()),
    };
    match (&outcome, &reference.spectrum) {
        (Multiscale::Compared { test, comparison }, Ok(gt)) => {
            println!("multiscale: prediction {}", test.describe());
            println!("multiscale: GT {}", gt.describe());
            print!("{}", format_table(test, Some(gt)));
            let level = |l: &LevelSpectrum| {
                serde_json::json!({
                    "level": l.level,
                    "mean_scale": l.mean_scale,
                    "mean_abs_normal": l.mean_abs_normal,
                })
            };
            serde_json::json!({
                "available": true,
                "prediction": test.levels.iter().map(level).collect::<Vec<_>>(),
                "prediction_trusted_levels": test.trusted,
                "gt": gt.levels.iter().map(level).collect::<Vec<_>>(),
                "gt_trusted_levels": gt.trusted,
                "ratio": comparison.ratio,
                "lost_from_level": comparison.lost_from,
                "resolved_scale": comparison.resolved_scale,
                "summary": describe_comparison(comparison),
            })
        }
        (Multiscale::NotAvailable(reason), _) | (_, Err(reason)) => {
            println!("multiscale: not available ({reason})");
            serde_json::json!({ "available": false, "reason": reason })
        }
    }
}

/// The pose errors of `run`'s cameras (refined, or the fixed ones it used) against `reference`
/// (a camera file of the run's scene) or the run's own reference; printed per view and overall.
fn run_pose_errors(
    run: &LoadedRun,
    scene: &Scene,
    reference: Option<&Path>,
) -> idr::Result<Option<PoseErrors>> {
    let reference_scene = match reference {
        Some(file) => Some(run.info.load_scene_with_cameras(Some(file.to_path_buf()))?),
        None => run.info.load_reference_scene()?,
    };
    let Some(reference_scene) = reference_scene else {
        return Ok(None);
    };
    let poses: Vec<_> = scene.views.iter().map(|v| v.camera.pose).collect();
    let names: Vec<String> = scene.views.iter().map(|v| v.name.clone()).collect();
    let reference_poses = matching_poses(scene, &reference_scene)?;
    let Some(errors) = pose_errors(&poses, &reference_poses, &names) else {
        eprintln!("warning: no pose errors: the alignment needs 3 or more distinct camera centres");
        return Ok(None);
    };
    for v in &errors.views {
        println!(
            "view {}: rotation error {:.3}°, centre error {:.4}",
            v.view, v.rotation_deg, v.centre_error
        );
    }
    println!(
        "cameras ({}) against {}: {}",
        if run.poses.is_some() {
            "refined"
        } else {
            "fixed"
        },
        reference_scene.camera_file.display(),
        errors.summary()
    );
    Ok(Some(errors))
}
