//! The exponential moving average of a network's weights (Polyak averaging): after each update
//! of θ, θ̄ ← d θ̄ + (1 − d) θ. A model trained one view at a time with Adam wanders from step
//! to step around the surface the data asks for; θ̄ averages that walk over ~1/(1 − d) steps,
//! so the model a run returns (and evaluates, extracts and renders) does not depend on which
//! view the last few steps happened to draw.

use std::collections::HashMap;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param, ParamId};
use burn::tensor::{Tensor, TensorData};

/// The decay at update `t` (counted from 0): min(d, (1 + t)/(10 + t)), so the average does
/// not drag the initial weights along early in training.
pub fn decay_at(decay: f64, t: usize) -> f64 {
    decay.min((1.0 + t as f64) / (10.0 + t as f64))
}

/// `average` moved towards `model` (the same module, parameters matched by id) with decay
/// `decay`: θ̄ ← d θ̄ + (1 − d) θ, computed in f64 and stored in the device's float type.
pub fn averaged<M: Module>(average: M, model: &M, decay: f64) -> M {
    let mut current = Values(HashMap::new());
    model.visit(&mut current);
    average.map(&mut Blend {
        current: current.0,
        decay,
    })
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f64> {
    t.into_data()
        .convert::<f64>()
        .try_to_vec()
        .expect("float tensor")
}

/// The float parameters of a module, by id.
struct Values(HashMap<ParamId, Vec<f64>>);

impl ModuleVisitor for Values {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.0.insert(param.id, values(param.val()));
    }
}

struct Blend {
    current: HashMap<ParamId, Vec<f64>>,
    decay: f64,
}

impl ModuleMapper for Blend {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let Some(current) = self.current.get(&param.id) else {
            return param;
        };
        let (id, value) = (param.id, param.val());
        let (dims, device) = (value.dims(), value.device());
        let blended: Vec<f64> = values(value)
            .iter()
            .zip(current)
            .map(|(a, c)| self.decay * a + (1.0 - self.decay) * c)
            .collect();
        let tensor = Tensor::from_data(TensorData::new(blended, dims), &device);
        Param::initialized(id, tensor)
    }
}
