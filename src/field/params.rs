//! Editing a burn module's float parameters (a weight moved for a finite difference, a layer
//! poisoned with NaN, a column zeroed: the tests and the stability cases), through burn's own module mapping:
//! the edited parameters keep their ids and stay trainable.

use burn::module::{Module, ModuleMapper, Param, ParamId};
use burn::tensor::{Tensor, TensorData};

/// `module` with `edit(values, dims)` applied to the row-major values of parameter `only` (or
/// of every float parameter with `None`).
pub fn edit_params<M: Module>(
    module: M,
    only: Option<ParamId>,
    edit: impl FnMut(&mut [f64], &[usize]),
) -> M {
    module.map(&mut EditParams { only, edit })
}

struct EditParams<F> {
    only: Option<ParamId>,
    edit: F,
}

impl<F: FnMut(&mut [f64], &[usize])> ModuleMapper for EditParams<F> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        if self.only.is_some_and(|id| id != param.id) {
            return param;
        }
        let (id, value) = (param.id, param.val());
        let (dims, device) = (value.dims(), value.device());
        let mut values: Vec<f64> = value
            .into_data()
            .convert::<f64>()
            .try_to_vec()
            .expect("converted to f64 above");
        (self.edit)(&mut values, &dims);
        let mut edited =
            Param::from_tensor(Tensor::from_data(TensorData::new(values, dims), &device));
        edited.id = id;
        edited
    }
}
