//! Seeded mutation fuzzing of every reader of user files: PLY (ASCII and binary), OBJ, camera
//! npz (plain and compressed), transforms.json (a Blender scene), PNG, run configs (TOML) and
//! checkpoints. Each input is a valid file with a few random mutations (bit flips, bytes
//! set, ranges cut, copied or inserted, truncation, numbers swapped for extreme ones). Every
//! call must return (no panic: each is run under `catch_unwind`), allocate no single block
//! larger than [`ALLOCATION_LIMIT`] (a size field in a small file must not be believed), and,
//! when it fails, name the file in its error. A failing input is saved under
//! CARGO_TARGET_TMPDIR and named in the failure.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use common::Rng;

/// The largest single allocation a reader may make on a fuzzed input (all are under 64 kB).
const ALLOCATION_LIMIT: usize = 64 << 20;

thread_local! {
    /// The largest allocation of this thread since [`largest_allocation`] was last reset.
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}

/// The system allocator, noting each thread's largest allocation.
struct Tracking;

fn note(size: usize) {
    let _ = LARGEST.try_with(|l| l.set(l.get().max(size)));
}

// SAFETY: every call is passed on to `System` unchanged.
unsafe impl GlobalAlloc for Tracking {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Tracking = Tracking;

/// Tokens that stress number and structure parsing.
const TOKENS: &[&str] = &[
    "-1",
    "0",
    "1e308",
    "-1e308",
    "nan",
    "inf",
    "4294967295",
    "18446744073709551616",
    "1000000000000",
    "99999999999999999999999",
    "\"",
    "[",
    "]",
    "{",
    "}",
    ",",
    "\n",
    " ",
    "=",
    "/",
    "list uint int",
    "element vertex 1000000000000\n",
    "\u{ff}",
];

/// `seed` with 1–4 random mutations.
fn mutate(seed: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut bytes = seed.to_vec();
    let below = |rng: &mut Rng, n: usize| (rng.next_u64() % n.max(1) as u64) as usize;
    for _ in 0..1 + below(rng, 4) {
        let at = below(rng, bytes.len() + 1);
        let len = 1 + below(rng, 16);
        match below(rng, 8) {
            0 if at < bytes.len() => bytes[at] ^= 1 << below(rng, 8),
            1 if at < bytes.len() => {
                bytes[at] = [0, 0xff, 0x7f, 0x80, rng.next_u64() as u8][below(rng, 5)]
            }
            2 => {
                bytes.drain(at..(at + len).min(bytes.len()));
            }
            3 => {
                let fresh: Vec<u8> = (0..len).map(|_| rng.next_u64() as u8).collect();
                bytes.splice(at..at, fresh);
            }
            4 => {
                let from = below(rng, bytes.len());
                let chunk = bytes[from..(from + len * 4).min(bytes.len())].to_vec();
                bytes.splice(at..at, chunk);
            }
            5 => bytes.truncate(at),
            6 => {
                let token = TOKENS[below(rng, TOKENS.len())].as_bytes();
                bytes.splice(at..at, token.iter().copied());
            }
            _ => {
                // A run of digits replaced by an extreme number.
                let start = (at..bytes.len()).find(|&i| bytes[i].is_ascii_digit());
                if let Some(start) = start {
                    let end = (start..bytes.len())
                        .find(|&i| !bytes[i].is_ascii_digit())
                        .unwrap_or(bytes.len());
                    let token = TOKENS[below(rng, 10)].as_bytes();
                    bytes.splice(start..end, token.iter().copied());
                }
            }
        }
    }
    bytes
}

/// Fuzzes `read` on `file` (rewritten with each mutated input): `count` inputs from `seeds`
/// in turn. A failing call must name `names` (the file, or the folder that holds it).
/// `restore` runs before each input is written (to put back what an earlier one damaged).
struct Fuzz<'a> {
    name: &'a str,
    file: &'a Path,
    names: &'a Path,
    seeds: Vec<Vec<u8>>,
    count: usize,
}

impl Fuzz<'_> {
    /// Runs the inputs; returns how many were read and how many refused (with the last error).
    fn run(
        &self,
        rng_seed: u64,
        mut restore: impl FnMut(),
        read: impl Fn(&Path) -> idr::Result<()>,
    ) -> Counts {
        let mut rng = Rng::new(rng_seed);
        let mut problems = Vec::new();
        let (mut passed, mut failed) = (0, 0);
        let mut last_error = String::new();
        for i in 0..self.count {
            let input = mutate(&self.seeds[i % self.seeds.len()], &mut rng);
            restore();
            rewrite(self.file, &input);
            LARGEST.with(|l| l.set(0));
            let result = catch_unwind(AssertUnwindSafe(|| read(self.file)));
            let largest = LARGEST.with(Cell::get);
            let problem = match result {
                Err(panic) => Some(format!("panicked: {}", panic_message(&panic))),
                Ok(Err(e)) if !e.to_string().contains(&*self.names.to_string_lossy()) => {
                    Some(format!("error without the file's name: {e}"))
                }
                Ok(result) => {
                    match result {
                        Ok(()) => passed += 1,
                        Err(e) => {
                            failed += 1;
                            last_error = e.to_string();
                        }
                    }
                    (largest > ALLOCATION_LIMIT)
                        .then(|| format!("allocated {largest} bytes at once"))
                }
            };
            if let Some(problem) = problem {
                let saved = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
                    .join(format!("fuzz-{}-{i}", self.name));
                std::fs::write(&saved, &input).unwrap();
                problems.push(format!(
                    "{} input {i} ({}): {problem}",
                    self.name,
                    saved.display()
                ));
            }
        }
        assert!(
            problems.is_empty(),
            "{} problems:\n{}",
            problems.len(),
            problems.join("\n")
        );
        Counts {
            name: self.name.to_string(),
            passed,
            failed,
            last_error,
        }
    }
}

/// What a fuzzing run's inputs came to.
struct Counts {
    name: String,
    passed: usize,
    failed: usize,
    last_error: String,
}

impl Counts {
    /// Asserts that the mutations kept some inputs readable and broke others.
    fn mixed(&self) {
        assert!(
            self.passed > 0 && self.failed > 0,
            "{}: {} read, {} refused (last: {})",
            self.name,
            self.passed,
            self.failed,
            self.last_error
        );
    }
}

/// Replaces the file `path` by a new one holding `bytes`. (Removed first: ext4 flushes a file
/// truncated and written again to disk at once, which made each input cost a disk write.)
fn rewrite(path: &Path, bytes: &[u8]) {
    let _ = std::fs::remove_file(path);
    std::fs::write(path, bytes).unwrap();
}

fn panic_message(panic: &Box<dyn std::any::Any + Send>) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_default()
}

/// Fuzzes `read`, a reader of one file named `file_name` (in a new folder), with `count`
/// inputs from the valid files `seeds` makes (given the file's path, free to use), seeded by
/// `rng_seed`; asserts that some were read and some refused.
fn fuzz_file<T>(
    file_name: &str,
    seeds: impl FnOnce(&Path) -> Vec<Vec<u8>>,
    count: usize,
    rng_seed: u64,
    read: impl Fn(&Path) -> idr::Result<T>,
) {
    let dir = common::tempdir().unwrap();
    let file = dir.path().join(file_name);
    let fuzz = Fuzz {
        name: file_name,
        seeds: seeds(&file),
        file: &file,
        names: &file,
        count,
    };
    fuzz.run(rng_seed, || {}, |p| read(p).map(|_| ())).mixed();
}

/// A small coloured mesh with normals.
fn small_mesh() -> idr::mesh::TriMesh {
    let mut mesh = idr::mesh::shapes::sphere(1.0, 0);
    let n = mesh.positions.len();
    mesh.colors = Some((0..n).map(|i| [i as u8 * 20, 100, 200]).collect());
    mesh.normals = Some(mesh.positions.iter().map(|p| p.normalize()).collect());
    mesh
}

#[test]
fn ply_readers_survive_mutations() {
    use idr::mesh::ply::{read_ply, write_ply, PlyEncoding};
    let seeds = |file: &Path| {
        let mesh = small_mesh();
        [PlyEncoding::Ascii, PlyEncoding::BinaryLittleEndian]
            .map(|encoding| {
                write_ply(file, &mesh, encoding).unwrap();
                std::fs::read(file).unwrap()
            })
            .to_vec()
    };
    fuzz_file("mesh.ply", seeds, 5000, 1, read_ply);
}

#[test]
fn a_ply_header_claiming_a_trillion_vertices_is_refused_without_allocating_them() {
    let dir = common::tempdir().unwrap();
    let file = dir.path().join("huge.ply");
    for format in ["ascii", "binary_little_endian"] {
        let header = format!(
            "ply\nformat {format} 1.0\nelement vertex 1000000000000\nproperty double x\n\
             property double y\nproperty double z\nelement face 1000000000000\n\
             property list uchar int vertex_indices\nend_header\n0 0 0\n"
        );
        std::fs::write(&file, header).unwrap();
        LARGEST.with(|l| l.set(0));
        let err = idr::mesh::ply::read_ply(&file).unwrap_err().to_string();
        assert!(
            err.contains("huge.ply") && err.contains("ends early"),
            "{err}"
        );
        assert!(LARGEST.with(Cell::get) < 1 << 20);
    }
}

#[test]
fn an_npz_array_claiming_a_trillion_rows_is_refused_without_allocating_them() {
    use glam::DMat4;
    use idr::data::npz::{read_camera_matrices, write_camera_matrices};
    let dir = common::tempdir().unwrap();
    let file = dir.path().join("huge.npz");
    write_camera_matrices(&file, &[DMat4::IDENTITY], &[DMat4::IDENTITY]).unwrap();
    let mut bytes = std::fs::read(&file).unwrap();
    // The first array's .npy header: shape (4, 4) becomes (999999999999, 4), the header's
    // padding shortened by as much so that its length field still holds.
    let text = String::from_utf8_lossy(&bytes).into_owned();
    let at = text.find("(4, 4)").unwrap();
    let huge = b"(999999999999, 4)";
    let grow = huge.len() - 6;
    let pad = at + text[at..].find("}").unwrap() + 1;
    assert!(bytes[pad..pad + grow].iter().all(|&b| b == b' '));
    bytes.drain(pad..pad + grow);
    bytes.splice(at..at + 6, huge.iter().copied());
    std::fs::write(&file, bytes).unwrap();
    LARGEST.with(|l| l.set(0));
    let err = read_camera_matrices(&file, 1).unwrap_err().to_string();
    assert!(err.contains("huge.npz"), "{err}");
    assert!(
        LARGEST.with(Cell::get) < 1 << 20,
        "{}",
        LARGEST.with(Cell::get)
    );
}

#[test]
fn obj_reader_survives_mutations() {
    let seed = "# a quad and a triangle\nv 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 1 1 0 0 0 1\n\
                v 0 1 0 1 1 1\nv 0.5 0.5 1 0.5 0.5 0.5\nvt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\n\
                f 1/1/1 2/2/1 3/3/1 4/1/1\nf -1//1 -2//1 -3//1\nf 1 2 5\n";
    // Read both ways: split along texture seams and merged.
    let read = |p: &Path| {
        let split = idr::mesh::obj::read_obj(p, false);
        split.and(idr::mesh::obj::read_obj(p, true))
    };
    fuzz_file("mesh.obj", |_| vec![seed.into()], 4000, 2, read);
}

#[test]
fn camera_npz_reader_survives_mutations() {
    use glam::{DMat4, DVec3};
    use idr::data::npz::{read_camera_matrices, write_camera_matrices};
    let seeds = |file: &Path| {
        let world = [DMat4::from_translation(DVec3::X), DMat4::IDENTITY];
        let scale = [DMat4::from_scale(DVec3::splat(2.0)); 2];
        write_camera_matrices(file, &world, &scale).unwrap();
        let plain = std::fs::read(file).unwrap();
        // savez_compressed's layout (deflated members), f32 and 3x4 as some tools write them.
        let mut npz = ndarray_npy::NpzWriter::new_compressed(std::fs::File::create(file).unwrap());
        for i in 0..2 {
            let m = ndarray::Array2::<f32>::from_shape_fn((3, 4), |(r, c)| (r * 4 + c) as f32);
            npz.add_array(format!("world_mat_{i}"), &m).unwrap();
        }
        npz.finish().unwrap();
        vec![plain, std::fs::read(file).unwrap()]
    };
    fuzz_file("cameras.npz", seeds, 4000, 3, |p| {
        read_camera_matrices(p, 2)
    });
}

/// An 8-bit RGB, an 8-bit grey (mask) and a 16-bit RGBA PNG of 5×4 pixels.
fn png_seeds(dir: &Path) -> Vec<Vec<u8>> {
    use idr::data::image::{write_mask_png, write_rgb_png};
    use idr::data::Grid;
    let path = dir.join("seed.png");
    let rgb = Grid {
        width: 5,
        height: 4,
        data: (0..20)
            .map(|i| [i as f32 / 20.0, 0.5, 1.0 - i as f32 / 20.0])
            .collect(),
    };
    write_rgb_png(&path, &rgb).unwrap();
    let mut seeds = vec![std::fs::read(&path).unwrap()];
    let mask = Grid {
        width: 5,
        height: 4,
        data: (0..20).map(|i| i % 3 == 0).collect(),
    };
    write_mask_png(&path, &mask).unwrap();
    seeds.push(std::fs::read(&path).unwrap());
    let rgba = image::ImageBuffer::from_fn(5, 4, |x, y| {
        image::Rgba([
            x as u16 * 9000,
            y as u16 * 9000,
            40000,
            65535 - x as u16 * 1000,
        ])
    });
    rgba.save(&path).unwrap();
    seeds.push(std::fs::read(&path).unwrap());
    seeds
}

#[test]
fn png_reader_survives_mutations() {
    let seeds = |file: &Path| png_seeds(file.parent().unwrap());
    fuzz_file("image.png", seeds, 4000, 4, idr::data::image::read_png);
}

#[test]
fn transforms_json_reader_survives_mutations() {
    let dir = common::tempdir().unwrap();
    let file = dir.path().join("transforms_train.json");
    let rgba = png_seeds(dir.path()).pop().unwrap();
    std::fs::write(dir.path().join("r_0.png"), &rgba).unwrap();
    std::fs::write(dir.path().join("r_1.png"), &rgba).unwrap();
    let seed = r#"{
    "camera_angle_x": 0.6911112070083618,
    "frames": [
        {"file_path": "./r_0", "rotation": 0.01,
         "transform_matrix": [[-1.0, 0.0, 0.0, 0.0], [0.0, -0.7341, 0.6790, 2.7373],
                              [0.0, 0.6790, 0.7341, 2.9593], [0.0, 0.0, 0.0, 1.0]]},
        {"file_path": "r_1.png", "fl_x": 6.0, "fl_y": 6.0, "cx": 2.5, "cy": 2.0,
         "transform_matrix": [[1.0, 0.0, 0.0, 0.0], [0.0, 0.7341, -0.6790, -2.7373],
                              [0.0, 0.6790, 0.7341, 2.9593], [0.0, 0.0, 0.0, 1.0]]}
    ]
}"#;
    let fuzz = Fuzz {
        name: "transforms",
        file: &file,
        names: dir.path(),
        seeds: vec![seed.as_bytes().to_vec()],
        count: 2000,
    };
    let options = idr::data::LoadOptions::default();
    fuzz.run(
        5,
        || {},
        |p| idr::data::load_scene(p.parent().unwrap(), &options).map(|_| ()),
    )
    .mixed();
}

#[test]
fn run_config_reader_survives_mutations() {
    let configs = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("configs");
    let seeds = |_: &Path| {
        [
            "demo.toml",
            "cpu.toml",
            "idr_dtu_fixed_cameras.toml",
            "fast.toml",
        ]
        .map(|name| std::fs::read(configs.join(name)).unwrap())
        .to_vec()
    };
    fuzz_file("config.toml", seeds, 4000, 6, idr::config::RunConfig::load);
}

#[test]
fn checkpoint_readers_survive_mutations() {
    use common::training::{device, run_training, small_config};
    use idr::run::checkpoint::{latest_checkpoint, load_optimizer};
    let dir = common::tempdir().unwrap();
    let run = dir.path().join("run");
    let mut config = small_config(2);
    config.sdf.hidden = vec![8, 8];
    config.sdf.skip_in = vec![];
    config.appearance.hidden = vec![8];
    config.feature_size = 4;
    config.train.pixels_per_step = 32;
    config.train.weight_average = 0.9;
    config.train.train_cameras = true;
    let scene = idr::synth_sdf::raycast_scene(
        idr::synth_sdf::AnalyticShape::Sphere { radius: 0.5 },
        &idr::synth_sdf::RaycastSettings {
            views: 2,
            width: 8,
            height: 6,
            ..Default::default()
        },
    );
    run_training(&scene, &config, &run, idr::run::folder::RunStart::Fresh).unwrap();
    let checkpoint = latest_checkpoint(&run).unwrap().unwrap();
    let mut names: Vec<String> = std::fs::read_dir(&checkpoint)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    let pristine: Vec<Vec<u8>> = names
        .iter()
        .map(|n| std::fs::read(checkpoint.join(n)).unwrap())
        .collect();
    let d = device();
    let adam = config.train.adam();
    // Loads the checkpoint as `idr eval` (load_run) and a resume (optimisers, cameras) do.
    let read = |_: &Path| -> idr::Result<()> {
        let loaded = idr::run::loaded::load_run(&run, &d)?;
        load_optimizer(&loaded.checkpoint, adam.init())?;
        idr::train::cameras::load_cameras(&loaded.checkpoint, adam.init(), &d)?;
        Ok(())
    };
    let mut total = Counts {
        name: "checkpoint".into(),
        passed: 0,
        failed: 0,
        last_error: String::new(),
    };
    // Each file in turn is fuzzed; half of the inputs come with a manifest that lists the
    // damaged file as written (so the file's own reader meets the damage), half without.
    for (k, name) in names.iter().enumerate() {
        let file = checkpoint.join(name);
        let relisted = Cell::new(false);
        let restore = || {
            for (n, bytes) in names.iter().zip(&pristine) {
                rewrite(&checkpoint.join(n), bytes);
            }
            relisted.set(!relisted.get());
        };
        let fuzz = Fuzz {
            name: &format!("checkpoint-{name}"),
            file: &file,
            names: &run,
            seeds: vec![pristine[k].clone()],
            count: 200,
        };
        let counts = fuzz.run(7 + k as u64, restore, |p| {
            if relisted.get() && name != "manifest.json" {
                relist(&checkpoint, name, &std::fs::read(p).unwrap());
            }
            read(p)
        });
        assert!(counts.failed > 0, "{name}: no damage found");
        total.passed += counts.passed;
        total.failed += counts.failed;
    }
    // (A damaged manifest.json is nearly always refused: its sizes and CRCs are most of it.)
    total.mixed();
}

/// Rewrites `dir`/manifest.json with `name`'s entry matching `bytes`.
fn relist(dir: &Path, name: &str, bytes: &[u8]) {
    let path = dir.join("manifest.json");
    let mut manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    for entry in manifest["files"].as_array_mut().unwrap() {
        if entry["name"] == name {
            entry["bytes"] = bytes.len().into();
            entry["crc32"] = crc32fast::hash(bytes).into();
        }
    }
    rewrite(&path, manifest.to_string().as_bytes());
}
