//! scripts/: both parse (`bash -n`); download_dtu.sh unpacks a tiny local archive laid out as
//! IDR's DTU.zip (DTU/scanNN/{image,mask,cameras.npz}) into DEST/dtu_scanNN, which
//! `idr inspect` reads; it refuses a missing archive by name; benchmark_dtu.sh without scans
//! prints its usage.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use glam::DMat4;
use idr::data::writer::write_idr_scene;

fn script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scripts")
        .join(name)
}

/// Runs `bash ARGS…`: (success, stdout, stderr).
fn bash(args: &[&str]) -> (bool, String, String) {
    let out = Command::new("bash").args(args).output().expect("bash runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn scripts_parse() {
    for name in ["download_dtu.sh", "benchmark_dtu.sh"] {
        let (ok, _, stderr) = bash(&["-n", script(name).to_str().unwrap()]);
        assert!(ok, "{name}: {stderr}");
    }
    let (ok, _, stderr) = bash(&[script("benchmark_dtu.sh").to_str().unwrap()]);
    assert!(
        !ok && stderr.contains("Usage: scripts/benchmark_dtu.sh"),
        "{stderr}"
    );
}

#[test]
fn download_dtu_unpacks_a_local_archive_into_the_idr_layout() {
    let dir = common::tempdir().unwrap();
    let tree = dir.path().join("tree");
    for (scan, views) in [("scan24", 3), ("scan65", 4)] {
        let scene = tree.join("DTU").join(scan);
        std::fs::create_dir_all(&scene).unwrap();
        write_idr_scene(
            &scene,
            &common::ring_views(views, 16, 12),
            &DMat4::IDENTITY,
            true,
        )
        .unwrap();
    }
    let archive = dir.path().join("DTU.tar.gz");
    let status = Command::new("tar")
        .arg("-czf")
        .arg(&archive)
        .arg("-C")
        .arg(&tree)
        .arg("DTU")
        .status()
        .unwrap();
    assert!(status.success());

    let dest = dir.path().join("data");
    let download = script("download_dtu.sh");
    let (ok, stdout, stderr) = bash(&[
        download.to_str().unwrap(),
        dest.to_str().unwrap(),
        archive.to_str().unwrap(),
    ]);
    assert!(ok, "{stdout}\n{stderr}");
    assert!(stdout.contains("2 scans"), "{stdout}");
    let (ok, stdout, stderr) = common::idr(&["inspect", dest.join("dtu_scan65").to_str().unwrap()]);
    assert!(ok, "{stderr}");
    assert!(
        stdout.contains("IDR/DTU") && stdout.contains("views            4"),
        "{stdout}"
    );
    assert!(dest.join("dtu_scan24/mask/002.png").is_file());

    let missing = dir.path().join("nowhere.zip");
    let (ok, _, stderr) = bash(&[
        download.to_str().unwrap(),
        dest.to_str().unwrap(),
        missing.to_str().unwrap(),
    ]);
    assert!(
        !ok && stderr.contains("nowhere.zip: archive not found"),
        "{stderr}"
    );
}
