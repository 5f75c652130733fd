//! `idr spectrum MESH`: the wavelet detail spectrum of a closed genus-0 mesh (remeshed
//! semi-regularly first), per level and as a log–log plot, optionally against a reference.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;
use idr::mesh::read_mesh;
use idr::mesh::remesh::{remesh, Projection, Remeshed};
use idr::mesh::spectrum::{spectrum, LevelSpectrum};
use idr::mesh::spectrum_report::{format_table, plot_spectra};
use idr::Error;

use super::refuse_existing_file;

#[derive(Args)]
pub struct SpectrumArgs {
    /// Mesh (.ply or .obj): closed, one component, genus 0.
    pub mesh: PathBuf,
    /// Reference mesh (e.g. the ground truth) to compare level by level.
    #[arg(long)]
    pub against: Option<PathBuf>,
    /// Subdivision levels of the semi-regular remesh.
    #[arg(long, default_value_t = 6)]
    pub levels: usize,
    /// How the subdivided sphere is put onto the mesh.
    #[arg(long, value_enum, default_value_t = Projection::Auto)]
    pub projection: Projection,
    /// Keep OBJ vertices split along UV seams (by default they are merged to close the mesh).
    #[arg(long)]
    pub keep_seams: bool,
    /// Where to write the log-log plot.
    #[arg(long, default_value = "spectrum.png")]
    pub plot: PathBuf,
    /// Replace an existing plot file.
    #[arg(long)]
    pub overwrite: bool,
}

pub fn run(args: SpectrumArgs) -> idr::Result<()> {
    if args.levels == 0 || args.levels > 9 {
        return Err(Error::Invalid("--levels must be between 1 and 9".into()));
    }
    refuse_existing_file(&args.plot, args.overwrite)?;
    let start = Instant::now();
    let test = remeshed_spectrum(&args.mesh, &args)?;
    let reference = args
        .against
        .as_ref()
        .map(|r| remeshed_spectrum(r, &args))
        .transpose()?;
    print!("{}", format_table(&test, reference.as_deref()));
    let name = |p: &Path| {
        p.file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
    };
    let test_name = name(&args.mesh);
    let reference_name = args.against.as_deref().map(name).unwrap_or_default();
    let mut curves: Vec<(&str, &[LevelSpectrum])> = vec![(&test_name, &test)];
    if let Some(r) = &reference {
        curves.push((&reference_name, r));
    }
    plot_spectra(&args.plot, &curves)?;
    println!(
        "plot: {}  ({:.2} s)",
        args.plot.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Reads and remeshes a mesh for its spectrum, warning about folds.
fn remeshed_spectrum(path: &Path, args: &SpectrumArgs) -> idr::Result<Vec<LevelSpectrum>> {
    let mesh = read_mesh(path, !args.keep_seams)?;
    let Remeshed {
        mesh: srm,
        positions,
        projection,
        folded_faces,
    } = remesh(&mesh, args.levels, args.projection).map_err(|msg| Error::data(path, msg))?;
    println!(
        "{}: {} vertices, {} faces; remeshed to level {} by {:?} projection ({} vertices)",
        path.display(),
        mesh.positions.len(),
        mesh.faces.len(),
        args.levels,
        projection,
        positions.len()
    );
    if folded_faces > 0 {
        eprintln!("warning: {}: the remesh folds {folded_faces} triangles; finer levels are less reliable", path.display());
    }
    Ok(spectrum(&srm, &positions))
}
