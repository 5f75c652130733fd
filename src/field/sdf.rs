//! The SDF network of IDR (its `ImplicitNetwork`): f(x; θ) → (sdf, feature z),
//! h₀ = γ(x); h_{l+1} = softplus_β(W_l [h_l (, γ(x)) /√2 at skip layers] + b_l); the last layer is
//! linear with 1 + |z| outputs. `forward_with_gradient` also writes out the reverse sweep for
//! ∇ₓf — needed by the Eikonal loss and as the normal fed to the appearance network — as
//! ordinary tensor operations, so that ∇ₓf is a differentiable function of θ (and x) for burn's
//! first-order autodiff (what PyTorch's `grad(create_graph=True)` records):
//!   g_L = W_L[:, 0]ᵀ,  ∂f/∂u_l = ∂f/∂h_{l+1} ⊙ σ(βu_l),  ∂f/∂h_l = (∂f/∂u_l) W_lᵀ,
//! split at skip layers ([h, γ(x)]/√2) and pulled back through γ. One product with W_lᵀ per layer
//! instead of the three of carrying ∂h/∂x forward (one per coordinate): half the matrix work of
//! the forward pass and of its backward.
//!
//! Geometric initialisation (Atzmon & Lipman 2020, IDR's code): the last layer's weights
//! ~ N(√π/√d, 1e-4) with bias −r, hidden layers ~ N(0, 2/d_out) with zero bias, and the encoding
//! columns zeroed in the first layer and in the skip layers' encoded inputs, so that
//! f(x) ≈ ‖x‖ − r at the start. With the hash-grid encoding (`encoding = "hashgrid"`,
//! [`super::hashgrid`]) the input is [x, φ(x)] instead of γ(x) and the same rows (φ's) are
//! zeroed, the table entries starting at ~U(−1e-4, 1e-4).

use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal, Uniform};

use super::dense::Dense;
use super::encoding::{
    positional_encoding, positional_encoding_with_derivative, pull_back_through_encoding,
};
use super::hashgrid::HashGrid;
use crate::config::{SdfEncoding, SdfNetworkConfig};

/// softplus_β(u) = (1/β) log(1 + e^{βu}), computed stably as max(u, 0) + (1/β) log(1 + e^{−β|u|})
/// with max(u, 0) = (u + |u|)/2: autodiff takes d|u|/du = sign(0) = 0 at the kink, so the two
/// halves' derivatives add up to (1 + 0)/2 − 0 = ½ = σ(0) at u = 0 (with `clamp_min`, whose
/// derivative is 1 there, f′(0) came out as 1 and f″(0) through the slope as β/2).
pub fn softplus(u: Tensor<2>, beta: f64) -> Tensor<2> {
    let magnitude = u.clone().abs();
    let tail = magnitude
        .clone()
        .mul_scalar(-beta)
        .exp()
        .log1p()
        .div_scalar(beta);
    u.add(magnitude).mul_scalar(0.5).add(tail)
}

/// softplus_β′(u) = σ(βu) from h = softplus_β(u): since e^{−βh} = 1/(1 + e^{βu}) = 1 − σ(βu),
///   σ(βu) = 1 − e^{−βh},
/// one exp on a value already computed (the tanh form calls libm's f64 tanh: ~7% of a training
/// step in a perf profile). For u ≪ 0 the result is e^{βu} to an absolute error of one ulp of
/// 1, which is what multiplies the Jacobian.
pub fn softplus_derivative_from_value(h: Tensor<2>, beta: f64) -> Tensor<2> {
    h.mul_scalar(-beta).exp().sub_scalar(1.0).neg()
}

/// The network.
#[derive(Module, Debug)]
pub struct SdfNetwork {
    layers: Vec<Dense>,
    /// The hash grid of `encoding = "hashgrid"` (the input is then [x, φ(x)], not γ(x)).
    hashgrid: Option<HashGrid>,
    #[module(skip)]
    skip_in: Vec<usize>,
    #[module(skip)]
    octaves: usize,
    #[module(skip)]
    beta: f64,
}

/// ∂(input of the first layer)/∂x, in the form each encoding has (one value per forward pass,
/// moved once, so the size difference of the variants costs nothing).
#[allow(clippy::large_enum_variant)]
enum EncodingDerivative {
    /// γ(x): column j depends on x_{j mod 3} only (N × D).
    Fourier(Tensor<2>),
    /// [x, φ(x)]: ∂φ/∂x_j for j = 0, 1, 2 (each N × L·F).
    Grid([Tensor<2>; 3]),
}

impl EncodingDerivative {
    /// ∇ₓ of a scalar from its gradient g by the encoded input (N × D): for the grid,
    /// ∂/∂x_j = g_j + Σ_k g_{3+k} ∂φ_k/∂x_j.
    fn pull_back(self, g: Tensor<2>) -> Tensor<2> {
        match self {
            EncodingDerivative::Fourier(derivative) => pull_back_through_encoding(g, derivative),
            EncodingDerivative::Grid(jacobian) => {
                let width = g.dims()[1] - 3;
                let g_grid = g.clone().narrow(1, 3, width);
                let along = jacobian
                    .into_iter()
                    .map(|j| g_grid.clone().mul(j).sum_dim(1))
                    .collect();
                g.narrow(1, 0, 3).add(Tensor::cat(along, 1))
            }
        }
    }
}

/// sdf (N × 1), feature (N × |z|) and, when asked, ∇ₓf (N × 3).
pub struct SdfOutput {
    pub sdf: Tensor<2>,
    pub feature: Tensor<2>,
    pub gradient: Option<Tensor<2>>,
}

/// [`SdfNetwork::central_differences`]: ∇ₓf (N × 3) and, when asked for, Δf at the first
/// points (K × 1).
pub struct CentralDifferences {
    pub gradient: Tensor<2>,
    pub laplacian: Option<Tensor<2>>,
}

impl SdfNetwork {
    /// Builds the network for `feature_size` features with seeded initial weights.
    pub fn new(config: &SdfNetworkConfig, feature_size: usize, seed: u64, device: &Device) -> Self {
        let d_in = config.encoding_width();
        let mut dims = vec![d_in];
        dims.extend(&config.hidden);
        dims.push(1 + feature_size);
        let n = dims.len();
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let layers = (0..n - 1)
            .map(|l| {
                let input = dims[l];
                let output = if config.skip_in.contains(&(l + 1)) {
                    dims[l + 1] - d_in
                } else {
                    dims[l + 1]
                };
                let mut w = vec![0.0; input * output];
                let mut b = vec![0.0; output];
                let mut fill = |w: &mut [f64], mean: f64, std: f64| {
                    let normal = Normal::new(mean, std).expect("finite std");
                    w.iter_mut().for_each(|v| *v = normal.sample(&mut rng));
                };
                if config.geometric_init {
                    if l == n - 2 {
                        fill(
                            &mut w,
                            std::f64::consts::PI.sqrt() / (input as f64).sqrt(),
                            1e-4,
                        );
                        b.iter_mut().for_each(|v| *v = -config.init_radius);
                    } else {
                        fill(&mut w, 0.0, 2f64.sqrt() / (output as f64).sqrt());
                        // Zero the encoded (non-raw-x) inputs: rows 3.. of the first layer, the last
                        // d_in − 3 rows (the concatenated encoding) of a skip layer.
                        let zero_rows: Vec<usize> = if l == 0 && d_in > 3 {
                            (3..input).collect()
                        } else if config.skip_in.contains(&l) && d_in > 3 {
                            (input - (d_in - 3)..input).collect()
                        } else {
                            Vec::new()
                        };
                        for r in zero_rows {
                            w[r * output..(r + 1) * output]
                                .iter_mut()
                                .for_each(|v| *v = 0.0);
                        }
                    }
                } else {
                    // PyTorch's default: U(−k, k), k = 1/√d_in.
                    let k = 1.0 / (input as f64).sqrt();
                    let uniform = Uniform::new_inclusive(-k, k).expect("k > 0");
                    w.iter_mut().for_each(|v| *v = uniform.sample(&mut rng));
                    b.iter_mut().for_each(|v| *v = uniform.sample(&mut rng));
                }
                Dense::from_values(w, b, input, output, config.weight_norm, device)
            })
            .collect();
        let hashgrid = (config.encoding == SdfEncoding::Hashgrid).then(|| {
            HashGrid::new(
                &config.hashgrid,
                config.hashgrid.radius,
                seed.wrapping_add(0x4A5B),
                device,
            )
        });
        SdfNetwork {
            layers,
            hashgrid,
            skip_in: config.skip_in.clone(),
            octaves: config.multires,
            beta: config.beta,
        }
    }

    /// The layers, input to output.
    pub fn layers(&self) -> &[Dense] {
        &self.layers
    }

    /// Hidden layers whose input is concatenated with γ(x).
    pub fn skip_in(&self) -> &[usize] {
        &self.skip_in
    }

    /// The hash grid (`None` for the Fourier encoding).
    pub fn hashgrid(&self) -> Option<&HashGrid> {
        self.hashgrid.as_ref()
    }

    /// The network with the first `levels` levels of its hash grid active (unchanged without
    /// one).
    pub fn with_active_levels(mut self, levels: usize) -> Self {
        self.hashgrid = self.hashgrid.map(|g| g.with_active_levels(levels));
        self
    }

    /// The first layer's input: γ(x), or [x, φ(x)].
    fn encode(&self, x: Tensor<2>) -> Tensor<2> {
        match &self.hashgrid {
            None => positional_encoding(x, self.octaves),
            Some(grid) => {
                let features = grid.encode(x.clone(), false).features;
                Tensor::cat(vec![x, features], 1)
            }
        }
    }

    /// The first layer's input and its derivative by x at the rows of `parts`, in order. The
    /// grid encodes each part apart, so that a constant part (Eikonal points) skips the
    /// derivatives by x that a tracked one (x̂) needs ([`HashGrid::encode`]).
    fn encode_with_derivative(&self, parts: Vec<Tensor<2>>) -> (Tensor<2>, EncodingDerivative) {
        match &self.hashgrid {
            None => {
                let (value, derivative) =
                    positional_encoding_with_derivative(Tensor::cat(parts, 0), self.octaves);
                (value, EncodingDerivative::Fourier(derivative))
            }
            Some(grid) => {
                let mut features = Vec::with_capacity(parts.len());
                let mut jacobians: [Vec<Tensor<2>>; 3] = Default::default();
                for part in &parts {
                    let encoded = grid.encode(part.clone(), true);
                    features.push(encoded.features);
                    for (all, j) in jacobians
                        .iter_mut()
                        .zip(encoded.jacobian.expect("asked for"))
                    {
                        all.push(j);
                    }
                }
                (
                    Tensor::cat(vec![Tensor::cat(parts, 0), Tensor::cat(features, 0)], 1),
                    EncodingDerivative::Grid(jacobians.map(|j| Tensor::cat(j, 0))),
                )
            }
        }
    }

    /// Octaves of the positional encoding.
    pub fn octaves(&self) -> usize {
        self.octaves
    }

    /// Softplus sharpness β.
    pub fn beta(&self) -> f64 {
        self.beta
    }

    fn split(&self, out: Tensor<2>, gradient: Option<Tensor<2>>) -> SdfOutput {
        let [n, width] = out.dims();
        let feature = if width > 1 {
            out.clone().narrow(1, 1, width - 1)
        } else {
            Tensor::<2>::zeros([n, 0], &out.device())
        };
        SdfOutput {
            sdf: out.narrow(1, 0, 1),
            feature,
            gradient,
        }
    }

    /// f and z at N × 3 points.
    pub fn forward(&self, x: Tensor<2>) -> SdfOutput {
        let input = self.encode(x);
        let mut h = input.clone();
        let last = self.layers.len() - 1;
        for (l, layer) in self.layers.iter().enumerate() {
            if self.skip_in.contains(&l) {
                h = Tensor::cat(vec![h, input.clone()], 1).div_scalar(2f64.sqrt());
            }
            h = layer.forward(h);
            if l < last {
                h = softplus(h, self.beta);
            }
        }
        self.split(h, None)
    }

    /// Central differences of f at N × 3 points with step ε (Neuralangelo, Li et al. 2023):
    /// ∂f/∂xᵢ ≈ (f(x + ε eᵢ) − f(x − ε eᵢ)) / 2ε (eq. 8), from 6N evaluations of f, and at the
    /// first `laplacian_rows` points Δf ≈ Σᵢ (f(x + ε eᵢ) + f(x − ε eᵢ) − 2 f(x)) / ε² (the
    /// trace of the Hessian its curvature term takes, eq. 9) from one more each; differentiable
    /// with respect to the parameters and x.
    pub fn central_differences(
        &self,
        x: Tensor<2>,
        eps: f64,
        laplacian_rows: usize,
    ) -> CentralDifferences {
        // The callers' ε is a grid cell, 2r/N with r > 0 validated: never 0.
        assert!(
            eps > 0.0 && eps.is_finite(),
            "central differences need ε > 0, got {eps}"
        );
        let n = x.dims()[0];
        let rows = laplacian_rows.min(n);
        let device = x.device();
        let mut points: Vec<Tensor<2>> = (0..6)
            .map(|k| {
                let mut offset = [0.0f64; 3];
                offset[k / 2] = if k % 2 == 0 { eps } else { -eps };
                let offset =
                    Tensor::<2>::from_data(TensorData::new(offset.to_vec(), [1, 3]), &device);
                x.clone().add(offset)
            })
            .collect();
        if rows > 0 {
            points.push(x.narrow(0, 0, rows));
        }
        let f = self.forward(Tensor::cat(points, 0)).sdf;
        let shifted = |k: usize| f.clone().narrow(0, k * n, n);
        let columns: Vec<Tensor<2>> = (0..3)
            .map(|i| shifted(2 * i).sub(shifted(2 * i + 1)))
            .collect();
        let laplacian = (rows > 0).then(|| {
            let sum = (0..6)
                .map(|k| shifted(k).narrow(0, 0, rows))
                .reduce(|a, b| a.add(b))
                .expect("6 terms");
            let centre = f.clone().narrow(0, 6 * n, rows);
            sum.sub(centre.mul_scalar(6.0)).div_scalar(eps * eps)
        });
        CentralDifferences {
            gradient: Tensor::cat(columns, 1).div_scalar(2.0 * eps),
            laplacian,
        }
    }

    /// f, z and ∇ₓf, all differentiable with respect to the parameters and x.
    pub fn forward_with_gradient(&self, x: Tensor<2>) -> SdfOutput {
        self.forward_with_gradient_of_parts(vec![x])
    }

    /// [`Self::forward_with_gradient`] at the rows of `parts` (each N_k × 3), in order: the
    /// same values as at their concatenation, with each part's encoding apart.
    pub fn forward_with_gradient_of_parts(&self, parts: Vec<Tensor<2>>) -> SdfOutput {
        let (input, input_derivative) = self.encode_with_derivative(parts);
        let skip_scale = 2f64.sqrt();
        let weights: Vec<Tensor<2>> = self.layers.iter().map(Dense::weight).collect();
        let last = self.layers.len() - 1;
        // Forward, keeping σ(βu_l) of each hidden layer.
        let mut slopes = Vec::with_capacity(last);
        let mut h = input.clone();
        for (l, layer) in self.layers.iter().enumerate() {
            if self.skip_in.contains(&l) {
                h = Tensor::cat(vec![h, input.clone()], 1).div_scalar(skip_scale);
            }
            let u = layer.forward_with_weight(h, weights[l].clone());
            if l < last {
                h = softplus(u, self.beta);
                slopes.push(softplus_derivative_from_value(h.clone(), self.beta));
            } else {
                h = u;
            }
        }
        // Reverse: g = ∂f/∂(input of layer l), a 1 × d row (broadcast over the points) at the
        // output layer.
        let d_enc = input.dims()[1];
        let mut g = weights[last].clone().narrow(1, 0, 1).transpose();
        let mut g_encoding: Option<Tensor<2>> = None;
        let mut add_to_encoding = |part: Tensor<2>| {
            g_encoding = Some(match g_encoding.take() {
                None => part,
                Some(sum) => sum.add(part),
            });
        };
        for l in (0..=last).rev() {
            if self.skip_in.contains(&l) {
                let before = g.dims()[1] - d_enc;
                add_to_encoding(g.clone().narrow(1, before, d_enc).div_scalar(skip_scale));
                g = g.narrow(1, 0, before).div_scalar(skip_scale);
            }
            if l == 0 {
                break;
            }
            g = g
                .mul(slopes[l - 1].clone())
                .matmul(weights[l - 1].clone().transpose());
        }
        add_to_encoding(g);
        let g_encoding = g_encoding.expect("the first layer's input is the encoding");
        let gradient = input_derivative.pull_back(g_encoding);
        self.split(h, Some(gradient))
    }
}
