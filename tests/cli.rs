//! The `idr` binary: help texts (every command listed), `inspect` on the shared scenes, a clean failure on bad input,
//! camera refinement from the command line (train with --init-cameras, eval --cameras-ref), and
//! `train --init` (the DTU hull, refused meshes).

mod common;

use common::idr;
use idr::run::folder::RunInfo;
use std::path::{Path, PathBuf};

#[test]
fn help_shows_examples() {
    let (ok, out, _) = idr(&["--help"]);
    assert!(ok && out.contains("inspect") && out.contains("Example"));
    let (ok, out, _) = idr(&["inspect", "--help"]);
    assert!(
        ok && out.contains("--downscale") && out.contains("--cameras") && out.contains("Examples")
    );
}

/// Every command of `src/cli/`, as `idr --help` must list it.
const COMMANDS: &[&str] = &[
    "inspect", "spectrum", "synth", "eval", "fit", "train", "extract", "demo", "render", "swap",
    "import", "watch", "bench",
];

#[test]
fn help_lists_every_command() {
    let (ok, out, _) = idr(&["--help"]);
    assert!(ok, "{out}");
    let listed: Vec<&str> = out
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|&name| name != "help")
        .collect();
    assert_eq!(listed, COMMANDS, "{out}");
    for command in COMMANDS {
        let (ok, out, err) = idr(&[command, "--help"]);
        assert!(ok && out.contains("Usage: idr"), "{command}: {err}");
    }
    let (ok, out, _) = idr(&["bench", "--help"]);
    assert!(ok);
    for bench in ["load", "chamfer", "render", "raster", "step", "wavelet"] {
        assert!(out.contains(bench), "bench {bench}: {out}");
    }
}

#[test]
fn bench_raster_runs_and_refuses_bad_sizes() {
    let (ok, out, err) = idr(&[
        "bench", "raster", "--width", "8", "--height", "6", "--level", "1",
    ]);
    assert!(ok, "{err}");
    assert_eq!(out.matches("render_with_derivatives").count(), 3, "{out}");
    for bad in [["--width", "0"], ["--level", "9"]] {
        let (ok, _, err) = idr(&["bench", "raster", bad[0], bad[1]]);
        assert!(
            !ok && err.contains("--width") && err.contains("--level"),
            "{err}"
        );
    }
}

#[test]
fn inspect_reports_dtu_and_lego() {
    let dtu = common::dtu();
    let (ok, out, err) = idr(&[
        "inspect",
        dtu.to_str().unwrap(),
        "--cameras",
        "cameras_linear_init.npz",
        "--downscale",
        "2",
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("IDR/DTU"), "{out}");
    assert!(out.contains("views            49"), "{out}");
    assert!(out.contains("resolution       400x300"), "{out}");
    assert!(out.contains("mask coverage    min"), "{out}");
    assert!(out.contains("cameras_linear_init.npz"), "{out}");
    assert!(out.contains("mask touches the image border"), "{out}");

    let (ok, out, err) = idr(&[
        "inspect",
        common::lego().to_str().unwrap(),
        "--downscale",
        "4",
    ]);
    assert!(ok, "{err}");
    assert!(
        out.contains("NeRF-synthetic")
            && out.contains("views            100")
            && out.contains("200x200"),
        "{out}"
    );
}

#[test]
fn inspect_warns_about_cameras_inside_the_sphere() {
    let (ok, out, err) = idr(&[
        "inspect",
        common::dtu().to_str().unwrap(),
        "--cameras",
        "cameras_large.npz",
        "--downscale",
        "4",
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("camera inside the unit sphere"), "{out}");
}

#[test]
fn inspect_fails_cleanly_on_bad_input() {
    let dir = common::tempdir().unwrap();
    let (ok, out, err) = idr(&["inspect", dir.path().to_str().unwrap()]);
    assert!(!ok && out.is_empty());
    assert!(
        err.starts_with("error: ") && err.contains("cannot tell the layout"),
        "{err}"
    );
    assert!(!err.contains("panicked"));
}

#[test]
fn a_zero_or_nan_chamfer_density_is_refused() {
    // A density of 0 would sample the ground-truth mesh without end.
    let data = common::dtu();
    let mesh = common::shared_data().join("meshes/stanford_bunny/bunny.ply");
    let run = common::tempdir().unwrap();
    for density in ["0", "NaN", "-1"] {
        let (ok, _, err) = idr(&[
            "train",
            "--data",
            data.to_str().unwrap(),
            "--gt",
            mesh.to_str().unwrap(),
            &format!("--gt-density={density}"),
            "--steps",
            "1",
            "--out",
            run.path().join("run").to_str().unwrap(),
        ]);
        assert!(
            !ok && err.contains("--gt-density must be a finite number > 0"),
            "{err}"
        );
        let (ok, _, err) = idr(&[
            "eval",
            mesh.to_str().unwrap(),
            "--gt",
            mesh.to_str().unwrap(),
            &format!("--density={density}"),
        ]);
        assert!(
            !ok && err.contains("--density must be a finite number > 0"),
            "{err}"
        );
    }
}

/// A config with tiny networks, for runs of a few steps.
const TINY_CONFIG: &str = "feature_size = 8\n[sdf]\nhidden = [32, 32]\nskip_in = []\nmultires = 2\n\
[appearance]\nhidden = [32]\n[train]\npixels_per_step = 256\nrender_every = 0\neval_seconds = 0.0\n";

/// `idr train` on the shared DTU scan at downscale 8 with `config` for `steps` steps into
/// `run`, quiet, then `extra`.
fn dtu_train_args(config: &Path, steps: usize, run: &Path, extra: &[&str]) -> Vec<String> {
    let dtu = common::dtu();
    let mut args: Vec<String> = ["train", "--data", dtu.to_str().unwrap(), "--downscale", "8"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    args.extend(["--config".into(), config.display().to_string()]);
    args.extend(["--steps".into(), steps.to_string(), "--quiet".into()]);
    args.extend(["--out".into(), run.display().to_string()]);
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

#[test]
fn a_mask_free_dtu_run_takes_neus_cameras_and_its_resume_keeps_them() {
    let dir = common::tempdir().unwrap();
    // The shared scan without its mask folder.
    let scene = dir.path().join("dtu_nomask");
    std::fs::create_dir(&scene).unwrap();
    for entry in ["image", "cameras.npz", "cameras_sphere.npz"] {
        std::os::unix::fs::symlink(common::dtu().join(entry), scene.join(entry)).unwrap();
    }
    let config = dir.path().join("tiny.toml");
    let volume = "[volume]\nrays = 32\nn_samples = 8\nn_importance = 8\nup_sample_steps = 1\n\
        [volume.background_field]\nhidden = [16]\nsamples = 4\n";
    std::fs::write(&config, format!("{TINY_CONFIG}{volume}")).unwrap();
    let run = dir.path().join("run");
    let train = |steps: &str, extra: &[&str]| {
        let mut args = vec![
            "train",
            "--data",
            scene.to_str().unwrap(),
            "--downscale",
            "8",
        ];
        args.extend([
            "--config",
            config.to_str().unwrap(),
            "--steps",
            steps,
            "--quiet",
        ]);
        args.extend(["--out", run.to_str().unwrap()]);
        args.extend(extra);
        idr(&args)
    };
    let (ok, out, err) = train("1", &[]);
    assert!(ok, "{err}");
    assert!(
        out.contains("adapt: camera file: cameras_sphere.npz (no masks"),
        "{out}"
    );
    assert!(out.contains("cameras_sphere.npz): sdf"), "{out}");
    // The table and backdrop need the background field, and with it the sparseness term.
    assert!(
        out.contains("adapt: sparseness: 0.3 (the background is not one colour"),
        "{out}"
    );
    assert!(out.contains("losses: rgb + eikonal + sparseness"), "{out}");
    let info = RunInfo::read(&run).unwrap();
    assert_eq!(info.cameras, Some(PathBuf::from("cameras_sphere.npz")));
    assert!(info.decisions.iter().any(|d| d.setting == "camera file"));
    // Resumed without --cameras: the run's own file, not the layout's default.
    let (ok, out, err) = train("2", &["--resume"]);
    assert!(ok, "{err}");
    assert!(out.contains("cameras_sphere.npz): sdf"), "{out}");
    // Resumed with another camera file: refused, naming both.
    let (ok, _, err) = train("3", &["--resume", "--cameras", "cameras.npz"]);
    assert!(
        !ok && err.contains("trained with camera file cameras_sphere.npz, not cameras.npz"),
        "{err}"
    );
    // A bench of its checkpoint takes the run's own config (its networks) and camera file;
    // on another camera file it is refused like the resume (the same rule, one function).
    let bench = |extra: &[&str]| {
        let mut args = vec!["bench", "step", scene.to_str().unwrap(), "--downscale", "8"];
        args.extend(["--steps", "1", "--run", run.to_str().unwrap()]);
        args.extend(extra);
        idr(&args)
    };
    let (ok, out, err) = bench(&[]);
    assert!(ok && out.contains("step (Volume renderer)"), "{out}{err}");
    let (ok, _, err) = bench(&["--cameras", "cameras.npz"]);
    assert!(
        !ok && err.contains("trained with camera file cameras_sphere.npz, not cameras.npz"),
        "{err}"
    );
    // Asked for, IDR's file is used.
    let (ok, out, err) = train("1", &["--overwrite", "--cameras", "cameras.npz"]);
    assert!(ok, "{err}");
    assert!(!out.contains("adapt: camera file"), "{out}");
    assert!(out.contains("cameras.npz): sdf"), "{out}");
}

#[test]
fn train_refines_cameras_from_an_init_file_and_eval_reports_pose_errors() {
    let dir = common::tempdir().unwrap();
    let config = dir.path().join("tiny.toml");
    std::fs::write(&config, TINY_CONFIG).unwrap();
    let run = dir.path().join("run");
    let with = |extra: &[&str]| dtu_train_args(&config, 3, &run, extra);
    let args = with(&["--init-cameras", "cameras_linear_init.npz"]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let (ok, out, err) = idr(&args);
    assert!(ok, "{err}");
    assert!(out.contains("camera refinement on"), "{out}");
    // cameras_linear_init.npz against cameras.npz (measured: mean 1.79°, median 1.52°).
    let start = out
        .lines()
        .find(|l| l.starts_with("camera poses at the start: rotation error mean 1.7"));
    assert!(start.is_some(), "{out}");
    assert!(out.contains("camera poses at the end"), "{out}");
    let checkpoint = run.join("checkpoints/step_0000003");
    for file in ["poses.json", "cameras.bpk", "camera_optimizer.bpk"] {
        assert!(checkpoint.join(file).is_file(), "{file}");
    }
    let info = std::fs::read_to_string(run.join("run.json")).unwrap();
    assert!(info.contains("camera_reference"), "{info}");
    // The run's own reference, and another camera file: 3 steps at lr 1e-4 barely move the
    // poses, so they are still within 0.05° of the linear initialisation.
    let (ok, out, err) = idr(&["eval", run.to_str().unwrap(), "--views", "0"]);
    assert!(ok, "{err}");
    assert!(
        out.contains("cameras (refined) against") && out.contains("cameras.npz"),
        "{out}"
    );
    let json = run.join("linear.json");
    let (ok, out, err) = idr(&[
        "eval",
        run.to_str().unwrap(),
        "--views",
        "0",
        "--cameras-ref",
        "cameras_linear_init.npz",
        "--out",
        json.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("view 000000: rotation error"), "{out}");
    let value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let mean = value["pose_errors"]["rotation_mean_deg"].as_f64().unwrap();
    assert!(mean < 0.05, "{mean}");
    // A malformed --camera-noise is refused before anything is written.
    let other = dir.path().join("other");
    let args = with(&["--camera-noise", "3deg", "--out", other.to_str().unwrap()]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let (ok, _, err) = idr(&args);
    assert!(!ok && err.contains("ROT_DEG,TRANS"), "{err}");
    assert!(!other.exists());
}

#[test]
fn train_init_from_the_dtu_hull_and_refusals_that_leave_no_run() {
    let dir = common::tempdir().unwrap();
    let config = dir.path().join("tiny.toml");
    std::fs::write(
        &config,
        format!(
            "{TINY_CONFIG}[init]\nhull_resolution = 48\nprefit_steps = 5\n\
             fit_levels = [1, 1]\nfit_iterations = 1\nfit_width = 32\n"
        ),
    )
    .unwrap();
    let dtu = common::dtu();
    let bunny = common::shared_data().join("meshes/stanford_bunny/bunny.ply");
    let train = |init: &str, run: &std::path::Path| {
        idr(&[
            "train",
            "--data",
            dtu.to_str().unwrap(),
            "--downscale",
            "8",
            "--config",
            config.to_str().unwrap(),
            "--steps",
            "2",
            "--quiet",
            "--init",
            init,
            "--out",
            run.to_str().unwrap(),
        ])
    };
    // The shared bunny has holes: refused by name, before the run folder is made.
    let run = dir.path().join("bunny");
    let (ok, _, err) = train(bunny.to_str().unwrap(), &run);
    assert!(
        !ok && err.contains("bunny.ply") && err.contains("not closed"),
        "{err}"
    );
    assert!(!run.exists());
    // --init fit: the MAP fit (here one iteration at level 1, views of at most 32 px) from
    // the hull, then the pre-fit.
    let run = dir.path().join("fit");
    let (ok, out, err) = train("fit", &run);
    assert!(ok, "{err}");
    assert!(
        out.lines()
            .any(|l| l.starts_with("init: MAP fit (levels 1..1 from the")),
        "{out}"
    );
    let info = std::fs::read_to_string(run.join("run.json")).unwrap();
    assert!(
        info.contains("\"surface\": \"MAP fit (levels 1..1"),
        "{info}"
    );
    // DTU's masks touch the image border; the hull keeps what the other views do not carve.
    let run = dir.path().join("hull");
    let (ok, out, err) = train("hull", &run);
    assert!(ok, "{err}");
    let line = out.lines().find(|l| l.starts_with("init: visual hull, "));
    assert!(
        line.is_some_and(|l| l.contains("(48³)") && l.contains("5 steps")),
        "{out}"
    );
    let info = std::fs::read_to_string(run.join("run.json")).unwrap();
    assert!(info.contains("\"surface\": \"visual hull\""), "{info}");
}

#[test]
fn a_resume_with_the_other_table_adam_says_so() {
    // A hash-grid run with burn's Adam, its RUN/config.toml edited to the sparse one: the
    // resume says in one line that the table's optimiser state starts again (the function is
    // tested in tests/train.rs; this is the line a user sees).
    let dir = common::tempdir().unwrap();
    let config = dir.path().join("grid.toml");
    let grid = TINY_CONFIG.replace(
        "[sdf]\nhidden = [32, 32]\nskip_in = []\nmultires = 2\n",
        "[sdf]\nencoding = \"hashgrid\"\nhidden = [16]\nskip_in = []\n\
         [sdf.hashgrid]\nlevels = 4\nlog2_table_size = 10\nmax_resolution = 32\n",
    );
    assert!(grid.contains("hashgrid"));
    std::fs::write(&config, grid).unwrap();
    let run = dir.path().join("run");
    let train = |steps: usize, extra: &[&str]| {
        let args = dtu_train_args(&config, steps, &run, extra);
        idr(&args.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let (ok, out, err) = train(1, &[]);
    assert!(ok, "{err}");
    assert!(!out.contains("sdf.hashgrid.sparse_adam"), "{out}");
    let edited = std::fs::read_to_string(run.join("config.toml"))
        .unwrap()
        .replace("sparse_adam = false", "sparse_adam = true");
    assert!(edited.contains("sparse_adam = true"), "{edited}");
    std::fs::write(run.join("config.toml"), edited).unwrap();
    let (ok, out, err) = train(2, &["--resume"]);
    assert!(ok, "{err}");
    let note = out
        .lines()
        .find(|l| l.contains("sdf.hashgrid.sparse_adam is true"));
    assert!(note.is_some(), "{out}");
    // Resumed again with the same Adam: nothing to say.
    let (ok, out, err) = train(3, &["--resume"]);
    assert!(ok, "{err}");
    assert!(!out.contains("sdf.hashgrid.sparse_adam"), "{out}");
}

#[test]
fn training_chamfer_is_culled_like_eval_data() {
    // A scene of the exact renderer, a few steps, one evaluation at the last step: the Chamfer
    // in RUN/eval.csv is the figure `idr eval RUN --gt GT --data DATA` gives on the same
    // checkpoint at the same grid (both culled by the scene's masks). The initial sphere
    // (radius 0.6) stands out of the flat box (half height 0.34, normalised) by about 19 pixels
    // in the side views, more than the 12-pixel dilation, so the culling matters.
    let dir = common::tempdir().unwrap();
    let scene = dir.path().join("scene");
    let (ok, _, err) = idr(&[
        "synth",
        "--shape",
        "box",
        "--views",
        "8",
        "--res",
        "192x144",
        "--out",
        scene.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let config = dir.path().join("tiny.toml");
    std::fs::write(
        &config,
        TINY_CONFIG.replace(
            "eval_seconds = 0.0",
            "eval_seconds = 1000.0\neval_resolution = 32\nmesh_every = 1\nmesh_resolution = 16",
        ),
    )
    .unwrap();
    let gt = scene.join("gt_mesh.ply");
    // `idr train` of 2 steps with `--gt` into `run`, with `extra` flags: its stdout.
    let train = |run: &std::path::Path, extra: &[&str]| -> String {
        let mut args = vec![
            "train",
            "--data",
            scene.to_str().unwrap(),
            "--gt",
            gt.to_str().unwrap(),
            "--gt-density",
            "0.01",
            "--config",
            config.to_str().unwrap(),
            "--steps",
            "2",
            "--quiet",
            "--out",
            run.to_str().unwrap(),
        ];
        args.extend(extra);
        let (ok, out, err) = idr(&args);
        assert!(ok, "{err}");
        out
    };
    let run = dir.path().join("run");
    let out = train(&run, &[]);
    // The density is given (the default, 0.1% of r, would sample millions of points); the
    // cut-off is derived.
    assert!(
        out.contains("Chamfer: density 1.0000e-2 (--gt-density)") && out.contains("(10% of r)"),
        "{out}"
    );
    let rows = idr::eval::eval_csv::read_eval_csv(&run.join("eval.csv")).unwrap();
    let last = rows.last().unwrap();
    assert_eq!(last.step, 2);
    let periodic = last.chamfer.expect("a Chamfer distance");
    // `idr eval RUN --gt GT` of `run` at the periodic grid, with `extra` flags: its stdout and
    // JSON.
    let eval_of =
        |run: &std::path::Path, extra: &[&str], name: &str| -> (String, serde_json::Value) {
            let json = dir.path().join(name);
            let mut args = vec![
                "eval",
                run.to_str().unwrap(),
                "--gt",
                gt.to_str().unwrap(),
                "--density",
                "0.01",
                "--resolution",
                "32",
                "--views",
                "0",
                "--out",
                json.to_str().unwrap(),
            ];
            args.extend(extra);
            let (ok, out, err) = idr(&args);
            assert!(ok, "{err}");
            let value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
            (out, value)
        };
    let eval = |extra: &[&str], name: &str| eval_of(&run, extra, name);
    let (out, value) = eval(&["--data", scene.to_str().unwrap()], "eval.json");
    assert!(out.contains("after thinning and culling"), "{out}");
    let chamfer = &value["chamfer"];
    let figure = chamfer["overall"].as_f64().unwrap();
    assert!(
        (periodic - figure).abs() <= 1e-5 + 1e-4 * figure,
        "eval.csv {periodic} against idr eval --data {figure}"
    );
    // The culling matters here: without --data, more points.
    let (_, uncut) = eval(&[], "uncut.json");
    let points = |v: &serde_json::Value| v["predicted_points"].as_u64().unwrap();
    assert!(
        points(chamfer) < points(&uncut["chamfer"]),
        "culled {} of {} points",
        points(chamfer),
        points(&uncut["chamfer"])
    );
    // --observed: only what the views saw of the GT (DTU's observation masks), the same figure
    // in eval.csv with `idr train --gt-observed`; it needs --data (the cameras).
    let (out, observed) = eval(
        &["--data", scene.to_str().unwrap(), "--observed"],
        "obs.json",
    );
    assert!(out.contains("Chamfer: observed parts only"), "{out}");
    assert_eq!(observed["observed_only"], true);
    let seen = observed["chamfer"]["reference_points"].as_u64().unwrap();
    assert!(seen > 0 && seen <= observed["reference_points_sampled"].as_u64().unwrap());
    let (ok, _, err) = idr(&[
        "eval",
        run.to_str().unwrap(),
        "--gt",
        gt.to_str().unwrap(),
        "--observed",
    ]);
    assert!(!ok && err.contains("--data"), "{err}");
    let observed_run = dir.path().join("observed_run");
    let out = train(&observed_run, &["--gt-observed"]);
    assert!(out.contains("Chamfer: observed parts only"), "{out}");
    let rows = idr::eval::eval_csv::read_eval_csv(&observed_run.join("eval.csv")).unwrap();
    let periodic = rows.last().unwrap().chamfer.expect("a Chamfer distance");
    let (_, value) = eval_of(
        &observed_run,
        &["--data", scene.to_str().unwrap(), "--observed"],
        "observed_run.json",
    );
    let figure = value["chamfer"]["overall"].as_f64().unwrap();
    assert!(
        (periodic - figure).abs() <= 1e-5 + 1e-4 * figure,
        "eval.csv {periodic} against idr eval --data --observed {figure}"
    );
    // run.json records the GT (absolute path, checksum, the settings used); a resume without
    // --gt measures against it, one with other settings is refused before anything is written.
    let record = idr::run::folder::RunInfo::read(&observed_run)
        .unwrap()
        .ground_truth
        .expect("run.json records the ground truth");
    assert!(record.path.is_absolute() && record.observed, "{record:?}");
    assert_eq!(
        (record.density, record.bytes),
        (0.01, gt.metadata().unwrap().len())
    );
    let resume = |steps: &str, extra: &[&str]| {
        let mut args = vec![
            "train",
            "--data",
            scene.to_str().unwrap(),
            "--config",
            config.to_str().unwrap(),
            "--steps",
            steps,
            "--quiet",
            "--resume",
            "--out",
            observed_run.to_str().unwrap(),
        ];
        args.extend(extra);
        idr(&args)
    };
    // Every file of the run folder with its content.
    let snapshot = || {
        let mut files: Vec<(std::path::PathBuf, Vec<u8>)> = files_under(&observed_run)
            .into_iter()
            .map(|p| {
                let bytes = std::fs::read(&p).unwrap();
                (p, bytes)
            })
            .collect();
        files.sort();
        files
    };
    let before = snapshot();
    for (flags, change) in [
        (
            vec!["--gt-density", "0.02", "--gt-observed"],
            "density 0.02 instead of 0.01",
        ),
        (
            vec!["--gt-density", "0.01"],
            "observed parts only: false instead of true",
        ),
    ] {
        let mut args = vec!["--gt", gt.to_str().unwrap()];
        args.extend(flags);
        let (ok, _, err) = resume("3", &args);
        assert!(
            !ok && err.contains("run.json") && err.contains(change),
            "{err}"
        );
    }
    let other = dir.path().join("other_gt.ply");
    std::fs::write(&other, std::fs::read(scene.join("gt_points.ply")).unwrap()).unwrap();
    // A resume with `--gt FILE` and the run's own settings.
    let resume_with_gt = |steps: &str, file: &std::path::Path| {
        let file = file.to_str().unwrap();
        resume(
            steps,
            &["--gt", file, "--gt-density", "0.01", "--gt-observed"],
        )
    };
    let (ok, _, err) = resume_with_gt("3", &other);
    assert!(!ok && err.contains("another file"), "{err}");
    // A run.json that does not parse is named, never taken for a run without a record.
    let info_path = observed_run.join("run.json");
    let info = std::fs::read(&info_path).unwrap();
    std::fs::write(&info_path, &info[..info.len() / 2]).unwrap();
    let (ok, _, err) = resume("3", &[]);
    assert!(!ok && err.contains("run.json"), "{err}");
    std::fs::write(&info_path, &info).unwrap();
    assert!(
        snapshot() == before,
        "a refused resume changed the run folder"
    );
    let last_row = || {
        let rows = idr::eval::eval_csv::read_eval_csv(&observed_run.join("eval.csv")).unwrap();
        rows.last().map(|r| (r.step, r.chamfer.is_some())).unwrap()
    };
    // The same file moved is the same ground truth, and run.json follows it.
    let moved = dir.path().join("moved_gt.ply");
    std::fs::rename(&gt, &moved).unwrap();
    let (ok, _, err) = resume_with_gt("3", &moved);
    assert!(ok, "{err}");
    assert_eq!(last_row(), (3, true));
    let (ok, out, err) = resume("4", &[]);
    assert!(ok, "{err}");
    assert!(
        out.contains("as the run started (run.json): density 0.01")
            && out.contains("(run.json's density)")
            && out.contains("moved_gt.ply")
            && out.contains("observed parts only"),
        "{out}"
    );
    assert_eq!(last_row(), (4, true));
    // A recorded file that is gone: a warning, and a session without the Chamfer.
    std::fs::rename(&moved, &gt).unwrap();
    let (ok, _, err) = resume("5", &[]);
    assert!(
        ok && err.contains("is missing: no Chamfer this session"),
        "{err}"
    );
    assert_eq!(last_row(), (5, false));
    // --gt-density needs --gt.
    let (ok, _, err) = resume("5", &["--gt-density", "0.01"]);
    assert!(!ok && err.contains("--gt"), "{err}");
    // The multiscale comparison is reported, in eval.json and in eval.csv.
    assert_eq!(value["multiscale"]["available"], true, "{value}");
    assert!(last.resolved_scale.is_some());
    // --exact: the extracted, network-coloured mesh through the exact renderer sees the same
    // silhouette as the network's own render of the view.
    let (out, exact) = eval(&["--exact"], "exact.json");
    assert!(out.contains("exact render of the mesh"), "{out}");
    let exact_iou = exact["exact"]["mask_iou"].as_f64().expect("an IoU");
    let network_iou = exact["mask_iou"].as_f64().expect("an IoU");
    assert!(
        exact_iou > 0.0 && (exact_iou - network_iou).abs() < 0.1,
        "exact render IoU {exact_iou} against the network's {network_iou}"
    );
    assert!(
        exact["exact"]["psnr"].as_f64().is_some_and(f64::is_finite),
        "{exact}"
    );
    // Live snapshots (train.mesh_every = 1): one coarse mesh per step, in world coordinates.
    for step in [1, 2] {
        let mesh =
            idr::mesh::read_mesh(&run.join(format!("meshes/step_{step:07}.ply")), false).unwrap();
        assert!(!mesh.faces.is_empty(), "step {step}");
    }
    // `idr watch --once`: the rows so far and eval.png redrawn; the run is complete.
    std::fs::remove_file(run.join("eval.png")).unwrap();
    let (ok, out, err) = idr(&["watch", run.to_str().unwrap(), "--once"]);
    assert!(ok, "{err}");
    assert!(
        out.contains("Chamfer") && out.contains("at step 2") && out.contains("its last step (2)"),
        "{out}"
    );
    assert!(run.join("eval.png").is_file());
    let (ok, _, err) = idr(&["watch", scene.to_str().unwrap(), "--once"]);
    assert!(
        !ok && err.contains("scene") && err.contains("not a run folder"),
        "{err}"
    );
}

#[test]
fn train_takes_its_settings_from_the_data_and_says_why() {
    let dir = common::tempdir().unwrap();
    let config = dir.path().join("tiny.toml");
    std::fs::write(&config, TINY_CONFIG).unwrap();
    let train = |run: &Path, extra: &[&str]| {
        let args = dtu_train_args(&config, 1, run, extra);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (ok, out, err) = idr(&args);
        assert!(ok, "{err}");
        out
    };
    // DTU's own cameras agree with its masks; its colours depend on the view (specular).
    let run = dir.path().join("run");
    let out = train(&run, &[]);
    for line in [
        "adapt: renderer: surface (masks in",
        "adapt: mask loss: on",
        "adapt: cameras: fixed (the other views' masks",
        "adapt: appearance: idr (the views' colours of the hull's points differ",
        "adapt: background: varied",
    ] {
        assert!(out.contains(line), "{line}\n{out}");
    }
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("run.json")).unwrap()).unwrap();
    assert_eq!(info["decisions"].as_array().unwrap().len(), 7, "{info}");
    let n = info["extraction_resolution"].as_u64().unwrap();
    let mesh = dir.path().join("mesh.ply");
    let (ok, out, err) = idr(&[
        "extract",
        run.to_str().unwrap(),
        "--out",
        mesh.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains(&format!("{n}^3 grid")), "{out}");
    // IDR's noisy linear-init cameras (1.8° off on average) disagree with the masks:
    // --auto-cameras refines them; --no-adapt takes nothing from the data.
    let run = dir.path().join("noisy");
    let out = train(
        &run,
        &["--cameras", "cameras_linear_init.npz", "--auto-cameras"],
    );
    assert!(
        out.contains("adapt: cameras: refined (inconsistent"),
        "{out}"
    );
    assert!(out.contains("camera refinement: initial poses"), "{out}");
    let run = dir.path().join("plain");
    let out = train(
        &run,
        &["--cameras", "cameras_linear_init.npz", "--no-adapt"],
    );
    assert!(
        out.contains("adapt: cameras: fixed (adapt.cameras = false)"),
        "{out}"
    );
    assert!(!out.contains("camera refinement"), "{out}");
}

/// The files under `dir`, recursively.
fn files_under(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            files.extend(files_under(&path));
        } else {
            files.push(path);
        }
    }
    files
}
