//! Pinhole cameras: decomposition of a projection matrix P = K [R | t] into intrinsics K,
//! rotation R and centre C, rays through pixels, projection of points, and the pose type that
//! camera refinement perturbs.
//!
//! Conventions, used everywhere in `idr`:
//! - Camera axes are OpenCV's: x right, y down, z forward (the viewing direction).
//! - Pixel coordinates (u, v) = (column, row); **integer coordinates are pixel centres** (as in
//!   IDR's `load_K_Rt_from_P` + `np.mgrid` rays): pixel (i, j) covers [i−½, i+½] × [j−½, j+½]
//!   and a W×H image spans [−½, W−½] × [−½, H−½].
//! - Projection: x_cam = R X + t, (u, v, 1)ᵀ ∝ K x_cam, depth = z of x_cam; C = −Rᵀ t.

use glam::{DMat3, DMat4, DQuat, DVec2, DVec3, DVec4};

pub mod alignment;

/// Why a projection matrix could not be decomposed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DecomposeError {
    /// P has a NaN or infinite entry.
    NonFinite,
    /// The left 3×3 block of P is (numerically) singular: no camera centre.
    Singular,
}

impl std::fmt::Display for DecomposeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DecomposeError::NonFinite => write!(f, "projection matrix has NaN or infinite entries"),
            DecomposeError::Singular => {
                write!(
                    f,
                    "projection matrix is singular (its left 3x3 block has rank < 3)"
                )
            }
        }
    }
}

/// Camera pose in world coordinates: `rotation` is camera-to-world (its columns are the camera's
/// x, y, z axes in world coordinates) and `centre` is the optical centre.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub rotation: DMat3,
    pub centre: DVec3,
}

impl Pose {
    /// The pose of a camera at `centre` looking at `target`, with image "up" (−y) as close to
    /// `up` as possible: z = (target − centre)/‖·‖, x = (z × up)/‖·‖, y = z × x. `None` if the
    /// centre is the target or `up` is parallel to the viewing direction.
    pub fn look_at(centre: DVec3, target: DVec3, up: DVec3) -> Option<Pose> {
        let z = (target - centre).try_normalize()?;
        let x = z.cross(up).try_normalize()?;
        Some(Pose {
            rotation: DMat3::from_cols(x, z.cross(x), z),
            centre,
        })
    }

    /// R, the world-to-camera rotation.
    pub fn world_to_camera(&self) -> DMat3 {
        self.rotation.transpose()
    }

    /// t = −R C.
    pub fn translation(&self) -> DVec3 {
        -(self.world_to_camera() * self.centre)
    }

    /// Viewing direction (the camera's +z axis) in world coordinates.
    pub fn forward(&self) -> DVec3 {
        self.rotation.z_axis
    }

    /// The pose moved by a rotation increment ω (axis × angle in radians, world frame, applied on
    /// the left: R' = exp([ω]×) R) and a shift of the centre: the parametrisation that camera
    /// refinement optimises.
    pub fn perturbed(&self, omega: DVec3, delta_centre: DVec3) -> Pose {
        Pose {
            rotation: rotation_from_axis_angle(omega) * self.rotation,
            centre: self.centre + delta_centre,
        }
    }

    /// The camera-to-world rotation as a unit quaternion.
    pub fn quaternion(&self) -> DQuat {
        DQuat::from_mat3(&self.rotation).normalize()
    }
}

/// exp([ω]×): the rotation by |ω| radians about ω/|ω| (identity for ω = 0).
pub fn rotation_from_axis_angle(omega: DVec3) -> DMat3 {
    let angle = omega.length();
    if angle < 1e-300 {
        DMat3::IDENTITY
    } else {
        DMat3::from_axis_angle(omega / angle, angle)
    }
}

/// The rotation of the quaternion q = (1, ω/2)/‖(1, ω/2)‖ — the Cayley map of the Gibbs vector
/// ω/2: the rotation by 2·atan(‖ω‖/2) about ω/‖ω‖, equal to exp([ω]×) to second order, smooth
/// everywhere (no division by ‖ω‖). Camera refinement parametrises pose increments with it:
/// for q = (w, x, y, z) with n² = w² + x² + y² + z²,
///   R = (1/n²) [[w²+x²−y²−z², 2(xy−wz), 2(xz+wy)], [2(xy+wz), w²−x²+y²−z², 2(yz−wx)],
///               [2(xz−wy), 2(yz+wx), w²−x²−y²+z²]].
pub fn rotation_increment(omega: DVec3) -> DMat3 {
    let [x, y, z] = (omega / 2.0).to_array();
    let n2 = 1.0 + x * x + y * y + z * z;
    // Rows of R; glam's from_cols takes columns, hence the transpose.
    DMat3::from_cols_array(&[
        1.0 + x * x - y * y - z * z,
        2.0 * (x * y - z),
        2.0 * (x * z + y),
        2.0 * (x * y + z),
        1.0 - x * x + y * y - z * z,
        2.0 * (y * z - x),
        2.0 * (x * z - y),
        2.0 * (y * z + x),
        1.0 - x * x - y * y + z * z,
    ])
    .transpose()
        * (1.0 / n2)
}

/// The rotation nearest to `m` (its orthogonal polar factor), by the Newton iteration
/// M ← ½ (M + M⁻ᵀ), which converges quadratically from a near-orthogonal start; `None` if `m` is
/// not finite, singular or a reflection (det ≤ 0). Camera files store rotations in f32, whose
/// columns are orthonormal only to ~1e-7: without this, Rᵀ ≠ R⁻¹ at that level.
pub fn nearest_rotation(m: DMat3) -> Option<DMat3> {
    if !m.is_finite() || m.determinant() <= 0.0 {
        return None;
    }
    let mut r = m;
    for _ in 0..30 {
        let next = 0.5 * (r + r.inverse().transpose());
        let change = (next - r)
            .to_cols_array()
            .iter()
            .fold(0.0f64, |a, v| a.max(v.abs()));
        r = next;
        if change < 1e-15 {
            break;
        }
    }
    Some(r)
}

/// The angle in radians of the relative rotation aᵀ b: acos((tr(aᵀ b) − 1) / 2), clamped.
pub fn rotation_angle_between(a: &DMat3, b: &DMat3) -> f64 {
    let r = a.transpose() * *b;
    let trace = r.x_axis.x + r.y_axis.y + r.z_axis.z;
    ((trace - 1.0) / 2.0).clamp(-1.0, 1.0).acos()
}

/// A pinhole camera: upper-triangular intrinsics `k` (K[2,2] = 1, positive focal lengths,
/// skew allowed) and a pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub k: DMat3,
    pub pose: Pose,
}

impl Camera {
    /// Builds a camera from focal lengths, principal point (pixel-centre convention) and pose.
    pub fn from_intrinsics(fx: f64, fy: f64, cx: f64, cy: f64, skew: f64, pose: Pose) -> Self {
        let k = DMat3::from_cols(
            DVec3::new(fx, 0.0, 0.0),
            DVec3::new(skew, fy, 0.0),
            DVec3::new(cx, cy, 1.0),
        );
        Camera { k, pose }
    }

    /// Decomposes the 3×4 projection P (the first three rows of `p`; the fourth is ignored, as
    /// for IDR's 4×4 `world_mat · scale_mat`) into K, R and t by an RQ decomposition of the left
    /// 3×3 block M = K R (Gram–Schmidt on the rows of M from the last one up, which makes K's
    /// diagonal positive). P is projective, so it is first negated if det M < 0 (then det R = +1),
    /// and K is divided by K[2,2]; t = K⁻¹ p₄ before that division.
    pub fn from_projection(p: &DMat4) -> Result<Self, DecomposeError> {
        let rows = [p.row(0), p.row(1), p.row(2)];
        if rows.iter().any(|r| !r.is_finite()) {
            return Err(DecomposeError::NonFinite);
        }
        // det M = det Mᵀ: the rows as columns will do.
        let m_transposed =
            DMat3::from_cols(rows[0].truncate(), rows[1].truncate(), rows[2].truncate());
        let sign = if m_transposed.determinant() < 0.0 {
            -1.0
        } else {
            1.0
        };
        let (m0, m1, m2) = (
            sign * rows[0].truncate(),
            sign * rows[1].truncate(),
            sign * rows[2].truncate(),
        );
        let p4 = sign * DVec3::new(rows[0].w, rows[1].w, rows[2].w);
        let scale = (m0.length_squared() + m1.length_squared() + m2.length_squared()).sqrt();
        let tiny = 1e-12 * scale;
        if scale == 0.0 {
            return Err(DecomposeError::Singular);
        }
        // m2 = k22 r2;  m1 = k11 r1 + k12 r2;  m0 = k00 r0 + k01 r1 + k02 r2.
        let k22 = m2.length();
        if k22 <= tiny {
            return Err(DecomposeError::Singular);
        }
        let r2 = m2 / k22;
        let k12 = m1.dot(r2);
        let u1 = m1 - k12 * r2;
        let k11 = u1.length();
        if k11 <= tiny {
            return Err(DecomposeError::Singular);
        }
        let r1 = u1 / k11;
        let k02 = m0.dot(r2);
        let k01 = m0.dot(r1);
        let u0 = m0 - k01 * r1 - k02 * r2;
        let k00 = u0.length();
        if k00 <= tiny {
            return Err(DecomposeError::Singular);
        }
        let r0 = u0 / k00;
        let k_raw = DMat3::from_cols(
            DVec3::new(k00, 0.0, 0.0),
            DVec3::new(k01, k11, 0.0),
            DVec3::new(k02, k12, k22),
        );
        let t = k_raw.inverse() * p4;
        let world_to_camera = DMat3::from_cols(r0, r1, r2).transpose();
        let rotation = world_to_camera.transpose();
        let centre = -(rotation * t);
        let mut k = k_raw * (1.0 / k22);
        k.z_axis.z = 1.0;
        if !k.is_finite() || !centre.is_finite() {
            return Err(DecomposeError::Singular);
        }
        Ok(Camera {
            k,
            pose: Pose { rotation, centre },
        })
    }

    /// P = K [R | t] as a 4×4 matrix with last row (0, 0, 0, 1), the layout of IDR's `world_mat`.
    pub fn projection(&self) -> DMat4 {
        let r = self.pose.world_to_camera();
        let t = self.pose.translation();
        let kr = self.k * r;
        let kt = self.k * t;
        DMat4::from_cols(
            kr.x_axis.extend(0.0),
            kr.y_axis.extend(0.0),
            kr.z_axis.extend(0.0),
            DVec4::new(kt.x, kt.y, kt.z, 1.0),
        )
    }

    pub fn fx(&self) -> f64 {
        self.k.x_axis.x
    }
    pub fn fy(&self) -> f64 {
        self.k.y_axis.y
    }
    pub fn skew(&self) -> f64 {
        self.k.y_axis.x
    }
    /// Principal point (pixel-centre convention).
    pub fn principal_point(&self) -> DVec2 {
        DVec2::new(self.k.z_axis.x, self.k.z_axis.y)
    }

    /// Point in camera coordinates: x_cam = R X + t = R (X − C).
    pub fn to_camera(&self, x: DVec3) -> DVec3 {
        self.pose.world_to_camera() * (x - self.pose.centre)
    }

    /// Projects a world point: its pixel coordinates and its depth (camera z). Points with
    /// depth ≤ 0 are behind the camera; their pixel is then meaningless (and non-finite at 0).
    pub fn project(&self, x: DVec3) -> (DVec2, f64) {
        let xc = self.to_camera(x);
        let h = self.k * xc;
        (DVec2::new(h.x / h.z, h.y / h.z), xc.z)
    }

    /// The pixel (column, row) nearest to the projection of `x`, if `x` is in front of the
    /// camera and projects inside a width × height image.
    pub fn pixel_of(&self, x: DVec3, width: u32, height: u32) -> Option<(u32, u32)> {
        let (p, depth) = self.project(x);
        let (col, row) = (p.x.round(), p.y.round());
        let inside =
            depth > 0.0 && col >= 0.0 && row >= 0.0 && col < width as f64 && row < height as f64;
        inside.then_some((col as u32, row as u32))
    }

    /// Unit direction (world coordinates) of the ray from the centre through `pixel`:
    /// d ∝ Rᵀ K⁻¹ (u, v, 1)ᵀ.
    pub fn ray_direction(&self, pixel: DVec2) -> DVec3 {
        let d_cam = self.k.inverse() * DVec3::new(pixel.x, pixel.y, 1.0);
        (self.pose.rotation * d_cam).normalize()
    }

    /// The same camera for an image downscaled by an integer `factor` (pixel blocks of
    /// factor × factor, the right/bottom remainder cropped): a pixel centre x of the original
    /// grid maps to x' = (x + ½)/n − ½, so K' = A K with A = [[1/n, 0, (1−n)/2n], [0, 1/n, (1−n)/2n], [0, 0, 1]].
    pub fn downscaled(&self, factor: u32) -> Camera {
        let n = factor as f64;
        let o = (1.0 - n) / (2.0 * n);
        let a = DMat3::from_cols(
            DVec3::new(1.0 / n, 0.0, 0.0),
            DVec3::new(0.0, 1.0 / n, 0.0),
            DVec3::new(o, o, 1.0),
        );
        Camera {
            k: a * self.k,
            pose: self.pose,
        }
    }

    /// Whether the whole ball (centre, radius) lies in front of the camera and inside the
    /// viewing frustum of a width × height image: its distance to each of the four side planes
    /// through the image border (pixel edges at −½ and W−½, H−½) and to the image plane is at
    /// least the radius, on the inner side.
    pub fn sees_ball(&self, centre: DVec3, radius: f64, width: u32, height: u32) -> bool {
        let (w, h) = (width as f64 - 0.5, height as f64 - 0.5);
        let corners = [
            DVec2::new(-0.5, -0.5),
            DVec2::new(w, -0.5),
            DVec2::new(w, h),
            DVec2::new(-0.5, h),
        ];
        let mid = self.ray_direction(DVec2::new((w - 0.5) / 2.0, (h - 0.5) / 2.0));
        let dirs = corners.map(|c| self.ray_direction(c));
        let rel = centre - self.pose.centre;
        if rel.dot(self.pose.forward()) < radius {
            return false;
        }
        (0..4).all(|i| {
            let mut n = dirs[i].cross(dirs[(i + 1) % 4]).normalize();
            if n.dot(mid) < 0.0 {
                n = -n;
            }
            n.dot(rel) >= radius
        })
    }
}

/// Rays through the pixel centres `pixels` (row-major indices) of a `width`-wide image: the
/// camera centre and unit directions, one per pixel.
pub fn pixel_rays(camera: &Camera, width: u32, pixels: &[usize]) -> (Vec<DVec3>, Vec<DVec3>) {
    let dirs = pixels
        .iter()
        .map(|&p| {
            let (col, row) = (p % width as usize, p / width as usize);
            camera.ray_direction(DVec2::new(col as f64, row as f64))
        })
        .collect();
    (vec![camera.pose.centre; pixels.len()], dirs)
}
