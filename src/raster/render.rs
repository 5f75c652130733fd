//! The exact object-space renderer: each pixel's value is the exact area integral, over the
//! pixel square, of the radiance of the visible parts of the triangles. This file holds the
//! public entry points and the per-triangle sequence; the steps live in their own files.
//!
//! For a triangle T (projected by the pinhole camera, `projection.rs`; a triangle reaching
//! behind the near plane z = [`NEAR`] or far outside the image is first clipped to a guard
//! frustum, so the front part of one crossing the camera plane is kept):
//! 1. visible(T) = T − ∪_O (O ∩ {u : 1/z_O(u) > 1/z_T(u)}), exact because 1/z is affine on
//!    the image (`visibility.rs`), done tile by tile over 8×8-pixel tiles of occluder
//!    candidates (`bins.rs`).
//! 2. With shadows, lit(T) is the same subtraction in light space (orthographic along the light
//!    direction ℓ, height h = X·ℓ), mapped back onto T's image through T's plane
//!    (`shadows.rs`). With derivatives, both subtractions are first done in values
//!    ([`FirstPass`]): faces wholly visible (lit) or hidden (dark) skip the dual arithmetic,
//!    and the others subtract only the occluders (casters) that hide a part of them, without
//!    the tiles.
//! 3. Radiance: L = albedo · (ambient + direct · max(0, n·ℓ) · [lit]), n the face normal on
//!    the side facing the camera (two-sided for open meshes; back faces culled for closed ones),
//!    the albedo interpolated affinely over T's image (`shading.rs`).
//! 4. Every piece is clipped against each pixel square it touches; the pixel gets area ×
//!    radiance, the coverage gets the area (`shading.rs`).
//!
//! The code is generic over [`Real`], so running it with [`Dual`] numbers gives exact
//! derivatives of the same integrals with respect to vertex positions, albedo and light, and
//! optionally the camera pose (a rotation increment ω and the centre C, `projection.rs`).

use std::borrow::Cow;

use glam::DVec3;
use rayon::prelude::*;

use super::polygon::Polygon;
pub use super::projection::NEAR;
use super::projection::{face_corners, image_triangles, Tri, View};
use super::real::{Dual, Real, V3};
use super::shading::{accumulate, Fragment, Rendered, Surface};
use super::shadows::LightSpace;
use super::visibility::{Cover, Occluders, Uncovered};
use crate::camera::Camera;
use crate::mesh::topology::is_closed;
use crate::mesh::TriMesh;

/// A directional light with ambient term.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    /// Direction towards the light (any non-zero length; normalised inside).
    pub direction: DVec3,
    pub ambient: f64,
    pub direct: f64,
}

/// The frame a scene's light direction is fixed in.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum LightFrame {
    /// One light for every view, fixed in the world (a sun over a turntable).
    #[default]
    World,
    /// Fixed in each camera's frame (x right, y down, z forward): a light mounted on the
    /// camera, or a rotating asteroid imaged at one phase angle — in the object's frame the
    /// sun turns with the viewer, so every side is lit in some view.
    Camera,
}

impl LightFrame {
    /// The frame's name in files (`light.json`, `calibration.json`).
    pub fn name(self) -> &'static str {
        match self {
            LightFrame::World => "world",
            LightFrame::Camera => "camera",
        }
    }
}

impl Light {
    /// The light in world coordinates for `camera`: with [`LightFrame::Camera`] the direction
    /// d_world = R_c2w d_camera, otherwise unchanged.
    pub fn in_view(&self, frame: LightFrame, camera: &Camera) -> Light {
        match frame {
            LightFrame::World => *self,
            LightFrame::Camera => Light {
                direction: camera.pose.rotation * self.direction,
                ..*self
            },
        }
    }
}

/// Rendering switches.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    pub shadows: bool,
    /// Colour of uncovered pixel area.
    pub background: [f64; 3],
    /// [`render_with_derivatives`] also differentiates with respect to the camera pose
    /// ([`ParamLayout::rotation`], [`ParamLayout::centre`]); [`render`] ignores it. Off by
    /// default: the pose variables cost a few more entries in most gradients.
    pub pose_derivatives: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            shadows: true,
            background: [0.0; 3],
            pose_derivatives: false,
        }
    }
}

/// Where each parameter sits in a derivative's sparse index: the vertex positions, the light
/// (direction vector, ambient, direct), the vertex albedo, then — with `pose` — the camera
/// pose: the rendered camera is `camera.pose.perturbed(ω, ΔC)` (camera-to-world rotation
/// exp([ω]×) R, the increment in the world frame applied on the left, as camera refinement's
/// (ω, Δc); centre C + ΔC), differentiated at ω = 0, ΔC = 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ParamLayout {
    pub vertices: usize,
    /// Whether the six pose parameters (ω, ΔC) are there.
    pub pose: bool,
}

impl ParamLayout {
    /// Vertex `v`'s coordinate `axis` (0, 1, 2 = x, y, z).
    pub fn position(&self, v: usize, axis: usize) -> u32 {
        (3 * v + axis) as u32
    }
    /// Component `k` of the light direction vector (before normalisation).
    pub fn light_direction(&self, k: usize) -> u32 {
        (3 * self.vertices + k) as u32
    }
    pub fn ambient(&self) -> u32 {
        (3 * self.vertices + 3) as u32
    }
    pub fn direct(&self) -> u32 {
        (3 * self.vertices + 4) as u32
    }
    /// Vertex `v`'s albedo channel `c`.
    pub fn albedo(&self, v: usize, c: usize) -> u32 {
        (3 * self.vertices + 5 + 3 * v + c) as u32
    }
    /// Pose parameter `k`: ω for k < 3, the centre for k = 3..6 (whether or not `pose`).
    fn pose_index(&self, k: usize) -> u32 {
        (6 * self.vertices + 5 + k) as u32
    }
    /// Component `k` of the camera's rotation increment ω (`None` without pose parameters).
    pub fn rotation(&self, k: usize) -> Option<u32> {
        self.pose.then(|| self.pose_index(k))
    }
    /// Component `k` of the camera centre (`None` without pose parameters).
    pub fn centre(&self, k: usize) -> Option<u32> {
        self.pose.then(|| self.pose_index(3 + k))
    }
    pub fn count(&self) -> usize {
        6 * self.vertices + 5 + if self.pose { 6 } else { 0 }
    }
}

/// The scene in the scalar type R.
struct Inputs<'a, R> {
    positions: Vec<V3<R>>,
    albedo: Vec<[R; 3]>,
    faces: &'a [[u32; 3]],
    light_direction: V3<R>,
    ambient: R,
    direct: R,
}

/// One view of the scene, prepared: what the per-triangle work reads.
struct Frame<'a, R> {
    input: &'a Inputs<'a, R>,
    view: View<R>,
    size: (u32, u32),
    /// The faces in the image, binned by tile.
    image: Occluders<Tri<R>>,
    /// Unit direction towards the light, ℓ.
    light: V3<R>,
    /// The faces in light space, when shadows are on and the direct light is not zero.
    shadows: Option<LightSpace<R>>,
    /// With derivatives, the scene in values: the first passes.
    values: Option<FirstPass>,
}

/// The scene of a derivative render in values: the first passes ([`Occluders::cover`],
/// [`LightSpace::shadowing`]) that decide, in f64, which faces are wholly visible (lit),
/// hidden (dark) or partly — and then by which occluders (casters) — so that the pass in
/// derivatives subtracts only those, from the whole face and without the tiles.
struct FirstPass {
    positions: Vec<V3<f64>>,
    image: Occluders<Tri<f64>>,
    shadows: Option<LightSpace<f64>>,
}

impl<'a, R: Real> Frame<'a, R> {
    fn new(
        input: &'a Inputs<'a, R>,
        view: View<R>,
        size: (u32, u32),
        options: &RenderOptions,
        cull_back_faces: bool,
    ) -> Self {
        let image = image_triangles(&input.positions, input.faces, &view, size, cull_back_faces);
        let light = input.light_direction.normalized();
        let use_shadows = options.shadows && input.direct.value() != 0.0;
        let shadows = use_shadows
            .then(|| LightSpace::new(&input.positions, input.faces, &light, cull_back_faces));
        let values = R::DIFFERENTIATED.then(|| {
            let positions: Vec<V3<f64>> = input
                .positions
                .iter()
                .map(|p| V3::constant(p.value()))
                .collect();
            let image = image_triangles(
                &positions,
                input.faces,
                &view.values(),
                size,
                cull_back_faces,
            );
            // ℓ's values: the same f64 arithmetic as normalising the values.
            let light = V3::<f64>::constant(light.value());
            let shadows = use_shadows
                .then(|| LightSpace::new(&positions, input.faces, &light, cull_back_faces));
            FirstPass {
                positions,
                image,
                shadows,
            }
        });
        Frame {
            input,
            view,
            size,
            image,
            light,
            shadows,
            values,
        }
    }

    /// The fragments of face `index`, L = albedo · (ambient + direct · max(0, n·ℓ) · [lit]):
    /// the ambient term over its visible pieces (which also records their coverage), the
    /// direct term over its lit pieces — one pass of the sum where the whole face is lit.
    fn triangle_fragments(&self, index: usize) -> Vec<Fragment<R>> {
        let mut out = Vec::new();
        let Some(t) = &self.image.triangles[index] else {
            return out;
        };
        let Uncovered {
            pieces: visible,
            whole,
        } = self.visible_pieces(index, t);
        if visible.is_empty() {
            return out;
        }
        let face = self.input.faces[index];
        let surface = Surface::new(t, face.map(|v| &self.input.albedo[v as usize]));
        let ambient = &self.input.ambient;
        let n_dot_l = t.normal.dot(&self.light);
        let lit = (self.input.direct.value() != 0.0 && n_dot_l.value() > 0.0)
            .then(|| self.lit_pieces(index, &visible, whole))
            .flatten();
        let direct = || self.input.direct.times(&n_dot_l);
        match lit {
            // Wholly lit: one pass over the visible pieces with the whole radiance.
            Some(Cow::Borrowed(_)) => {
                let weight = ambient.plus(&direct());
                surface.rasterize(&visible, self.size, &weight, true, &mut out);
            }
            Some(Cow::Owned(lit)) => {
                surface.rasterize(&visible, self.size, ambient, true, &mut out);
                surface.rasterize(&lit, self.size, &direct(), false, &mut out);
            }
            None => surface.rasterize(&visible, self.size, ambient, true, &mut out),
        }
        out
    }

    /// The parts of face `index` (`t`) that no other face hides; with derivatives, after the
    /// first pass: the whole face when wholly visible, else only the faces that hide part of it
    /// subtracted.
    fn visible_pieces(&self, index: usize, t: &Tri<R>) -> Uncovered<R> {
        let cover = self.values.as_ref().and_then(|values| {
            let tv = values.image.triangles[index].as_ref()?;
            Some(values.image.cover(index, &tv.poly, &tv.inv_depth, tv.scale))
        });
        let among = match cover {
            Some(Cover::Whole) => {
                return Uncovered {
                    pieces: vec![t.poly.clone()],
                    whole: true,
                }
            }
            Some(Cover::Covered) => {
                return Uncovered {
                    pieces: Vec::new(),
                    whole: false,
                }
            }
            Some(Cover::Partly(hiders)) => Some(hiders),
            None => None,
        };
        self.image.uncovered_among(
            index,
            &t.poly,
            &t.inv_depth,
            t.scale,
            among.as_deref(),
            None,
        )
    }

    /// The parts of face `index`'s visible pieces (`whole`: the whole face) that the light
    /// reaches: all of them without shadows; `None` when the face is degenerate in light space
    /// (then it gets no direct light).
    fn lit_pieces<'v>(
        &self,
        index: usize,
        visible: &'v [Polygon<R>],
        whole: bool,
    ) -> Option<Cow<'v, [Polygon<R>]>> {
        let Some(light) = &self.shadows else {
            return Some(Cow::Borrowed(visible));
        };
        let face = &self.input.faces[index];
        let mut casters = None;
        if let Some(FirstPass {
            positions,
            shadows: Some(values),
            ..
        }) = &self.values
        {
            match values.shadowing(index, face_corners(positions, face))? {
                Cover::Whole => return Some(Cow::Borrowed(visible)),
                Cover::Covered => return Some(Cow::Owned(Vec::new())),
                Cover::Partly(hiders) => casters = Some(hiders),
            }
        }
        let x = face_corners(&self.input.positions, face);
        light.lit_pieces(index, x, &self.view, (visible, whole), casters.as_deref())
    }
}

/// Every (piece, pixel) fragment of the scene in one view, face by face in parallel.
fn render_fragments<R: Real + Send + Sync>(
    input: &Inputs<R>,
    view: View<R>,
    width: u32,
    height: u32,
    options: &RenderOptions,
    cull_back_faces: bool,
) -> Vec<Fragment<R>> {
    let frame = Frame::new(input, view, (width, height), options, cull_back_faces);
    (0..frame.image.triangles.len())
        .into_par_iter()
        .flat_map_iter(|index| frame.triangle_fragments(index))
        .collect()
}

/// The point `p` as variables, coordinate k indexed by `index(k)`.
fn dual_point(p: DVec3, index: impl Fn(usize) -> u32) -> V3<Dual> {
    V3::new(
        Dual::variable(p.x, index(0)),
        Dual::variable(p.y, index(1)),
        Dual::variable(p.z, index(2)),
    )
}

/// The layout of a mesh's derivative parameters and its inputs as [`Dual`] numbers.
fn dual_inputs<'a>(
    mesh: &'a TriMesh,
    albedo: &[[f64; 3]],
    light: &Light,
    pose: bool,
) -> (ParamLayout, Inputs<'a, Dual>) {
    let layout = ParamLayout {
        vertices: mesh.positions.len(),
        pose,
    };
    let positions = mesh
        .positions
        .iter()
        .enumerate()
        .map(|(v, &p)| dual_point(p, |k| layout.position(v, k)))
        .collect();
    let albedo = albedo
        .iter()
        .enumerate()
        .map(|(v, a)| [0, 1, 2].map(|c| Dual::variable(a[c], layout.albedo(v, c))))
        .collect();
    let inputs = Inputs {
        positions,
        albedo,
        faces: &mesh.faces,
        light_direction: dual_point(light.direction, |k| layout.light_direction(k)),
        ambient: Dual::variable(light.ambient, layout.ambient()),
        direct: Dual::variable(light.direct, layout.direct()),
    };
    (layout, inputs)
}

/// `camera` for a width × height image as [`Dual`] numbers: with the pose variables of
/// `layout` when it has them (ω at 0, the centre at C), else constant.
fn dual_view(camera: &Camera, size: (u32, u32), layout: &ParamLayout) -> View<Dual> {
    if !layout.pose {
        return View::new(camera, size);
    }
    View::with_pose(
        camera,
        size,
        dual_point(camera.pose.centre, |k| layout.pose_index(3 + k)),
        Some(dual_point(DVec3::ZERO, |k| layout.pose_index(k))),
    )
}

/// Back faces can be culled when the mesh is closed and outward (then they are never seen).
fn cullable(mesh: &TriMesh) -> bool {
    is_closed(mesh) && crate::mesh::measure::signed_volume(mesh) > 0.0
}

/// Renders `mesh` (per-vertex `albedo`, linear RGB) seen by `camera` in a width × height image.
pub fn render(
    mesh: &TriMesh,
    albedo: &[[f64; 3]],
    camera: &Camera,
    width: u32,
    height: u32,
    light: &Light,
    options: &RenderOptions,
) -> Rendered {
    assert_eq!(albedo.len(), mesh.positions.len(), "one albedo per vertex");
    let inputs = Inputs {
        positions: mesh.positions.iter().map(|&p| V3::constant(p)).collect(),
        albedo: albedo.to_vec(),
        faces: &mesh.faces,
        light_direction: V3::constant(light.direction),
        ambient: light.ambient,
        direct: light.direct,
    };
    let view = View::new(camera, (width, height));
    let fragments = render_fragments(&inputs, view, width, height, options, cullable(mesh));
    accumulate(fragments, width, height, options.background).2
}

/// `mesh` with its albedo as the colour — ambient 1, no direct light, no shadows — over
/// `background`: coverage maps and false-colour images (e.g. a fit's σ per vertex).
pub fn render_albedo(
    mesh: &TriMesh,
    albedo: &[[f64; 3]],
    camera: &Camera,
    (width, height): (u32, u32),
    background: [f64; 3],
) -> Rendered {
    let light = Light {
        direction: DVec3::Z,
        ambient: 1.0,
        direct: 0.0,
    };
    let options = RenderOptions {
        shadows: false,
        background,
        ..RenderOptions::default()
    };
    render(mesh, albedo, camera, width, height, &light, &options)
}

/// Exact derivatives of a render: per pixel, the RGB values as [`Dual`] numbers whose sparse
/// gradients index the parameters of [`ParamLayout`].
#[derive(Clone, Debug)]
pub struct Derivatives {
    pub layout: ParamLayout,
    pub rgb: Vec<[Dual; 3]>,
    pub coverage: Vec<Dual>,
}

/// [`render`] with the derivatives of every pixel with respect to vertex positions, vertex
/// albedo and the light (direction vector, ambient, direct intensity), and with
/// `options.pose_derivatives` the camera pose ([`ParamLayout`]).
pub fn render_with_derivatives(
    mesh: &TriMesh,
    albedo: &[[f64; 3]],
    camera: &Camera,
    width: u32,
    height: u32,
    light: &Light,
    options: &RenderOptions,
) -> (Rendered, Derivatives) {
    assert_eq!(albedo.len(), mesh.positions.len(), "one albedo per vertex");
    let (layout, inputs) = dual_inputs(mesh, albedo, light, options.pose_derivatives);
    let view = dual_view(camera, (width, height), &layout);
    let fragments = render_fragments(&inputs, view, width, height, options, cullable(mesh));
    let (rgb, coverage, rendered) = accumulate(fragments, width, height, options.background);
    (
        rendered,
        Derivatives {
            layout,
            rgb,
            coverage,
        },
    )
}
