//! `idr extract RUN`: a trained run's surface as a mesh in world coordinates, optionally with
//! vertex colours from its appearance network; PLY or OBJ (+ MTL), with vertex normals.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use glam::DMat4;
use idr::mesh::measure::vertex_normals;
use idr::mesh::{mesh_format, write_mesh};
use idr::render::surface::{extract_surface, mesh_colours};
use idr::run::loaded::load_run;
use idr::Error;

use super::{refuse_existing_file, training_device};

/// Extracts the surface of a trained run.
#[derive(Args)]
pub struct ExtractArgs {
    /// Run folder of `idr train`.
    pub run: PathBuf,
    /// Grid points per axis over the bounding cube (default: the one the run chose from its
    /// images' pixel size, RUN/run.json's `extraction_resolution`, else 512).
    #[arg(long)]
    pub resolution: Option<usize>,
    /// Vertex colours from the appearance network (view direction = −normal).
    #[arg(long)]
    pub color: bool,
    /// Keep every component (default: the largest only).
    #[arg(long)]
    pub all_components: bool,
    /// Output mesh: .ply (binary, with normals and colours) or .obj (+ .mtl).
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long)]
    pub overwrite: bool,
}

/// The grid of a run that recorded none.
const DEFAULT_RESOLUTION: usize = 512;

pub fn run(args: ExtractArgs) -> idr::Result<()> {
    refuse_existing_file(&args.out, args.overwrite)?;
    mesh_format(&args.out)?;
    let device = training_device()?;
    let run = load_run(&args.run, &device)?;
    let resolution = args
        .resolution
        .or(run.info.extraction_resolution)
        .unwrap_or(DEFAULT_RESOLUTION);
    let start = Instant::now();
    let scale_mat = DMat4::from_cols_array(&run.info.scale_mat);
    let mut mesh = extract_surface(
        &run.model,
        &run.config,
        &scale_mat,
        resolution,
        !args.all_components,
    );
    let extracted = start.elapsed().as_secs_f64();
    if mesh.faces.is_empty() {
        return Err(Error::data(
            &args.run,
            "the SDF has no zero level set inside the bounding sphere",
        ));
    }
    if args.color {
        mesh.colors = Some(mesh_colours(&run.model, &mesh, &scale_mat));
    }
    if mesh.normals.is_none() {
        mesh.normals = Some(vertex_normals(&mesh));
    }
    write_mesh(&args.out, &mesh)?;
    println!(
        "{}: step {}, {}^3 grid: {} vertices, {} faces in {extracted:.2} s; written {}",
        run.checkpoint.display(),
        run.state.step,
        resolution,
        mesh.positions.len(),
        mesh.faces.len(),
        args.out.display()
    );
    Ok(())
}
