//! Meshes: PLY/OBJ round trips and variants, the shared meshes, measures against closed forms,
//! minimal bounding spheres against brute force, components and vertex merging.

mod common;

use common::Rng;
use glam::DVec3;
use idr::mesh::measure::{bounding_sphere, signed_volume, surface_area, vertex_normals};
use idr::mesh::obj::read_obj;
use idr::mesh::ply::{read_ply, write_ply, PlyEncoding};
use idr::mesh::topology::{
    euler_characteristic, face_components, is_closed, largest_component, merge_coincident_vertices,
    remove_unreferenced_vertices,
};
use idr::mesh::{write_mesh, TriMesh};

/// The axis-aligned box [0, a] × [0, b] × [0, c], 12 outward triangles.
fn cuboid(a: f64, b: f64, c: f64) -> TriMesh {
    let p = (0..8)
        .map(|i| {
            DVec3::new(
                a * (i & 1) as f64,
                b * ((i >> 1) & 1) as f64,
                c * ((i >> 2) & 1) as f64,
            )
        })
        .collect();
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let faces = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    TriMesh::new(p, faces)
}

fn coloured_mesh() -> TriMesh {
    let mut m = cuboid(1.5, 2.0, 0.25);
    m.positions[3] += DVec3::new(1e-13, -3.25e-7, 123.456789012345);
    m.normals = Some(vertex_normals(&m));
    m.colors = Some((0..8).map(|i| [i * 30, 255 - i * 30, 7]).collect());
    m
}

#[test]
fn ply_round_trips_ascii_and_binary() {
    let dir = common::tempdir().unwrap();
    let mesh = coloured_mesh();
    for enc in [PlyEncoding::Ascii, PlyEncoding::BinaryLittleEndian] {
        let path = dir.path().join(format!("{enc:?}.ply"));
        write_ply(&path, &mesh, enc).unwrap();
        let back = read_ply(&path).unwrap();
        assert_eq!(
            back.positions, mesh.positions,
            "positions are written as double: exact"
        );
        assert_eq!(back.faces, mesh.faces);
        assert_eq!(back.colors, mesh.colors);
        for (a, b) in back
            .normals
            .unwrap()
            .iter()
            .zip(mesh.normals.as_ref().unwrap())
        {
            assert!((*a - *b).length() < 1e-7, "normals are float");
        }
    }
}

/// `values[order[i]]` for each i.
fn reordered<T: Copy>(values: &Option<Vec<T>>, order: &[usize]) -> Option<Vec<T>> {
    values
        .as_ref()
        .map(|v| order.iter().map(|&i| v[i]).collect())
}

/// `mesh` with its vertices renumbered to those of `reference` at the same position (every
/// position must be found exactly).
fn in_order_of(mesh: &TriMesh, reference: &TriMesh) -> TriMesh {
    let to_ref: Vec<usize> = mesh
        .positions
        .iter()
        .map(|p| {
            reference
                .positions
                .iter()
                .position(|q| q == p)
                .expect("position written exactly")
        })
        .collect();
    let mut from_ref = vec![usize::MAX; reference.positions.len()];
    for (i, &r) in to_ref.iter().enumerate() {
        from_ref[r] = i;
    }
    TriMesh {
        positions: from_ref.iter().map(|&i| mesh.positions[i]).collect(),
        faces: mesh
            .faces
            .iter()
            .map(|f| f.map(|i| to_ref[i as usize] as u32))
            .collect(),
        normals: reordered(&mesh.normals, &from_ref),
        colors: reordered(&mesh.colors, &from_ref),
    }
}

#[test]
fn obj_with_mtl_round_trips_colours_and_normals() {
    let dir = common::tempdir().unwrap();
    let mesh = coloured_mesh();
    let path = dir.path().join("surface.obj");
    write_mesh(&path, &mesh).unwrap();
    // The reader numbers vertices in order of first use by a face: back in file order by
    // their (distinct, exactly written) positions.
    let back = in_order_of(&read_obj(&path, false).unwrap(), &mesh);
    assert_eq!(back.faces, mesh.faces);
    assert_eq!(back.colors, mesh.colors, "v x y z r g b");
    assert_eq!(back.normals, mesh.normals, "vn, referenced by f a//a");
    // The material file beside it, named by mtllib and used by the faces.
    let obj = std::fs::read_to_string(&path).unwrap();
    assert!(obj.contains("mtllib surface.mtl\n") && obj.contains("usemtl idr_surface\n"));
    let mtl = std::fs::read_to_string(dir.path().join("surface.mtl")).unwrap();
    assert!(mtl.contains("newmtl idr_surface\n"), "{mtl}");
    let kd: Vec<f64> = mtl
        .lines()
        .find_map(|l| l.strip_prefix("Kd "))
        .unwrap()
        .split(' ')
        .map(|v| v.parse().unwrap())
        .collect();
    // Mean of the colours [30 i, 255 − 30 i, 7], i = 0..8.
    let expected = [105.0 / 255.0, 150.0 / 255.0, 7.0 / 255.0];
    for (a, b) in kd.iter().zip(expected) {
        assert!((a - b).abs() < 1e-6, "Kd {kd:?}");
    }
    // Without colours or normals: plain `v` and `f`, a grey material.
    let plain = cuboid(1.0, 1.0, 1.0);
    let path = dir.path().join("plain.OBJ");
    write_mesh(&path, &plain).unwrap();
    let back = in_order_of(&read_obj(&path, false).unwrap(), &plain);
    assert_eq!((back.normals, back.colors), (None, None));
    assert_eq!(back.faces, plain.faces);
    let mtl = std::fs::read_to_string(dir.path().join("plain.mtl")).unwrap();
    assert!(mtl.contains("Kd 0.800000 0.800000 0.800000"), "{mtl}");
    // PLY by extension keeps both; anything else is refused by name.
    let ply = dir.path().join("surface.ply");
    write_mesh(&ply, &mesh).unwrap();
    let back = read_ply(&ply).unwrap();
    assert_eq!((&back.colors, back.normals.is_some()), (&mesh.colors, true));
    let err = write_mesh(&dir.path().join("surface.stl"), &mesh).unwrap_err();
    assert!(err.to_string().contains("surface.stl") && err.to_string().contains(".ply or .obj"));
}

#[test]
fn ply_reads_big_endian_float_colours_quads_and_extra_elements() {
    let dir = common::tempdir().unwrap();
    let path = dir.path().join("be.ply");
    let mut bytes = b"ply\nformat binary_big_endian 1.0\ncomment test\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nproperty float red\nproperty float green\nproperty float blue\nproperty uchar flags\nelement face 1\nproperty uchar intensity\nproperty list uchar uint vertex_indices\nelement edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n".to_vec();
    let verts = [
        [0.0f32, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    for v in verts {
        for c in v {
            bytes.extend_from_slice(&c.to_be_bytes());
        }
        for c in [1.0f32, 0.5, 0.0] {
            bytes.extend_from_slice(&c.to_be_bytes());
        }
        bytes.push(9);
    }
    bytes.push(200);
    bytes.push(4);
    for i in [0u32, 1, 2, 3] {
        bytes.extend_from_slice(&i.to_be_bytes());
    }
    bytes.extend_from_slice(&0i32.to_be_bytes());
    bytes.extend_from_slice(&1i32.to_be_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let mesh = read_ply(&path).unwrap();
    assert_eq!(mesh.positions.len(), 4);
    assert_eq!(mesh.positions[2], DVec3::new(1.0, 1.0, 0.0));
    assert_eq!(
        mesh.faces,
        vec![[0, 1, 2], [0, 2, 3]],
        "quad fan-triangulated"
    );
    assert_eq!(mesh.colors.unwrap()[0], [255, 128, 0]);
    assert!((surface_area(&TriMesh::new(mesh.positions, mesh.faces)) - 1.0).abs() < 1e-12);
}

#[test]
fn ply_errors_name_the_problem() {
    let dir = common::tempdir().unwrap();
    let mesh = coloured_mesh();
    let path = dir.path().join("cut.ply");
    write_ply(&path, &mesh, PlyEncoding::BinaryLittleEndian).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() - 10]).unwrap();
    let err = read_ply(&path).unwrap_err().to_string();
    assert!(
        err.contains("cut.ply") && err.contains("ends early") && err.contains("`face`"),
        "{err}"
    );

    let bad = dir.path().join("bad_index.ply");
    std::fs::write(&bad, "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n").unwrap();
    let err = read_ply(&bad).unwrap_err().to_string();
    assert!(
        err.contains("bad_index.ply") && err.contains("face 0"),
        "{err}"
    );

    let not_ply = dir.path().join("not.ply");
    std::fs::write(&not_ply, "hello\n").unwrap();
    assert!(read_ply(&not_ply)
        .unwrap_err()
        .to_string()
        .contains("not a PLY file"));
}

#[test]
fn obj_reads_polygons_negative_indices_and_merges_seams() {
    let dir = common::tempdir().unwrap();
    let path = dir.path().join("quad.obj");
    // Two quads sharing an edge, the second with relative indices and its own texture
    // coordinates on the shared vertices (a UV seam).
    std::fs::write(
        &path,
        "# test\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nv 2 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
         f 1/1 2/2 3/3 4/4\nf -5/4 -2/1 -1/2 -4/1\n",
    )
    .unwrap();
    let split = read_obj(&path, false).unwrap();
    assert_eq!(split.faces.len(), 4);
    assert_eq!(
        split.positions.len(),
        8,
        "shared vertices split by their texture coordinates"
    );
    let merged = read_obj(&path, true).unwrap();
    assert_eq!(merged.positions.len(), 6);
    assert_eq!(face_components(&merged).1, 1);
    assert!((surface_area(&merged) - 2.0).abs() < 1e-12);

    std::fs::write(&path, "v 0 0 0\nf 1 2 3\n").unwrap();
    let err = read_obj(&path, false).unwrap_err().to_string();
    assert!(
        err.contains("quad.obj") && err.contains("line 2") && err.contains("missing vertex"),
        "{err}"
    );
}

#[test]
fn shared_meshes_load_with_the_right_counts() {
    let bunny = read_ply(&common::shared_data().join("meshes/stanford_bunny/bunny.ply")).unwrap();
    assert_eq!((bunny.positions.len(), bunny.faces.len()), (35947, 69451));
    let used = remove_unreferenced_vertices(&bunny);
    assert_eq!(
        bunny.positions.len() - used.positions.len(),
        1113,
        "unreferenced vertices"
    );
    assert!(!is_closed(&used), "holes at the base");
    assert!(signed_volume(&used) < 0.0, "inward winding");
    assert!(signed_volume(&used.flipped()) > 0.0);

    let spot_path = common::shared_data().join("meshes/keenan_crane_spot/spot_triangulated.obj");
    let spot = read_obj(&spot_path, false).unwrap();
    assert_eq!((spot.positions.len(), spot.faces.len()), (3225, 5856));
    assert!(!is_closed(&spot), "open along the UV seams");
    let closed = read_obj(&spot_path, true).unwrap();
    assert_eq!((closed.positions.len(), closed.faces.len()), (2930, 5856));
    assert!(is_closed(&closed));
    assert_eq!(euler_characteristic(&closed), 2, "genus 0");
    assert_eq!(face_components(&closed).1, 1);
    assert!(signed_volume(&closed) > 0.0, "outward");
}

#[test]
fn area_and_volume_match_closed_forms() {
    let (a, b, c) = (1.5, 2.0, 0.25);
    let m = cuboid(a, b, c);
    assert!(is_closed(&m));
    assert!((surface_area(&m) - 2.0 * (a * b + b * c + a * c)).abs() < 1e-12);
    assert!((signed_volume(&m) - a * b * c).abs() < 1e-12);
    // Volume does not depend on where the closed mesh sits.
    let mut moved = m.clone();
    moved
        .positions
        .iter_mut()
        .for_each(|p| *p += DVec3::new(-40.0, 7.0, 3.0));
    assert!((signed_volume(&moved) - a * b * c).abs() < 1e-10);
    assert!((signed_volume(&m.flipped()) + a * b * c).abs() < 1e-12);
}

/// Smallest sphere over all spheres through 2, 3 or 4 of the points that hold all of them.
fn brute_force_min_sphere(p: &[DVec3]) -> f64 {
    let n = p.len();
    let holds = |c: DVec3, r: f64| p.iter().all(|q| (*q - c).length() <= r * (1.0 + 1e-9));
    let mut best = f64::INFINITY;
    let mut consider = |c: DVec3, r: f64| {
        if r < best && holds(c, r) {
            best = r;
        }
    };
    for i in 0..n {
        for j in i + 1..n {
            consider(0.5 * (p[i] + p[j]), 0.5 * (p[i] - p[j]).length());
            for k in j + 1..n {
                let (u, v) = (p[j] - p[i], p[k] - p[i]);
                let w = u.cross(v);
                let off = (u.length_squared() * v.cross(w) + v.length_squared() * w.cross(u))
                    / (2.0 * w.length_squared());
                consider(p[i] + off, off.length());
                for l in k + 1..n {
                    let m = glam::DMat3::from_cols(u, v, p[l] - p[i]).transpose();
                    let rhs = 0.5
                        * DVec3::new(
                            u.length_squared(),
                            v.length_squared(),
                            (p[l] - p[i]).length_squared(),
                        );
                    let x = m.inverse() * rhs;
                    consider(p[i] + x, x.length());
                }
            }
        }
    }
    best
}

#[test]
fn bounding_sphere_is_minimal() {
    let mut rng = Rng::new(7);
    for trial in 0..30 {
        let pts: Vec<DVec3> = (0..10).map(|_| rng.vec3(-1.0, 1.0)).collect();
        let s = bounding_sphere(&pts);
        assert!(
            pts.iter()
                .all(|p| (*p - s.centre).length() <= s.radius * (1.0 + 1e-9)),
            "trial {trial}"
        );
        let best = brute_force_min_sphere(&pts);
        assert!(
            (s.radius - best).abs() < 1e-9 * best,
            "trial {trial}: {} vs {best}",
            s.radius
        );
    }
    // Points on a sphere of radius 2 around (1, 2, 3), many of them: the sphere itself.
    let centre = DVec3::new(1.0, 2.0, 3.0);
    let pts: Vec<DVec3> = (0..5000)
        .map(|_| centre + 2.0 * rng.vec3(-1.0, 1.0).normalize())
        .collect();
    let s = bounding_sphere(&pts);
    assert!(
        (s.radius - 2.0).abs() < 1e-3 && (s.centre - centre).length() < 1e-2,
        "{s:?}"
    );
    // Degenerate sets: one point, coplanar and collinear points.
    assert_eq!(bounding_sphere(&[centre]).radius, 0.0);
    let line: Vec<DVec3> = (0..20).map(|i| DVec3::new(i as f64, 0.0, 0.0)).collect();
    assert!((bounding_sphere(&line).radius - 9.5).abs() < 1e-12);
    let square = [
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(1.0, 1.0, 0.0),
        DVec3::new(0.0, 1.0, 0.0),
    ];
    assert!((bounding_sphere(&square).radius - 0.5f64.sqrt()).abs() < 1e-12);
}

#[test]
fn components_and_largest_component() {
    let big = cuboid(1.0, 1.0, 1.0);
    let mut small = cuboid(0.1, 0.1, 0.1);
    small
        .positions
        .iter_mut()
        .for_each(|p| *p += DVec3::splat(5.0));
    // Interleave: small first, with an unreferenced vertex in between.
    let mut mesh = small.clone();
    mesh.positions.push(DVec3::splat(-9.0));
    let offset = mesh.positions.len() as u32;
    mesh.positions.extend(&big.positions);
    mesh.faces
        .extend(big.faces.iter().map(|f| f.map(|i| i + offset)));
    mesh.faces.push([offset, offset + 1, offset + 3]); // one extra triangle on the big box
    let (labels, count) = face_components(&mesh);
    assert_eq!(count, 2);
    assert_eq!(labels[0], 0);
    assert_eq!(*labels.last().unwrap(), 1);
    let largest = largest_component(&mesh);
    assert_eq!(largest.positions.len(), 8);
    assert_eq!(largest.faces.len(), 13);
    assert!(largest.positions.iter().all(|p| p.x <= 1.0));
}

#[test]
fn merging_within_tolerance() {
    let mut m = cuboid(1.0, 1.0, 1.0);
    // Split vertex 0 into a near-duplicate used by two of its faces.
    m.positions.push(DVec3::new(1e-9, 0.0, 0.0));
    for f in m.faces.iter_mut().take(2) {
        for i in f.iter_mut() {
            if *i == 0 {
                *i = 8;
            }
        }
    }
    assert!(!is_closed(&m));
    assert!(
        !is_closed(&merge_coincident_vertices(&m, 0.0)),
        "not bit-identical"
    );
    let merged = merge_coincident_vertices(&m, 1e-6);
    assert_eq!(merged.positions.len(), 8);
    assert!(is_closed(&merged));
}
