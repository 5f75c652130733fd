//! Every stability case (`idr::stability`, the rows of `idr bench stability`) as a test at the
//! test suite's size, and the table machinery itself.

use idr::stability::{cases, run_case, table, Budget, Case, Observed};

fn check(name: &str) {
    let case = idr::stability::case(name).unwrap_or_else(|| panic!("no stability case {name}"));
    let row = run_case(&case, Budget::Quick);
    eprintln!("{row}");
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
    softplus_extreme_pre_activations,
    wide_inference_matches_burn,
    mask_loss_alpha_1600,
    weight_norm_zero_columns_and_rows,
    // trace
    trace_grazing_silhouette,
    trace_grazing_gradient,
    trace_grazing_network_gradient,
    trace_thin_sheet,
    trace_starts_inside,
    trace_surface_outside_sphere,
    trace_non_finite_sdf,
    trace_bounding_sphere_tangent,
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
    marching_cubes_zero_planes,
    marching_cubes_zero_corners,
    marching_cubes_signed_zero_checkerboard,
    chamfer_degenerate_point_sets,
    fractal_prior_small_scales,
    // data
    sixteen_bit_images,
    saturated_white_images,
    nearly_black_images,
    constant_grey_images,
    masks_empty_in_some_views,
    masks_all_foreground,
    mask_single_pixel,
    masks_inconsistent,
    // scenes
    scene_scale_and_offset,
    object_small_in_bounding_sphere,
    object_touching_bounding_sphere,
    cameras_inside_bounding_sphere,
    cameras_far_narrow_field,
    camera_straight_below,
    two_views_only,
    // training
    learning_rate_times_100,
    eikonal_weight_10,
    mask_weight_1e4,
    exploding_learning_rate,
    nan_colours_in_one_view,
    nan_colours_everywhere,
    nan_weight_in_checkpoint,
    end_of_training_spread,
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
