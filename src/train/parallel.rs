//! A step's loss in data-parallel parts: the rays of a batch are shared out among `parts`
//! rayon tasks, each evaluates its share of the loss (the first on the parameters themselves,
//! the others each on its own copy of them) and runs its own backward pass, and the gradients
//! are summed. The loss terms are sums over rays (and
//! Eikonal points) divided by the whole batch's counts, so the parts' losses add up to the
//! batch's loss and their gradients to its gradient.
//!
//! Why: burn-flex's element-wise kernels (softplus's exp and log1p, the weight normalisation, the
//! losses, and their backward) are serial loops; in one graph they run on the calling thread
//! while the other core waits (a DTU step of `configs/cpu.toml`: the ∇ₓf pass and backward
//! used 1.1–1.3 cores). Two graphs run their element-wise work on two threads at once.
//!
//! Each copy has fresh autodiff leaves ([`fresh_leaves`]: the same buffers and parameter ids,
//! new graph nodes), so the parts build separate graphs. burn's autodiff keeps one mutex per
//! graph and merges graphs that share a tracked node: parts sharing one would at best run one
//! after the other, and could deadlock (a backward holds its graph's lock and then takes the
//! global graph-locator lock, which a merge takes before the graph's). So every tracked tensor
//! a part uses must be made inside it; plain data and untracked constants may be shared.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::tensor::Tensor;
use rayon::prelude::*;
use std::ops::Range;

use super::cameras::CameraRefinement;
use super::loss::LossTerm;
use super::step::StepLoss;
use crate::field::model::IdrModel;

/// The summed loss values and gradients of a step's parts.
pub struct PartsGradients {
    /// The weighted total of the loss.
    pub total: f64,
    /// Each term present (in any part), unweighted.
    pub terms: Vec<(LossTerm, f64)>,
    /// Rays in S (or, for the volume renderer, in the bounding sphere), over the parts.
    pub surface_rays: usize,
    /// The networks' gradients (empty when no part had a loss term).
    pub grads: GradientsParams,
    /// The pose corrections' gradients, with camera refinement.
    pub camera_grads: Option<GradientsParams>,
}

/// A part's share of a batch: a range of its rays (of the batch's, or of those crossing the
/// sphere) and a range of its uniform Eikonal points.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Share {
    pub rays: Range<usize>,
    pub points: Range<usize>,
}

impl Share {
    /// This share's points of `coordinates` (3 per point, all the batch's points).
    pub fn coordinates<'a>(&self, coordinates: &'a [f32]) -> &'a [f32] {
        &coordinates[3 * self.points.start..3 * self.points.end]
    }
}

/// The shares of `rays` rays and `points` uniform points among `parts` parts — no more parts
/// than rays, at least one — each split as evenly as possible, in order (a part may get no
/// point).
pub fn shares(rays: usize, points: usize, parts: usize) -> Vec<Share> {
    let parts = parts.clamp(1, rays.max(1));
    let split = |n: usize, k: usize| (k * n / parts)..((k + 1) * n / parts);
    (0..parts)
        .map(|k| Share {
            rays: split(rays, k),
            points: split(points, k),
        })
        .collect()
}

/// `module` with every float parameter detached from its graph: the same values (no copy) and
/// parameter ids, new autodiff leaves (trainable ones stay trainable).
pub fn fresh_leaves<M: Module>(module: M) -> M {
    struct Detach;
    impl ModuleMapper for Detach {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            param.map(Tensor::detach)
        }
    }
    module.map(&mut Detach)
}

/// Runs `loss(k, model_k, cameras_k)` for the parts k = 0 … parts − 1 (on rayon; part 0 on
/// `model` and `cameras` themselves, the others each on its own copy with fresh leaves), the
/// backward pass of each, and sums their values and gradients in the order of k. With one part
/// it is one ordinary forward and backward on `model` itself.
pub fn parts_gradients<F>(
    model: &IdrModel,
    cameras: Option<&CameraRefinement>,
    parts: usize,
    loss: F,
) -> PartsGradients
where
    F: Fn(usize, &IdrModel, Option<&CameraRefinement>) -> StepLoss + Sync,
{
    let part = |k: usize| {
        // Part 0 works on the parameters themselves (their leaves then end in its graph, as in
        // a one-graph step), the others on copies with fresh leaves.
        let own = (k > 0).then(|| {
            let cameras = cameras.cloned().map(fresh_leaves);
            (fresh_leaves(model.clone()), cameras)
        });
        let (model_k, cameras_k) = match &own {
            Some((m, c)) => (m, c.as_ref()),
            None => (model, cameras),
        };
        let step = loss(k, model_k, cameras_k);
        let terms: Vec<(LossTerm, f64)> = step
            .terms
            .iter()
            .map(|(term, v)| (*term, v.clone().into_scalar::<f64>()))
            .collect();
        let total = step.total.clone().into_scalar::<f64>();
        let (grads, camera_grads) = if terms.is_empty() {
            (GradientsParams::new(), None)
        } else {
            let mut all = step.total.backward();
            let grads = GradientsParams::from_module(&mut all, model_k);
            let camera_grads = cameras_k.map(|c| GradientsParams::from_module(&mut all, c));
            (grads, camera_grads)
        };
        PartsGradients {
            total,
            terms,
            surface_rays: step.surface_rays,
            grads,
            camera_grads,
        }
    };
    let results: Vec<PartsGradients> = if parts > 1 {
        (0..parts).into_par_iter().map(part).collect()
    } else {
        vec![part(0)]
    };
    let mut sum = PartsGradients {
        total: 0.0,
        terms: Vec::new(),
        surface_rays: 0,
        grads: GradientsParams::new(),
        camera_grads: cameras.map(|_| GradientsParams::new()),
    };
    for part in results {
        sum.total += part.total;
        sum.surface_rays += part.surface_rays;
        for (term, v) in part.terms {
            match sum.terms.iter_mut().find(|(t, _)| *t == term) {
                Some((_, s)) => *s += v,
                None => sum.terms.push((term, v)),
            }
        }
        add_gradients(&mut sum.grads, part.grads, model);
        let cameras = sum
            .camera_grads
            .as_mut()
            .zip(part.camera_grads)
            .zip(cameras);
        if let Some(((into, from), refinement)) = cameras {
            add_gradients(into, from, refinement);
        }
    }
    sum.terms
        .sort_by_key(|(t, _)| LossTerm::ALL.iter().position(|a| a == t));
    sum
}

/// `into` += `from`, parameter by parameter of `module` (a parameter with a gradient in only
/// one of them keeps that one).
fn add_gradients<M: Module>(into: &mut GradientsParams, from: GradientsParams, module: &M) {
    struct Add<'a> {
        into: &'a mut GradientsParams,
        from: GradientsParams,
    }
    impl ModuleVisitor for Add<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let id = param.id;
            if let Some(g) = self.from.remove::<D>(id) {
                let sum = match self.into.remove::<D>(id) {
                    Some(a) => a.add(g),
                    None => g,
                };
                self.into.register(id, sum);
            }
        }
    }
    module.visit(&mut Add { into, from });
}
