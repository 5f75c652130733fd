//! Leave out what a scene does not need: the settings a new run takes from its data
//! ([`crate::config::AdaptConfig`], measured by [`super::scene_measures`]), each with the
//! reason it is printed with and recorded under in RUN/run.json. A switch off, or a config
//! value that already differs from IDR's, keeps the config's choice and says so.

use std::path::{Path, PathBuf};

use crate::config::{AppearanceMode, BackgroundModel, RendererKind, RunConfig};
use crate::data::idr::{IDR_CAMERAS, MASK_DIR, NEUS_CAMERAS};
use crate::data::{detect_format, Format, Scene};
use crate::error::{Error, Result};
use crate::fit::hull::{visual_hull, VisualHull};
use crate::run::folder::{DecisionRecord, RunInfo, RUN_INFO};

use super::scene_measures::{
    background_colour, colour_spread, mask_agreement, object_coverage, pixel_footprint,
};
use super::step::{loss_switches, renderer_for};

/// The name of the background model's decision in RUN/run.json.
const BACKGROUND_MODEL: &str = "background model";
/// The name of the camera file's decision in RUN/run.json.
pub const CAMERA_FILE: &str = "camera file";

/// What [`decide`] chose.
#[derive(Clone, Debug, Default)]
pub struct Decisions {
    pub records: Vec<DecisionRecord>,
    /// The grid of `idr extract` without `--resolution`.
    pub extraction_resolution: Option<usize>,
    /// The mean colour outside the object.
    pub background_colour: Option<[f64; 3]>,
}

impl Decisions {
    pub fn record(&mut self, setting: &str, choice: impl Into<String>, reason: impl Into<String>) {
        self.records.push(DecisionRecord {
            setting: setting.into(),
            choice: choice.into(),
            reason: reason.into(),
        });
    }

    /// One line per decision, as `idr train` prints them.
    pub fn lines(&self) -> Vec<String> {
        self.records
            .iter()
            .map(|d| format!("{}: {} ({})", d.setting, d.choice, d.reason))
            .collect()
    }
}

/// Takes the settings of `config.adapt` from `scene` (a new run's), changing `config` where a
/// decision says so.
pub fn decide(scene: &Scene, config: &mut RunConfig) -> Result<Decisions> {
    let mut decisions = Decisions::default();
    let masks = scene.has_masks();
    let (renderer, why) = renderer_for(config, scene);
    decisions.record("renderer", renderer.name(), why);
    let volume = renderer == RendererKind::Volume;
    if volume {
        let measured = config.volume.background_model == BackgroundModel::Auto;
        let (model, why) = background_model_for(config, scene);
        config.volume.background_model = model;
        decisions.record(BACKGROUND_MODEL, model.name(), why);
        decide_sparseness(config, measured, &mut decisions);
    }
    decisions.record(
        "mask loss",
        if loss_switches(config, scene).mask {
            "on"
        } else {
            "off"
        },
        match (masks, config.loss.mask, volume) {
            (false, _, _) => "the scene has no masks",
            (true, _, true) => "the volume renderer uses none: the masks are not used",
            (true, true, false) => "every view has a mask",
            (true, false, false) => "loss.mask = false",
        },
    );
    decide_cameras(scene, config, masks, &mut decisions);
    // The hull's surface carries the points whose colours the views are compared on.
    let hull = (masks && config.adapt.appearance && config.appearance.mode == AppearanceMode::Idr)
        .then(|| {
            visual_hull(
                scene,
                config.ray_tracer.bounding_sphere,
                config.adapt.hull_resolution,
            )
        });
    decide_appearance(scene, config, hull.as_ref(), &mut decisions);
    decide_sampling(scene, config, &mut decisions);
    decide_extraction(scene, config, &mut decisions);
    decide_background(scene, config, &mut decisions);
    Ok(decisions)
}

/// The camera file of a new run of the scene folder `dir` read without `--cameras`, decided
/// before the scene is read (`adapt.camera_file`): NeuS's `cameras_sphere.npz` for a folder in
/// IDR's layout with no mask folder and that file beside `cameras.npz`, when the run renders
/// volumes; else `None` (the layout's default). Both files image the same photographs, but
/// NeuS normalised its scenes so that the unit sphere holds the object alone (DTU 65: the
/// cameras 4.1 radii from the centre, against 2.8 with IDR's `cameras.npz`, whose sphere also
/// holds the table and parts of the backdrop). With masks the sphere's size does not matter
/// (the mask loss carves what lies outside them); without masks everything inside the sphere
/// is the SDF's to explain, and what lies outside it the background model's.
pub fn camera_file_for(dir: &Path, config: &RunConfig) -> Option<(PathBuf, String)> {
    let applies = config.adapt.camera_file
        && detect_format(dir).ok() == Some(Format::Idr)
        && !dir.join(MASK_DIR).is_dir()
        && dir.join(NEUS_CAMERAS).is_file()
        && config.renderer.kind.resolve(false, dir).0 == RendererKind::Volume;
    applies.then(|| {
        (
            PathBuf::from(NEUS_CAMERAS),
            format!(
                "no masks: NeuS's normalisation puts the object alone in the bounding sphere, \
                 {IDR_CAMERAS}'s the table and backdrop too; --cameras {IDR_CAMERAS} overrides"
            ),
        )
    })
}

/// The camera file a run reads `dir` with (`None`: the layout's default), and the reason when
/// [`camera_file_for`] decided it: the `given` one (`--cameras`/`--init-cameras`); for a run
/// that goes on from `resumed` (its folder), the camera file of its run.json — a different
/// given one is refused, naming both, because a camera file is part of the scene's
/// normalisation and the checkpoint was trained in the recorded one — or, for a run folder
/// without run.json (an older version's), the given one or the layout's default, never a
/// decision; for a new run, the decision.
pub fn run_camera_file(
    dir: &Path,
    given: Option<PathBuf>,
    resumed: Option<&Path>,
    config: &RunConfig,
) -> Result<(Option<PathBuf>, Option<String>)> {
    let run = match resumed {
        Some(run) if run.join(RUN_INFO).is_file() => run,
        Some(_) => return Ok((given, None)),
        None => {
            return Ok(match given {
                Some(file) => (Some(file), None),
                None => match camera_file_for(dir, config) {
                    Some((file, why)) => (Some(file), Some(why)),
                    None => (None, None),
                },
            })
        }
    };
    let own = RunInfo::read(run)?.cameras;
    match given {
        Some(file) if own.as_ref().map(|f| dir.join(f)) != Some(dir.join(&file)) => {
            Err(Error::data(
                run,
                format!(
                    "the run was trained with camera file {}, not {}: leave out \
                     --cameras/--init-cameras (a camera file is part of the scene's normalisation)",
                    own.map_or("(the layout's default)".into(), |f| f.display().to_string()),
                    file.display()
                ),
            ))
        }
        _ => Ok((own, None)),
    }
}

/// The background model of a volume-rendered run: `volume.background_model`, `auto` resolved
/// to NeRF++'s field when the views' background (outside the masks, else the image border) is
/// not one colour (RMS spread above `adapt.background_spread`, 0.05) and to the constant
/// colour otherwise, with the reason. A surface-rendered run needs none: `auto` or `field` is
/// then `constant` (the colour rides along unused).
pub fn background_model_for(config: &RunConfig, scene: &Scene) -> (BackgroundModel, String) {
    let model = config.volume.background_model;
    let uniform = config.adapt.background_spread;
    let volume = config
        .renderer
        .kind
        .resolve(scene.has_masks(), &scene.root)
        .0
        == RendererKind::Volume;
    match (model, volume) {
        (BackgroundModel::Auto, false) => (
            BackgroundModel::Constant,
            "surface rendering uses no background".into(),
        ),
        (BackgroundModel::Auto, true) => match background_colour(scene) {
            Some((_, spread)) if spread > uniform => (
                BackgroundModel::Field,
                format!("NeRF++'s inverted-sphere field: the background is not one colour (RMS spread {spread:.3} > {uniform})"),
            ),
            Some((_, spread)) => (
                BackgroundModel::Constant,
                format!("one learned colour: the background is one colour (RMS spread {spread:.3} ≤ {uniform})"),
            ),
            None => (
                BackgroundModel::Constant,
                "one learned colour: no background pixel to measure".into(),
            ),
        },
        (BackgroundModel::Field, false) => (
            BackgroundModel::Constant,
            "surface rendering uses no background: volume.background_model = field left out"
                .into(),
        ),
        (model, _) => (model, "set by volume.background_model".into()),
    }
}

/// The background model of a run continued from its checkpoint (`--resume`, `idr bench step
/// --run`) whose config says `model`: an explicit model as it is; `auto` — a RUN/config.toml
/// written before the field existed, or a library caller's config — the model its start
/// recorded in RUN/run.json, else the constant colour (a run without that record has no field
/// in its checkpoint). `info`: the run's RUN/run.json ([`RunInfo::read_if_present`]).
pub fn resumed_background_model(model: BackgroundModel, info: Option<&RunInfo>) -> BackgroundModel {
    if model != BackgroundModel::Auto {
        return model;
    }
    let recorded = info.and_then(|info| {
        let record = info
            .decisions
            .iter()
            .find(|d| d.setting == BACKGROUND_MODEL)?;
        [BackgroundModel::Constant, BackgroundModel::Field]
            .into_iter()
            .find(|m| m.name() == record.choice)
    });
    recorded.unwrap_or(BackgroundModel::Constant)
}

fn decide_cameras(scene: &Scene, config: &mut RunConfig, masks: bool, decisions: &mut Decisions) {
    let a = &config.adapt;
    if config.train.train_cameras {
        decisions.record("cameras", "refined", "train.train_cameras = true");
        return;
    }
    if !a.cameras {
        decisions.record("cameras", "fixed", "adapt.cameras = false");
        return;
    }
    if !masks {
        decisions.record("cameras", "fixed", "no masks to check them against");
        return;
    }
    let agreement = mask_agreement(
        scene,
        config.ray_tracer.bounding_sphere,
        a.check_pixels,
        a.camera_tolerance_px,
    );
    let (worst, value) = agreement
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))
        .map(|(i, &c)| (i, c))
        .unwrap_or((0, 1.0));
    let consistent = value >= a.camera_coverage;
    let evidence = format!(
        "the other views' masks (± {} px) confirm ≥ {value:.3} of each view's object pixels (least: view `{}`; consistent at ≥ {})",
        a.camera_tolerance_px, scene.views[worst].name, a.camera_coverage
    );
    if consistent {
        decisions.record("cameras", "fixed", evidence);
    } else if a.auto_cameras {
        config.train.train_cameras = true;
        decisions.record(
            "cameras",
            "refined",
            format!("inconsistent: {evidence}; --auto-cameras"),
        );
    } else {
        decisions.record(
            "cameras",
            "fixed, refinement suggested",
            format!("inconsistent: {evidence}; --auto-cameras or --init-cameras would refine them"),
        );
    }
}

fn decide_appearance(
    scene: &Scene,
    config: &mut RunConfig,
    hull: Option<&Result<VisualHull>>,
    decisions: &mut Decisions,
) {
    let a = &config.adapt;
    let mode = config.appearance.mode;
    let name = |m: AppearanceMode| match m {
        AppearanceMode::Idr => "idr",
        AppearanceMode::NoViewDir => "no_view_dir",
        AppearanceMode::NoNormal => "no_normal",
    };
    if !a.appearance || mode != AppearanceMode::Idr {
        let why = if a.appearance {
            "appearance.mode"
        } else {
            "adapt.appearance = false"
        };
        decisions.record("appearance", name(mode), why);
        return;
    }
    let hull = match hull {
        Some(Ok(h)) => &h.mesh,
        Some(Err(e)) => {
            decisions.record("appearance", "idr", format!("no visual hull: {e}"));
            return;
        }
        None => {
            decisions.record("appearance", "idr", "no masks to find the surface with");
            return;
        }
    };
    // Two grid cells: how far the hull's first crossing may lie from the one another view saw.
    let cell = 2.0 * config.ray_tracer.bounding_sphere / (a.hull_resolution - 1) as f64;
    match colour_spread(scene, hull, a.colour_points, 2.0 * cell) {
        Some((spread, points)) if spread <= a.colour_spread => {
            config.appearance.mode = AppearanceMode::NoViewDir;
            decisions.record(
                "appearance",
                "no_view_dir",
                format!("the views agree on the colour of the hull's points (Lambertian): median RMS spread {spread:.3} ≤ {} over {points} points", a.colour_spread),
            );
        }
        Some((spread, points)) => decisions.record(
            "appearance",
            "idr",
            format!(
                "the views' colours of the hull's points differ: median RMS spread {spread:.3} > {} over {points} points",
                a.colour_spread
            ),
        ),
        None => decisions.record(
            "appearance",
            "idr",
            "no hull point is seen by three views",
        ),
    }
}

fn decide_sampling(scene: &Scene, config: &mut RunConfig, decisions: &mut Decisions) {
    let a = &config.adapt;
    let pixels = config.train.pixels_per_step;
    let coverage = object_coverage(scene);
    let Some(c) = coverage.filter(|_| a.sampling) else {
        let why = if a.sampling {
            "no masks to measure the object's size"
        } else {
            "adapt.sampling = false"
        };
        decisions.record("pixels per step", pixels.to_string(), why);
        return;
    };
    let expected = pixels as f64 * c;
    if expected >= a.min_object_rays as f64 {
        decisions.record(
            "pixels per step",
            pixels.to_string(),
            format!(
                "the object fills {:.1}% of the images: ~{expected:.0} object rays per step ≥ {}",
                100.0 * c,
                a.min_object_rays
            ),
        );
        return;
    }
    // c > 0: a view with no object pixel fails the scene check earlier; guarded anyway.
    let wanted = (a.min_object_rays as f64 / c.max(1e-6)).ceil() as usize;
    let raised = wanted
        .div_ceil(64)
        .saturating_mul(64)
        .min(a.max_pixels_per_step);
    config.train.pixels_per_step = raised.max(pixels);
    decisions.record(
        "pixels per step",
        config.train.pixels_per_step.to_string(),
        format!(
            "the object fills {:.1}% of the images: {pixels} pixels would give ~{expected:.0} object rays per step < {} (at most adapt.max_pixels_per_step = {})",
            100.0 * c,
            a.min_object_rays,
            a.max_pixels_per_step
        ),
    );
}

fn decide_extraction(scene: &Scene, config: &RunConfig, decisions: &mut Decisions) {
    let a = &config.adapt;
    if !a.extraction {
        decisions.record(
            "extraction grid",
            "idr extract's",
            "adapt.extraction = false",
        );
        return;
    }
    let footprint = pixel_footprint(scene);
    let span = 2.0 * config.ray_tracer.bounding_sphere;
    // footprint > 0 for any camera off the origin; a camera at the origin gets the finest grid.
    let cells = if footprint > 0.0 && footprint.is_finite() {
        (span / footprint).ceil() as usize
    } else {
        a.max_extraction
    };
    let n = cells
        .div_ceil(64)
        .saturating_mul(64)
        .clamp(a.min_extraction, a.max_extraction);
    decisions.extraction_resolution = Some(n);
    decisions.record(
        "extraction grid",
        format!("{n}³"),
        format!(
            "a pixel spans {footprint:.4} at the object's centre: {cells} cells across the bounding cube, within [{}, {}]",
            a.min_extraction, a.max_extraction
        ),
    );
}

/// SparseNeuS's sparseness term for a volume-rendered run (`adapt.sparseness`): on at
/// `adapt.sparseness_weight` with the background field, off with the constant background (the
/// model `measured` from the views' background by `auto`, or set in the config); a weight set
/// in the config is kept.
fn decide_sparseness(config: &mut RunConfig, measured: bool, decisions: &mut Decisions) {
    let set = config.loss.sparseness_weight;
    let field = config.volume.background_model == BackgroundModel::Field;
    let (choice, why) = if set > 0.0 {
        (format!("{set}"), "loss.sparseness_weight set".to_string())
    } else if !config.adapt.sparseness {
        ("off".into(), "adapt.sparseness = false".into())
    } else {
        let model = match (measured, field) {
            (true, true) => "the background is not one colour",
            (true, false) => "one background colour",
            (false, true) => "volume.background_model = field",
            (false, false) => "volume.background_model = constant",
        };
        if field {
            let w = config.adapt.sparseness_weight;
            config.loss.sparseness_weight = w;
            (
                format!("{w}"),
                format!(
                    "{model}: the sphere holds more than the object, and without masks nothing \
                     else empties what the colours leave open"
                ),
            )
        } else {
            (
                "off".into(),
                format!("{model}: nothing but the object in the sphere"),
            )
        }
    };
    decisions.record("sparseness", choice, why);
}

fn decide_background(scene: &Scene, config: &RunConfig, decisions: &mut Decisions) {
    if !config.adapt.background {
        decisions.record("background", "not measured", "adapt.background = false");
        return;
    }
    let source = if scene.has_masks() {
        "outside the masks"
    } else {
        "on the image border"
    };
    let Some((mean, spread)) = background_colour(scene) else {
        decisions.record("background", "unknown", format!("no pixel {source}"));
        return;
    };
    decisions.background_colour = Some(mean.to_array());
    let uniform = config.adapt.background_spread;
    let kind = if spread > uniform {
        "varied"
    } else if mean.max_element() <= 0.05 {
        "black"
    } else if mean.min_element() >= 0.95 {
        "white"
    } else {
        "uniform"
    };
    decisions.record(
        "background",
        kind,
        format!(
            "{source}: mean colour ({:.2}, {:.2}, {:.2}), RMS spread {spread:.3} (one colour at ≤ {uniform})",
            mean.x, mean.y, mean.z
        ),
    );
}
