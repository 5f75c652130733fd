//! `idr spectrum MESH`: the wavelet detail spectrum of a closed genus-0 mesh (its own
//! subdivision connectivity when it has one, else remeshed semi-regularly, with the levels finer
//! than the input's sampling flagged), per level and as a log–log plot, optionally against a
//! reference.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;
use idr::mesh::mesh_spectrum::{mesh_spectrum, MeshSpectrum, SpectrumSource};
use idr::mesh::read_mesh;
use idr::mesh::remesh::Projection;
use idr::mesh::spectrum::LevelSpectrum;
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
    /// Subdivision levels of the semi-regular remesh (a mesh with subdivision connectivity of
    /// its own keeps its levels).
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
    print!("{}", format_table(&test, reference.as_ref()));
    let name = |p: &Path| {
        p.file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
    };
    let test_name = name(&args.mesh);
    let reference_name = args.against.as_deref().map(name).unwrap_or_default();
    let mut curves: Vec<(&str, &[LevelSpectrum])> = vec![(&test_name, &test.levels)];
    if let Some(r) = &reference {
        curves.push((&reference_name, &r.levels));
    }
    plot_spectra(&args.plot, &curves)?;
    println!(
        "plot: {}  ({:.2} s)",
        args.plot.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Reads a mesh and takes its spectrum, saying how, and warning about folds.
fn remeshed_spectrum(path: &Path, args: &SpectrumArgs) -> idr::Result<MeshSpectrum> {
    let mesh = read_mesh(path, !args.keep_seams)?;
    let s =
        mesh_spectrum(&mesh, args.levels, args.projection).map_err(|msg| Error::data(path, msg))?;
    println!(
        "{}: {} vertices, {} faces; {}",
        path.display(),
        mesh.positions.len(),
        mesh.faces.len(),
        s.describe()
    );
    if let SpectrumSource::Remeshed { folded_faces, .. } = s.source {
        if folded_faces > 0 {
            eprintln!("warning: {}: the remesh folds {folded_faces} triangles; finer levels are less reliable", path.display());
        }
    }
    Ok(s)
}
