//! The exponential moving average of a network's weights (Polyak averaging): after each update
//! of θ, θ̄ ← d θ̄ + (1 − d) θ. A model trained one view at a time with Adam wanders from step
//! to step around the surface the data asks for; θ̄ averages that walk over ~1/(1 − d) steps,
//! so the model a run returns (and evaluates, extracts and renders) does not depend on which
//! view the last few steps happened to draw.

use std::collections::HashMap;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param, ParamId};
use burn::tensor::{Element, FloatDType, Tensor, TensorData};
use rayon::prelude::*;

/// The decay at update `t` (counted from 0): min(d, (1 + t)/(10 + t)), so the average does
/// not drag the initial weights along early in training.
pub fn decay_at(decay: f64, t: usize) -> f64 {
    decay.min((1.0 + t as f64) / (10.0 + t as f64))
}

/// `average` moved towards `model` (the same module, parameters matched by id) with decay
/// `decay`: θ̄ ← d θ̄ + (1 − d) θ, each entry computed in f64 and stored in the device's float
/// type, in parallel over the entries and without f64 copies of the tensors (the hash grid's
/// table has ~10⁶ entries: a serial pass through f64 buffers cost ~10% of a fast.toml step).
pub fn averaged<M: Module>(average: M, model: &M, decay: f64) -> M {
    let mut current = Values(HashMap::new());
    model.visit(&mut current);
    average.map(&mut Blend {
        current: current.0,
        decay,
    })
}

/// The float parameters of a module, by id, in their own float type.
struct Values(HashMap<ParamId, TensorData>);

impl ModuleVisitor for Values {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.0.insert(param.id, param.val().into_data());
    }
}

struct Blend {
    current: HashMap<ParamId, TensorData>,
    decay: f64,
}

/// The fewest entries a parallel task of the blend takes.
const MIN_CHUNK: usize = 4096;

/// d a + (1 − d) c of each entry, in f64, rounded to E once.
fn blend<E: Element>(average: &[E], current: &[E], decay: f64) -> Vec<E> {
    average
        .par_iter()
        .with_min_len(MIN_CHUNK)
        .zip(current)
        .map(|(a, c)| E::from_elem(decay * a.to_f64() + (1.0 - decay) * c.to_f64()))
        .collect()
}

impl ModuleMapper for Blend {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let Some(current) = self.current.get(&param.id) else {
            return param;
        };
        let (id, value) = (param.id, param.val());
        let (dims, device) = (value.dims(), value.device());
        let mine = value.into_data();
        let d = self.decay;
        // f32 parameters on an f32 device: rounded once, straight to the stored type.
        let f32_device = device.settings().float_dtype == FloatDType::F32;
        let fast = (mine.as_slice::<f32>(), current.as_slice::<f32>());
        let blended = match fast {
            (Ok(a), Ok(c)) if f32_device => TensorData::new(blend(a, c, d), dims),
            // Any other type, or mixed types (an f32 checkpoint on an f64 device): through f64,
            // which the device rounds to its own type.
            _ => {
                let wide = |t: &TensorData| -> Vec<f64> {
                    t.clone()
                        .convert::<f64>()
                        .try_into_vec()
                        .expect("float tensor")
                };
                TensorData::new(blend(&wide(&mine), &wide(current), d), dims)
            }
        };
        Param::initialized(id, Tensor::from_data(blended, &device))
    }
}
