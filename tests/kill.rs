//! `idr train` killed with SIGKILL at seeded random moments (mid-step, mid-checkpoint) and
//! resumed with `--resume`, over and over: every resume starts from the newest intact
//! checkpoint (a damaged one — truncated, or a byte flipped — is passed over, said in one line), the final log.csv holds each
//! step once and in order, and the final weights, weight average and per-step losses are those
//! of an uninterrupted run, bit for bit (the step's draws are seeded by the step number, and
//! the checkpoint holds the networks, the average and the Adam state).

mod common;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::training::{all_weights, device};
use idr::run::checkpoint::{latest_checkpoint, load_average, load_model, load_state};
use idr::synth_sdf::{raycast_scene, AnalyticShape, RaycastSettings};

/// Tiny networks, a step logged and a checkpoint every 4 steps, nothing else written.
const CONFIG: &str = "feature_size = 8\n[sdf]\nhidden = [16, 16]\nskip_in = []\nmultires = 2\n\
[appearance]\nhidden = [16]\n[train]\nsteps = 400\npixels_per_step = 64\nlog_every = 1\n\
checkpoint_every = 4\ncheckpoints_kept = 3\nweight_average = 0.9\nrender_every = 0\n\
eval_seconds = 0.0\n";
const STEPS: usize = 400;
const KILLS: usize = 20;

/// Starts `idr train` into `run` (resuming it when `resume`), its output captured.
fn spawn(scene: &Path, config: &Path, run: &Path, resume: bool) -> Child {
    let mut command = Command::new(env!("CARGO_BIN_EXE_idr"));
    command.args(["train", "--data"]).arg(scene);
    command.arg("--config").arg(config).arg("--out").arg(run);
    command.arg("--quiet");
    if resume {
        command.arg("--resume");
    }
    command
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("idr starts")
}

/// The step of log.csv's last complete row (0 without one).
fn last_logged_step(run: &Path) -> usize {
    let text = std::fs::read_to_string(run.join("log.csv")).unwrap_or_default();
    let complete = &text[..text.rfind('\n').map_or(0, |end| end + 1)];
    complete
        .lines()
        .skip(1)
        .last()
        .and_then(|l| l.split(',').next()?.parse().ok())
        .unwrap_or(0)
}

/// log.csv's rows without the seconds column: (step, the rest).
fn logged_rows(run: &Path) -> Vec<(usize, String)> {
    std::fs::read_to_string(run.join("log.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let fields: Vec<&str> = l.split(',').collect();
            (fields[0].parse().unwrap(), fields[2..].join(","))
        })
        .collect()
}

/// The step the next `--resume` starts from (the newest intact checkpoint's; 0 without one).
fn resume_step(run: &Path) -> usize {
    latest_checkpoint(run)
        .unwrap()
        .map_or(0, |dir| load_state(&dir).unwrap().step)
}

/// Output of a finished (or killed) child.
fn output(child: Child) -> (bool, String, String) {
    let out = child.wait_with_output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A (resumed) process's output says it started from step `from` (when > 0), and, exactly
/// when it had to, in one line that it passed over the damaged model.bpk.
fn check_start(from: usize, passed_over: bool, out: &str, err: &str) {
    if from > 0 {
        assert!(
            out.contains(&format!("resuming at step {from} from")),
            "from {from}: {out}{err}"
        );
    }
    let said: Vec<&str> = err.lines().filter(|l| l.contains("passing over")).collect();
    assert_eq!(said.len(), usize::from(passed_over), "{err}");
    assert!(said.iter().all(|l| l.contains("model.bpk")), "{err}");
}

#[test]
fn a_run_killed_twenty_times_ends_as_an_uninterrupted_one() {
    let dir = common::tempdir().unwrap();
    let scene_dir = dir.path().join("scene");
    let scene = raycast_scene(
        AnalyticShape::Torus {
            major: 0.5,
            minor: 0.2,
        },
        &RaycastSettings {
            views: 3,
            width: 24,
            height: 18,
            ..RaycastSettings::default()
        },
    );
    idr::data::writer::write_idr_scene(&scene_dir, &scene.views, &scene.scale_mat, false).unwrap();
    let config = dir.path().join("tiny.toml");
    std::fs::write(&config, CONFIG).unwrap();

    let whole = dir.path().join("whole");
    let (ok, _, err) = output(spawn(&scene_dir, &config, &whole, false));
    assert!(ok, "{err}");

    let run = dir.path().join("killed");
    let mut rng = common::Rng::new(20);
    // The step the running process started from, and whether it passed over a damaged one.
    let (mut from, mut passed_over) = (0, false);
    // The last step in log.csv when it started.
    let mut logged = 0;
    let mut child = spawn(&scene_dir, &config, &run, false);
    for kill in 0..KILLS {
        // Kill once the run has logged 1–8 steps past where it started and past the rows the
        // killed one left, 0–10 ms later (mid-step or mid-checkpoint).
        let target = from.max(logged) + 1 + (rng.next_u64() % 8) as usize;
        let began = Instant::now();
        while last_logged_step(&run) < target {
            assert!(
                began.elapsed() < Duration::from_secs(30),
                "kill {kill}: no step {target} in log.csv"
            );
            std::thread::sleep(Duration::from_millis(1));
        }
        std::thread::sleep(Duration::from_micros(rng.next_u64() % 10_000));
        child.kill().unwrap();
        let (_, out, err) = output(child);
        check_start(from, passed_over, &out, &err);
        passed_over = kill == KILLS / 3 || kill == 2 * KILLS / 3;
        if passed_over {
            // The newest checkpoint damaged (model.bpk cut short, or one byte of it flipped):
            // the next resume passes it over.
            let newest = latest_checkpoint(&run).unwrap().unwrap();
            let model = newest.join("model.bpk");
            let mut bytes = std::fs::read(&model).unwrap();
            let k = bytes.len() / 2;
            if kill == KILLS / 3 {
                bytes.truncate(k);
            } else {
                bytes[k] ^= 1;
            }
            std::fs::write(&model, bytes).unwrap();
            from = resume_step(&run);
            assert!(from < load_state(&newest).unwrap().step);
        } else {
            from = resume_step(&run);
        }
        logged = last_logged_step(&run);
        child = spawn(&scene_dir, &config, &run, true);
    }
    let (ok, out, err) = output(child);
    assert!(ok, "{err}");
    check_start(from, passed_over, &out, &err);
    assert!(out.contains(&format!("Finished at step {STEPS}")), "{out}");

    let rows = logged_rows(&run);
    let steps: Vec<usize> = rows.iter().map(|r| r.0).collect();
    assert_eq!(steps, (1..=STEPS).collect::<Vec<_>>(), "log.csv steps");
    assert!(rows == logged_rows(&whole), "per-step losses differ");
    let config = idr::run::folder::read_run_config(&run).unwrap();
    let d = device();
    let weights = |run: &Path| {
        let last = latest_checkpoint(run).unwrap().unwrap();
        assert!(last.ends_with(format!("step_{STEPS:07}")), "{last:?}");
        let average = load_average(&last, &config, &d).unwrap().expect("average");
        (
            all_weights(&load_model(&last, &config, &d).unwrap()),
            all_weights(&average),
        )
    };
    assert!(weights(&run) == weights(&whole), "final weights differ");
}
