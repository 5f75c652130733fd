//! Pose errors of estimated cameras against reference cameras, after the similarity transform
//! (scale s, rotation A, translation b) that best maps the estimated camera centres onto the
//! reference ones (Umeyama 1991, least squares Σ‖yᵢ − (s A xᵢ + b)‖²; the rotation by Horn's
//! quaternion method, 1987). Per view: the rotation error ∠(R_ref, A R_est) in degrees
//! (camera-to-world rotations) and the centre error ‖c_ref − (s A c_est + b)‖ in the reference's
//! units (normalised space: object sphere radius 1).

use glam::{DMat3, DQuat, DVec3};
use serde::Serialize;

use super::{rotation_angle_between, Pose};

/// x ↦ s A x + b.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Similarity {
    pub scale: f64,
    pub rotation: DMat3,
    pub translation: DVec3,
}

impl Similarity {
    pub fn apply(&self, x: DVec3) -> DVec3 {
        self.scale * (self.rotation * x) + self.translation
    }
}

/// Eigenvector of the largest eigenvalue of a symmetric 4 × 4 matrix (cyclic Jacobi rotations).
fn dominant_eigenvector(mut a: [[f64; 4]; 4]) -> [f64; 4] {
    let mut v = [[0.0; 4]; 4];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _sweep in 0..50 {
        let off: f64 = (0..4)
            .flat_map(|i| (0..4).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum();
        let scale: f64 = (0..4).map(|i| a[i][i] * a[i][i]).sum::<f64>() + off;
        if off <= 1e-30 * scale.max(1e-300) {
            break;
        }
        for p in 0..3 {
            for q in p + 1..4 {
                if a[p][q] == 0.0 {
                    continue;
                }
                // The rotation in the (p, q) plane that zeroes a[p][q].
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let sign = if theta >= 0.0 { 1.0 } else { -1.0 };
                let t = sign / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for row in a.iter_mut() {
                    let (akp, akq) = (row[p], row[q]);
                    row[p] = c * akp - s * akq;
                    row[q] = s * akp + c * akq;
                }
                let (row_p, row_q) = (a[p], a[q]);
                for k in 0..4 {
                    a[p][k] = c * row_p[k] - s * row_q[k];
                    a[q][k] = s * row_p[k] + c * row_q[k];
                }
                for row in v.iter_mut() {
                    let (vkp, vkq) = (row[p], row[q]);
                    row[p] = c * vkp - s * vkq;
                    row[q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let best = (0..4)
        .max_by(|&i, &j| a[i][i].total_cmp(&a[j][j]))
        .expect("4 eigenvalues");
    std::array::from_fn(|k| v[k][best])
}

/// The similarity mapping `src` onto `dst` best in least squares; `None` with fewer than 3
/// points, mismatched lengths, non-finite values or all `src` points equal.
pub fn similarity_alignment(src: &[DVec3], dst: &[DVec3]) -> Option<Similarity> {
    if src.len() != dst.len() || src.len() < 3 {
        return None;
    }
    let n = src.len() as f64;
    let mean_src = src.iter().copied().sum::<DVec3>() / n;
    let mean_dst = dst.iter().copied().sum::<DVec3>() / n;
    let spread: f64 = src.iter().map(|x| (*x - mean_src).length_squared()).sum();
    if !spread.is_finite() || !mean_dst.is_finite() || spread <= 1e-300 {
        return None;
    }
    // Horn: with S_ab = Σ x'_a y'_b, the unit quaternion maximising Σ y'·A x' is the dominant
    // eigenvector of the symmetric matrix N(S).
    let mut s = [[0.0; 3]; 3];
    for (x, y) in src.iter().zip(dst) {
        let (x, y) = ((*x - mean_src).to_array(), (*y - mean_dst).to_array());
        for a in 0..3 {
            for b in 0..3 {
                s[a][b] += x[a] * y[b];
            }
        }
    }
    let [[sxx, sxy, sxz], [syx, syy, syz], [szx, szy, szz]] = s;
    let matrix = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let [w, x, y, z] = dominant_eigenvector(matrix);
    let rotation = DMat3::from_quat(DQuat::from_xyzw(x, y, z, w).normalize());
    // Umeyama's scale: Σ y'·A x' / Σ |x'|².
    let scale = src
        .iter()
        .zip(dst)
        .map(|(x, y)| (*y - mean_dst).dot(rotation * (*x - mean_src)))
        .sum::<f64>()
        / spread;
    Some(Similarity {
        scale,
        rotation,
        translation: mean_dst - scale * (rotation * mean_src),
    })
}

/// The errors of one view.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ViewPoseError {
    pub view: String,
    pub rotation_deg: f64,
    pub centre_error: f64,
}

/// Per-view and overall pose errors, with the alignment used.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PoseErrors {
    pub views: Vec<ViewPoseError>,
    pub rotation_mean_deg: f64,
    pub rotation_median_deg: f64,
    pub centre_mean: f64,
    pub centre_median: f64,
    /// s of the alignment (estimated → reference units).
    pub alignment_scale: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The errors of `estimated` against `reference` (same views in the same order, `names` for
/// the report); `None` where [`similarity_alignment`] has none.
pub fn pose_errors(estimated: &[Pose], reference: &[Pose], names: &[String]) -> Option<PoseErrors> {
    let centres = |poses: &[Pose]| poses.iter().map(|p| p.centre).collect::<Vec<_>>();
    let align = similarity_alignment(&centres(estimated), &centres(reference))?;
    let views: Vec<ViewPoseError> = estimated
        .iter()
        .zip(reference)
        .enumerate()
        .map(|(i, (e, r))| ViewPoseError {
            view: names.get(i).cloned().unwrap_or_else(|| i.to_string()),
            rotation_deg: rotation_angle_between(&r.rotation, &(align.rotation * e.rotation))
                .to_degrees(),
            centre_error: (r.centre - align.apply(e.centre)).length(),
        })
        .collect();
    let n = views.len() as f64;
    let rotations: Vec<f64> = views.iter().map(|v| v.rotation_deg).collect();
    let centre_errors: Vec<f64> = views.iter().map(|v| v.centre_error).collect();
    Some(PoseErrors {
        rotation_mean_deg: rotations.iter().sum::<f64>() / n,
        rotation_median_deg: median(rotations),
        centre_mean: centre_errors.iter().sum::<f64>() / n,
        centre_median: median(centre_errors),
        alignment_scale: align.scale,
        views,
    })
}

impl PoseErrors {
    /// One line: mean and median rotation and centre errors.
    pub fn summary(&self) -> String {
        format!(
            "rotation error mean {:.3}° median {:.3}°, centre error mean {:.4} median {:.4} (reference units; {} views)",
            self.rotation_mean_deg,
            self.rotation_median_deg,
            self.centre_mean,
            self.centre_median,
            self.views.len()
        )
    }
}
