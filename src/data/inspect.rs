//! `idr inspect`: a summary of a scene — layout, views, resolution, mask coverage, focal
//! lengths, camera distances in normalised units, unit-sphere visibility — and warnings for
//! whatever would trouble training.

use std::fmt;

use glam::DVec3;

use super::Scene;

/// min / mean / max of a list of numbers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stats {
    pub min: f64,
    pub mean: f64,
    pub max: f64,
}

impl Stats {
    /// `None` for an empty list.
    pub fn of(values: impl IntoIterator<Item = f64>) -> Option<Stats> {
        let (mut min, mut max, mut sum, mut n) = (f64::INFINITY, f64::NEG_INFINITY, 0.0, 0usize);
        for v in values {
            min = min.min(v);
            max = max.max(v);
            sum += v;
            n += 1;
        }
        (n > 0).then(|| Stats {
            min,
            mean: sum / n as f64,
            max,
        })
    }
}

impl fmt::Display for Stats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "min {:.4}  mean {:.4}  max {:.4}",
            self.min, self.mean, self.max
        )
    }
}

/// What `idr inspect` prints.
#[derive(Clone, Debug)]
pub struct Report {
    pub format: String,
    pub root: String,
    pub camera_file: String,
    pub views: usize,
    /// Distinct image sizes (width, height), sorted.
    pub resolutions: Vec<(u32, u32)>,
    /// Fraction of object pixels per view; `None` without masks.
    pub mask_coverage: Option<Stats>,
    pub fx: Stats,
    pub fy: Stats,
    /// ‖C‖ in normalised units (the object's bounding sphere has radius 1).
    pub centre_distance: Stats,
    /// Views whose frustum does not hold the whole unit sphere.
    pub views_not_seeing_sphere: Vec<String>,
    pub warnings: Vec<String>,
}

impl Report {
    /// Whether every camera sees the whole unit sphere.
    pub fn all_see_unit_sphere(&self) -> bool {
        self.views_not_seeing_sphere.is_empty()
    }
}

fn name_list(names: &[String]) -> String {
    const SHOWN: usize = 8;
    let mut s = names
        .iter()
        .take(SHOWN)
        .cloned()
        .collect::<Vec<_>>()
        .join(", ");
    if names.len() > SHOWN {
        s.push_str(&format!(", … ({} in all)", names.len()));
    }
    s
}

/// Summarises a loaded scene.
pub fn inspect(scene: &Scene) -> Report {
    let views = &scene.views;
    let mut resolutions: Vec<(u32, u32)> = views
        .iter()
        .map(|v| (v.image.width, v.image.height))
        .collect();
    resolutions.sort_unstable();
    resolutions.dedup();
    let cameras = views.iter().map(|v| v.camera);
    let fx = Stats::of(cameras.clone().map(|c| c.fx())).expect("a scene has at least one view");
    let fy = Stats::of(cameras.clone().map(|c| c.fy())).expect("a scene has at least one view");
    let centre_distance =
        Stats::of(cameras.map(|c| c.pose.centre.length())).expect("a scene has at least one view");
    let mask_coverage = if scene.has_masks() {
        Stats::of(
            views
                .iter()
                .filter_map(|v| v.mask.as_ref().map(|m| m.coverage())),
        )
    } else {
        None
    };
    let views_not_seeing_sphere: Vec<String> = views
        .iter()
        .filter(|v| {
            !v.camera
                .sees_ball(DVec3::ZERO, 1.0, v.image.width, v.image.height)
        })
        .map(|v| v.name.clone())
        .collect();

    let mut warnings = scene.warnings.clone();
    let named = |pred: &dyn Fn(&super::View) -> bool| -> Vec<String> {
        views
            .iter()
            .filter(|v| pred(v))
            .map(|v| v.name.clone())
            .collect()
    };
    let inside = named(&|v| v.camera.pose.centre.length() <= 1.0);
    if !inside.is_empty() {
        warnings.push(format!(
            "camera inside the unit sphere: {}",
            name_list(&inside)
        ));
    }
    let border = named(&|v| v.mask.as_ref().is_some_and(|m| m.touches_border()));
    if !border.is_empty() {
        warnings.push(format!(
            "mask touches the image border (object cut off?): {}",
            name_list(&border)
        ));
    }
    let empty = named(&|v| v.mask.as_ref().is_some_and(|m| m.coverage() == 0.0));
    if !empty.is_empty() {
        warnings.push(format!("empty mask: {}", name_list(&empty)));
    }
    if resolutions.len() > 1 {
        warnings.push(format!(
            "views have {} different image sizes",
            resolutions.len()
        ));
    }
    Report {
        format: scene.format.to_string(),
        root: scene.root.display().to_string(),
        camera_file: scene.camera_file.display().to_string(),
        views: views.len(),
        resolutions,
        mask_coverage,
        fx,
        fy,
        centre_distance,
        views_not_seeing_sphere,
        warnings,
    }
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let sizes: Vec<String> = self
            .resolutions
            .iter()
            .map(|(w, h)| format!("{w}x{h}"))
            .collect();
        writeln!(f, "scene            {}", self.root)?;
        writeln!(f, "format           {}", self.format)?;
        writeln!(f, "cameras          {}", self.camera_file)?;
        writeln!(f, "views            {}", self.views)?;
        writeln!(f, "resolution       {}", sizes.join(", "))?;
        match &self.mask_coverage {
            Some(s) => writeln!(f, "mask coverage    {s}")?,
            None => writeln!(f, "mask coverage    no masks")?,
        }
        writeln!(f, "focal fx (px)    {}", self.fx)?;
        writeln!(f, "focal fy (px)    {}", self.fy)?;
        writeln!(
            f,
            "camera distance  {}  (normalised units; object sphere radius 1)",
            self.centre_distance
        )?;
        writeln!(
            f,
            "unit sphere      {}",
            if self.all_see_unit_sphere() {
                "seen whole by every camera".to_string()
            } else {
                format!(
                    "not seen whole by {} views",
                    self.views_not_seeing_sphere.len()
                )
            }
        )?;
        if self.warnings.is_empty() {
            writeln!(f, "warnings         none")?;
        }
        for w in &self.warnings {
            writeln!(f, "warning: {w}")?;
        }
        Ok(())
    }
}
