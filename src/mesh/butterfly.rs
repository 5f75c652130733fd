//! Butterfly prediction of a new edge vertex from the coarse level (an interpolating
//! subdivision scheme: the coarse vertices stay where they are).
//!
//! - Regular interior edge (both ends of valence 6, Dyn, Levin & Gregory 1990, w = 1/16):
//!   p = ½(a + b) + ⅛(c + d) − 1/16 (e₁ + e₂ + e₃ + e₄), with c, d opposite the edge and the
//!   wings eᵢ opposite the edges (a,c), (b,c), (a,d), (b,d) across them.
//! - An end v of valence k ≠ 6 (extraordinary, interior; Zorin, Schröder & Sweldens 1996):
//!   p = ¾ v + Σⱼ sⱼ vⱼ over v's ring v₀ = the other end, v₁, ... in order, with
//!   k = 3: s = (5/12, −1/12, −1/12); k = 4: s = (3/8, 0, −1/8, 0);
//!   k ≥ 5: sⱼ = (¼ + cos(2πj/k) + ½ cos(4πj/k)) / k. Both ends extraordinary: the mean of the two.
//! - Boundary edge (one face): the four-point rule along the boundary,
//!   p = 9/16 (a + b) − 1/16 (a′ + b′), a′ and b′ the boundary neighbours beyond a and b; at a
//!   corner (a boundary vertex whose valence is not 4, the regular boundary valence) the
//!   neighbour is replaced by the reflection 2a − b.
//! - Interior edge with a wing missing (next to the boundary): the wing is replaced by the
//!   parallelogram point (e.g. a + c − b for the wing across (a, c)).
//!
//! All weights sum to 1 and every substitute is an affine combination that a regular planar
//! triangulation reproduces exactly, so planes are reproduced (zero details) everywhere.

use std::collections::HashMap;

/// "No vertex": the third vertex across an edge that has no face on that side (a boundary
/// edge), and the boundary neighbours of an interior vertex.
pub const NONE: u32 = u32::MAX;

/// The neighbourhood structure of one level that the stencils need: the face across each
/// directed edge, vertex valences and the boundary loops.
pub struct Neighbourhood {
    /// Directed edge (u, v) of face (u, v, w) → w.
    third: HashMap<(u32, u32), u32>,
    valence: Vec<u32>,
    /// For a boundary vertex, the end of its outgoing boundary edge (NONE inside).
    boundary_next: Vec<u32>,
    /// For a boundary vertex, the start of its incoming boundary edge (NONE inside).
    boundary_prev: Vec<u32>,
}

impl Neighbourhood {
    pub fn new(vertices: usize, faces: &[[u32; 3]]) -> Self {
        let mut third = HashMap::with_capacity(faces.len() * 3);
        for &[a, b, c] in faces {
            third.insert((a, b), c);
            third.insert((b, c), a);
            third.insert((c, a), b);
        }
        let mut valence = vec![0u32; vertices];
        let mut boundary_next = vec![NONE; vertices];
        let mut boundary_prev = vec![NONE; vertices];
        for &(u, v) in third.keys() {
            if !third.contains_key(&(v, u)) {
                // Boundary edge: counted once for each end.
                valence[u as usize] += 1;
                valence[v as usize] += 1;
                boundary_next[u as usize] = v;
                boundary_prev[v as usize] = u;
            } else if u < v {
                valence[u as usize] += 1;
                valence[v as usize] += 1;
            }
        }
        Neighbourhood {
            third,
            valence,
            boundary_next,
            boundary_prev,
        }
    }

    /// The third vertex of the face holding the directed edge (u, v), or NONE.
    pub fn third(&self, u: u32, v: u32) -> u32 {
        self.third.get(&(u, v)).copied().unwrap_or(NONE)
    }

    fn is_boundary(&self, v: u32) -> bool {
        self.boundary_next[v as usize] != NONE
    }

    fn is_extraordinary(&self, v: u32) -> bool {
        !self.is_boundary(v) && self.valence[v as usize] != 6
    }

    /// v's ring starting at `start`, in face order, if it closes after valence steps.
    fn ring(&self, v: u32, start: u32) -> Option<Vec<u32>> {
        let k = self.valence[v as usize] as usize;
        let mut ring = Vec::with_capacity(k);
        let mut u = start;
        for _ in 0..k {
            ring.push(u);
            u = self.third(v, u);
            if u == NONE {
                return None;
            }
        }
        (u == start).then_some(ring)
    }
}

/// Weights of the modified butterfly at an extraordinary end `v` of valence k (see the module doc).
fn extraordinary_stencil(
    neighbourhood: &Neighbourhood,
    v: u32,
    other: u32,
) -> Option<Vec<(u32, f64)>> {
    let ring = neighbourhood.ring(v, other)?;
    let k = ring.len();
    let s: Vec<f64> = match k {
        3 => vec![5.0 / 12.0, -1.0 / 12.0, -1.0 / 12.0],
        4 => vec![3.0 / 8.0, 0.0, -1.0 / 8.0, 0.0],
        _ => (0..k)
            .map(|j| {
                let t = std::f64::consts::TAU * j as f64 / k as f64;
                (0.25 + t.cos() + 0.5 * (2.0 * t).cos()) / k as f64
            })
            .collect(),
    };
    let mut stencil = vec![(v, 0.75)];
    stencil.extend(ring.into_iter().zip(s));
    Some(stencil)
}

/// The prediction stencil (vertex, weight) of the new vertex on edge (a, b), where (a, b, c) is
/// a face (see the module doc for the rules).
pub fn butterfly_stencil(neighbourhood: &Neighbourhood, a: u32, b: u32) -> Vec<(u32, f64)> {
    let c = neighbourhood.third(a, b);
    let d = neighbourhood.third(b, a);
    if c == NONE || d == NONE {
        return boundary_stencil(neighbourhood, a, b, c, d);
    }
    let (ea, eb) = (
        neighbourhood.is_extraordinary(a),
        neighbourhood.is_extraordinary(b),
    );
    let modified = match (ea, eb) {
        (true, true) => extraordinary_stencil(neighbourhood, a, b)
            .zip(extraordinary_stencil(neighbourhood, b, a))
            .map(|(sa, sb)| {
                sa.into_iter()
                    .chain(sb)
                    .map(|(v, w)| (v, 0.5 * w))
                    .collect()
            }),
        (true, false) => extraordinary_stencil(neighbourhood, a, b),
        (false, true) => extraordinary_stencil(neighbourhood, b, a),
        (false, false) => None,
    };
    if let Some(stencil) = modified {
        return stencil;
    }
    let mut stencil = vec![(a, 0.5), (b, 0.5), (c, 0.125), (d, 0.125)];
    // Wings: across (c, a) and (b, c) of face (a, b, c); across (a, d) and (d, b) of (b, a, d).
    // A missing wing across (x, y) opposite z is the parallelogram point x + y − z.
    for (x, y, z) in [(a, c, b), (c, b, a), (d, a, b), (b, d, a)] {
        let wing = neighbourhood.third(x, y);
        if wing == NONE {
            stencil.extend([(x, -0.0625), (y, -0.0625), (z, 0.0625)]);
        } else {
            stencil.push((wing, -0.0625));
        }
    }
    stencil
}

/// Four-point rule on the boundary edge (a, b) (see the module doc).
fn boundary_stencil(
    neighbourhood: &Neighbourhood,
    a: u32,
    b: u32,
    c: u32,
    d: u32,
) -> Vec<(u32, f64)> {
    // Orient the edge along the boundary: the face (u, v, ·) exists and (v, u, ·) does not.
    let (u, v) = if c != NONE { (a, b) } else { (b, a) };
    if c == NONE && d == NONE {
        return vec![(a, 0.5), (b, 0.5)];
    }
    let mut stencil = vec![(u, 9.0 / 16.0), (v, 9.0 / 16.0)];
    // Beyond u (its incoming boundary neighbour) and beyond v (its outgoing one).
    for (end, other, beyond) in [
        (u, v, neighbourhood.boundary_prev[u as usize]),
        (v, u, neighbourhood.boundary_next[v as usize]),
    ] {
        if beyond == NONE || beyond == other || neighbourhood.valence[end as usize] != 4 {
            // Reflection 2·end − other.
            stencil.extend([(end, -2.0 / 16.0), (other, 1.0 / 16.0)]);
        } else {
            stencil.push((beyond, -1.0 / 16.0));
        }
    }
    stencil
}
