//! The `idr` binary: help texts, `inspect` on the shared scenes, and a clean failure on bad input.

mod common;

use std::process::Command;

fn idr(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_idr"))
        .args(args)
        .output()
        .expect("idr runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn help_shows_examples() {
    let (ok, out, _) = idr(&["--help"]);
    assert!(ok && out.contains("inspect") && out.contains("Example"));
    let (ok, out, _) = idr(&["inspect", "--help"]);
    assert!(
        ok && out.contains("--downscale") && out.contains("--cameras") && out.contains("Examples")
    );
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
    let dir = tempfile::tempdir().unwrap();
    let (ok, out, err) = idr(&["inspect", dir.path().to_str().unwrap()]);
    assert!(!ok && out.is_empty());
    assert!(
        err.starts_with("error: ") && err.contains("cannot tell the layout"),
        "{err}"
    );
    assert!(!err.contains("panicked"));
}
