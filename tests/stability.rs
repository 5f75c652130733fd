//! Every stability case (`idr::stability`, the rows of `idr bench stability`) as a test at the
//! test suite's size, and the table machinery itself.

use idr::stability::{cases, run_case, table, Budget, Case, Observed};

fn check(name: &str) {
    let case = idr::stability::case(name).unwrap_or_else(|| panic!("no stability case {name}"));
    let row = run_case(&case, Budget::Quick);
    assert!(row.pass, "{row}");
}

/// One test per case name, and the list of names.
macro_rules! stability_tests {
    ($($name:ident),* $(,)?) => {
        $(#[test]
        fn $name() {
            check(stringify!($name));
        })*
        const NAMES: &[&str] = &[$(stringify!($name)),*];
    };
}

stability_tests!(
    // network
    // trace
    // raster
    raster_zero_area_triangle,
    raster_collinear_triangle,
    raster_coincident_vertex_triangle,
    raster_edge_on_triangle,
    raster_sliver_triangles,
    raster_camera_plane_crossing,
    raster_coplanar_overlapping_faces,
    raster_closed_icosphere_coverage,
    raster_closed_asteroid_coverage,
    // geometry
    // data
    // scenes
    // training
);

#[test]
fn every_case_has_a_test() {
    let mut listed: Vec<&str> = NAMES.to_vec();
    let mut defined: Vec<&str> = cases().iter().map(|c| c.name).collect();
    listed.sort_unstable();
    defined.sort_unstable();
    assert_eq!(listed, defined, "tests/stability.rs must list every case");
}

#[test]
fn a_panicking_or_failing_case_is_a_failed_row_with_its_message() {
    let panics = Case {
        name: "panics",
        extreme: "a | b",
        expected: "nothing",
        check: |_| panic!("boom"),
    };
    let errs = Case {
        name: "errs",
        extreme: "e",
        expected: "nothing",
        check: |_| Err(idr::Error::Invalid("bad input".into())),
    };
    let passes = Case {
        name: "passes",
        extreme: "p",
        expected: "ok",
        check: |b| Ok(Observed::new(b == Budget::Quick, "fine")),
    };
    let rows: Vec<_> = [panics, errs, passes]
        .iter()
        .map(|c| run_case(c, Budget::Quick))
        .collect();
    assert!(!rows[0].pass && rows[0].observed.contains("boom"));
    assert!(!rows[1].pass && rows[1].observed.contains("bad input"));
    assert!(rows[2].pass);
    let markdown = table(&rows);
    assert!(markdown.contains("a \\| b"), "{markdown}");
    assert!(markdown.contains("1 of 3 cases pass"), "{markdown}");
}
