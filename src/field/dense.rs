//! A fully connected layer y = x W + b (W is d_in × d_out, burn's layout) with optional weight
//! normalisation (Salimans & Kingma 2016, as IDR uses): W = V · diag(g / ‖V‖), the norm taken
//! over each output unit's column, g initialised to ‖V‖ so W starts equal to V.

use burn::module::{Module, Param};
use burn::tensor::{Device, Tensor, TensorData};
use rand::rngs::StdRng;
use rand_distr::{Distribution, Uniform};

/// One layer of the networks.
#[derive(Module, Debug)]
pub struct Dense {
    v: Param<Tensor<2>>,
    g: Option<Param<Tensor<1>>>,
    b: Param<Tensor<1>>,
}

impl Dense {
    /// A layer from its initial weight (row-major d_in × d_out values) and bias.
    pub fn from_values(
        weight: Vec<f64>,
        bias: Vec<f64>,
        d_in: usize,
        d_out: usize,
        weight_norm: bool,
        device: &Device,
    ) -> Self {
        assert_eq!(weight.len(), d_in * d_out);
        assert_eq!(bias.len(), d_out);
        let g = weight_norm.then(|| {
            let norms: Vec<f64> = (0..d_out)
                .map(|o| {
                    (0..d_in)
                        .map(|i| weight[i * d_out + o].powi(2))
                        .sum::<f64>()
                        .sqrt()
                })
                .collect();
            Param::from_tensor(Tensor::<1>::from_data(
                TensorData::new(norms, [d_out]),
                device,
            ))
        });
        Dense {
            v: Param::from_tensor(Tensor::<2>::from_data(
                TensorData::new(weight, [d_in, d_out]),
                device,
            )),
            g,
            b: Param::from_tensor(Tensor::<1>::from_data(
                TensorData::new(bias, [d_out]),
                device,
            )),
        }
    }

    /// PyTorch's default initialisation of `nn.Linear`: W and b drawn from
    /// U(−1/√d_in, 1/√d_in).
    pub fn pytorch_default(
        d_in: usize,
        d_out: usize,
        weight_norm: bool,
        rng: &mut StdRng,
        device: &Device,
    ) -> Self {
        let k = 1.0 / (d_in as f64).sqrt();
        let uniform = Uniform::new_inclusive(-k, k).expect("k > 0");
        let w = (0..d_in * d_out).map(|_| uniform.sample(rng)).collect();
        let b = (0..d_out).map(|_| uniform.sample(rng)).collect();
        Dense::from_values(w, b, d_in, d_out, weight_norm, device)
    }

    /// The effective weight W.
    pub fn weight(&self) -> Tensor<2> {
        let v = self.v.val();
        match &self.g {
            None => v,
            Some(g) => {
                // ‖V‖ per column, guarded against a zero column: the floor is put under ‖V‖²
                // before the square root, whose derivative 1/(2√s) is infinite at s = 0 (a
                // floor after it would multiply that infinity by its zero derivative: NaN).
                let norm = v.clone().powi_scalar(2).sum_dim(0).clamp_min(1e-24).sqrt();
                let scale = g.val().unsqueeze_dim::<2>(0).div(norm);
                v.mul(scale)
            }
        }
    }

    /// The bias b.
    pub fn bias(&self) -> Tensor<1> {
        self.b.val()
    }

    /// x W + b.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        self.forward_with_weight(x, self.weight())
    }

    /// x W + b with W = [`Self::weight`] computed once by the caller (who also needs it).
    pub fn forward_with_weight(&self, x: Tensor<2>, weight: Tensor<2>) -> Tensor<2> {
        x.matmul(weight).add(self.b.val().unsqueeze_dim::<2>(0))
    }

    /// The effective weight W (row-major d_in × d_out) and the bias, as f64 values.
    pub fn effective_values(&self) -> (Vec<f64>, Vec<f64>) {
        let values = |t: Tensor<2>| -> Vec<f64> {
            t.into_data()
                .convert::<f64>()
                .try_to_vec()
                .expect("float tensor")
        };
        (
            values(self.weight()),
            values(self.b.val().unsqueeze_dim::<2>(0)),
        )
    }

    pub fn dims(&self) -> [usize; 2] {
        self.v.val().dims()
    }

    /// The parameter V (the weight itself without weight normalisation).
    pub fn v(&self) -> &Param<Tensor<2>> {
        &self.v
    }

    /// The gains g of weight normalisation (one per output; `None` without it).
    pub fn g(&self) -> Option<&Param<Tensor<1>>> {
        self.g.as_ref()
    }

    /// The bias b.
    pub fn b(&self) -> &Param<Tensor<1>> {
        &self.b
    }
}
