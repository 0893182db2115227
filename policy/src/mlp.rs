//! The deterministic actor as stable-baselines3 computes it, op for op:
//!
//! ```text
//! x = f32(clip((f64(obs) − mean) / sqrt(var + ε), −clip_obs, clip_obs))   VecNormalize.normalize_obs
//! y = layers(x)                                                           Linear / activation, f32
//! a = clip(y, low, high)                                     "clip"          PPO, A2C (DiagGaussian mode)
//! a = low + (0.5·(y + 1)·(high − low))                       "rescale"       TD3 (its net ends in tanh)
//! a = low + (0.5·(tanh(y) + 1)·(high − low))                 "tanh_rescale"  SAC (squashed Gaussian mode)
//! ```
//!
//! The normalization is computed in f64 exactly as NumPy does (same operations, correctly
//! rounded), so it is bit-identical; the output map is NumPy's float32 arithmetic, also
//! bit-identical. Only the layers differ from torch, in the order of the f32 additions of a dot
//! product and in the last bit of `tanh`: the actions agree to about 1e-6.

use crate::error::PolicyError;
use crate::kernel::{dense_dot, dense_gemm, Kernel};

/// An element-wise activation (torch's definitions).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Activation {
    /// tanh(x).
    Tanh,
    /// max(x, 0).
    Relu,
    /// x for x > 0, else slope·x.
    LeakyRelu {
        /// The negative slope.
        negative_slope: f32,
    },
    /// x for x > 0, else α·(eˣ − 1).
    Elu {
        /// α.
        alpha: f32,
    },
    /// clamp(x, min, max).
    Hardtanh {
        /// Lower bound.
        min: f32,
        /// Upper bound.
        max: f32,
    },
    /// 1 / (1 + e⁻ˣ).
    Sigmoid,
}

impl Activation {
    #[inline]
    fn apply(self, v: &mut [f32]) {
        match self {
            Self::Tanh => v.iter_mut().for_each(|x| *x = tanh(*x)),
            Self::Relu => v.iter_mut().for_each(|x| *x = if x.is_nan() || *x > 0.0 { *x } else { 0.0 }),
            Self::LeakyRelu { negative_slope } => {
                v.iter_mut().for_each(|x| *x = if *x > 0.0 { *x } else { *x * negative_slope })
            }
            Self::Elu { alpha } => {
                v.iter_mut().for_each(|x| *x = if *x > 0.0 { *x } else { alpha * x.exp_m1() })
            }
            Self::Hardtanh { min, max } => v.iter_mut().for_each(|x| *x = x.clamp(min, max)),
            Self::Sigmoid => v.iter_mut().for_each(|x| *x = 1.0 / (1.0 + (-*x).exp())),
        }
    }
}

/// tanh in f32 as a rational function (Eigen's `generic_fast_tanh_float`, the form torch's and
/// TensorFlow's CPU kernels use): within 5e-7 of the exact value everywhere (relative 5e-7 on [−1, 1]) (the test below checks
/// a dense grid against f64), branch-free apart from the clamp, so the compiler vectorizes it. libm's
/// scalar `tanhf` cost ~10 ns an element and dominated a 128-wide layer's time.
#[inline]
pub fn tanh(x: f32) -> f32 {
    // Beyond ±7.9 the rational function exceeds 1 in magnitude; tanh is ±1 in f32 there anyway.
    const CLAMP: f32 = 7.905_311;
    const A1: f32 = 4.893_524_6e-3;
    const A3: f32 = 6.372_619_3e-4;
    const A5: f32 = 1.485_722_4e-5;
    const A7: f32 = 5.122_297e-8;
    const A9: f32 = -8.604_672e-11;
    const A11: f32 = 2.000_188e-13;
    const A13: f32 = -2.760_768_5e-16;
    const B0: f32 = 4.893_525e-3;
    const B2: f32 = 2.268_434_6e-3;
    const B4: f32 = 1.185_347_1e-4;
    const B6: f32 = 1.198_258_4e-6;
    if x.is_nan() {
        return x;
    }
    let x = x.clamp(-CLAMP, CLAMP);
    let x2 = x * x;
    let mut p = x2 * A13 + A11;
    p = x2 * p + A9;
    p = x2 * p + A7;
    p = x2 * p + A5;
    p = x2 * p + A3;
    p = x2 * p + A1;
    p *= x;
    let mut q = x2 * B6 + B4;
    q = x2 * q + B2;
    q = x2 * q + B0;
    // Below 4e-4 the quotient's rounding is larger than tanh(x) − x (≈ x³/3): return x.
    if x.abs() < 4e-4 {
        x
    } else {
        p / q
    }
}

/// A dense layer y = x·Wᵀ + b.
#[derive(Clone, Debug, PartialEq)]
pub struct Linear {
    /// Input width.
    pub n_in: usize,
    /// Output width.
    pub n_out: usize,
    /// W, `n_out × n_in` row-major (torch's `nn.Linear.weight`).
    pub weight: Vec<f32>,
    /// b, `n_out` (empty: no bias).
    pub bias: Vec<f32>,
}

/// One step of the network.
#[derive(Clone, Debug, PartialEq)]
pub enum Layer {
    /// A dense layer.
    Linear(Linear),
    /// An element-wise activation.
    Activation(Activation),
}

/// VecNormalize's observation statistics.
#[derive(Clone, Debug, PartialEq)]
pub struct Normalizer {
    /// Running mean, per component.
    pub mean: Vec<f64>,
    /// sqrt(var + ε), per component (computed once, as NumPy computes it every call).
    pub std: Vec<f64>,
    /// clip_obs: the normalized observation is clipped to ±clip_obs.
    pub clip: f64,
}

impl Normalizer {
    /// From the running mean and variance, ε and clip_obs (unchecked; [`crate::format`] checks).
    pub fn new(mean: Vec<f64>, var: &[f64], epsilon: f64, clip: f64) -> Self {
        Self { mean, std: var.iter().map(|v| (v + epsilon).sqrt()).collect(), clip }
    }
}

/// How the last layer's output becomes the action (stable-baselines3's `predict` for a Box).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputMap {
    /// clip(y, low, high): no squashing (PPO, A2C).
    Clip,
    /// low + 0.5·(y + 1)·(high − low): the network already ends in tanh (TD3).
    Rescale,
    /// low + 0.5·(tanh(y) + 1)·(high − low): the squashed Gaussian's mode (SAC).
    TanhRescale,
}

impl OutputMap {
    /// The metadata name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Clip => "clip",
            Self::Rescale => "rescale",
            Self::TanhRescale => "tanh_rescale",
        }
    }
}

/// Scratch buffers for [`Mlp::act`]: two ping-pong activations of `rows × widest layer`. Reuse one
/// per caller (per thread) so that acting allocates nothing once it has grown to the largest batch.
#[derive(Clone, Debug, Default)]
pub struct Scratch {
    a: Vec<f32>,
    b: Vec<f32>,
}

/// A multilayer perceptron policy: normalization, layers, output map (see the [module docs](self)).
#[derive(Clone, Debug, PartialEq)]
pub struct Mlp {
    n_obs: usize,
    n_act: usize,
    widest: usize,
    normalizer: Option<Normalizer>,
    layers: Vec<Layer>,
    output: OutputMap,
    low: Vec<f32>,
    high: Vec<f32>,
}

impl Mlp {
    /// Assembles a network. `n_obs`: input width; the action width is `low.len()`. Shapes are
    /// checked (they are a programming error here: [`crate::format`] validates files with named
    /// errors before calling this).
    pub fn new(
        n_obs: usize,
        normalizer: Option<Normalizer>,
        layers: Vec<Layer>,
        output: OutputMap,
        low: Vec<f32>,
        high: Vec<f32>,
    ) -> Self {
        let mut width = n_obs;
        let mut widest = n_obs;
        for layer in &layers {
            if let Layer::Linear(l) = layer {
                assert_eq!(l.n_in, width, "layer input width");
                assert_eq!(l.weight.len(), l.n_in * l.n_out, "weight length");
                assert!(l.bias.is_empty() || l.bias.len() == l.n_out, "bias length");
                width = l.n_out;
                widest = widest.max(width);
            }
        }
        assert_eq!(width, low.len(), "output width");
        assert_eq!(low.len(), high.len(), "bounds");
        if let Some(n) = &normalizer {
            assert!(n.mean.len() == n_obs && n.std.len() == n_obs, "normalizer width");
        }
        Self { n_obs, n_act: low.len(), widest, normalizer, layers, output, low, high }
    }

    /// Observation width.
    pub fn n_obs(&self) -> usize {
        self.n_obs
    }

    /// Action width.
    pub fn n_act(&self) -> usize {
        self.n_act
    }

    /// The layers, in order.
    pub fn layers(&self) -> &[Layer] {
        &self.layers
    }

    /// The observation statistics, if the policy normalizes.
    pub fn normalizer(&self) -> Option<&Normalizer> {
        self.normalizer.as_ref()
    }

    /// The output map.
    pub fn output(&self) -> OutputMap {
        self.output
    }

    /// Number of multiply-adds per row (the dense layers).
    pub fn macs_per_row(&self) -> usize {
        self.layers.iter().map(|l| if let Layer::Linear(l) = l { l.n_in * l.n_out } else { 0 }).sum()
    }

    /// Scratch buffers sized for batches of up to `rows` rows.
    pub fn scratch(&self, rows: usize) -> Scratch {
        Scratch { a: vec![0.0; rows * self.widest], b: vec![0.0; rows * self.widest] }
    }

    /// Actions for a batch (`obs`: rows × n_obs, `actions`: rows × n_act, row-major) with
    /// [`Kernel::Auto`].
    pub fn act(&self, obs: &[f32], actions: &mut [f32], scratch: &mut Scratch) -> Result<(), PolicyError> {
        self.act_with(Kernel::Auto, obs, actions, scratch)
    }

    /// [`act`](Self::act) with the given kernel. Allocates only when `scratch` is smaller than the
    /// batch needs (it grows and stays grown).
    pub fn act_with(
        &self,
        kernel: Kernel,
        obs: &[f32],
        actions: &mut [f32],
        scratch: &mut Scratch,
    ) -> Result<(), PolicyError> {
        let rows = obs.len() / self.n_obs;
        if rows * self.n_obs != obs.len() {
            let expected = rows.max(1) * self.n_obs;
            return Err(PolicyError::Shape { name: "obs", expected, got: obs.len() });
        }
        if actions.len() != rows * self.n_act {
            return Err(PolicyError::Shape {
                name: "actions",
                expected: rows * self.n_act,
                got: actions.len(),
            });
        }
        let need = rows * self.widest;
        if scratch.a.len() < need {
            scratch.a.resize(need, 0.0);
            scratch.b.resize(need, 0.0);
        }
        let kernel = kernel.resolve(rows);
        let (mut cur, mut next) = (&mut scratch.a, &mut scratch.b);
        let mut width = self.n_obs;
        let x = &mut cur[..rows * width];
        match &self.normalizer {
            Some(n) => {
                for (xr, orow) in x.chunks_exact_mut(width).zip(obs.chunks_exact(width)) {
                    for i in 0..width {
                        let z = (f64::from(orow[i]) - n.mean[i]) / n.std[i];
                        xr[i] = z.clamp(-n.clip, n.clip) as f32;
                    }
                }
            }
            None => x.copy_from_slice(obs),
        }
        for layer in &self.layers {
            match layer {
                Layer::Linear(l) => {
                    let (x, y) = (&cur[..rows * l.n_in], &mut next[..rows * l.n_out]);
                    match kernel {
                        Kernel::Gemm => dense_gemm(x, &l.weight, &l.bias, l.n_in, l.n_out, y),
                        _ => dense_dot(x, &l.weight, &l.bias, l.n_in, l.n_out, y),
                    }
                    std::mem::swap(&mut cur, &mut next);
                    width = l.n_out;
                }
                Layer::Activation(act) => act.apply(&mut cur[..rows * width]),
            }
        }
        let y = &cur[..rows * width];
        for (ar, yr) in actions.chunks_exact_mut(self.n_act).zip(y.chunks_exact(self.n_act)) {
            for i in 0..self.n_act {
                let (lo, hi) = (self.low[i], self.high[i]);
                ar[i] = match self.output {
                    // np.clip: NaN stays NaN.
                    OutputMap::Clip => yr[i].max(lo).min(hi),
                    OutputMap::Rescale => lo + (0.5 * (yr[i] + 1.0) * (hi - lo)),
                    OutputMap::TanhRescale => lo + (0.5 * (tanh(yr[i]) + 1.0) * (hi - lo)),
                };
                if yr[i].is_nan() {
                    ar[i] = f32::NAN;
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn linear(n_in: usize, n_out: usize, scale: f32) -> Layer {
        Layer::Linear(Linear {
            n_in,
            n_out,
            weight: (0..n_in * n_out).map(|k| ((k % 7) as f32 - 3.0) * scale).collect(),
            bias: (0..n_out).map(|k| k as f32 * 0.01).collect(),
        })
    }

    #[test]
    fn tanh_is_within_5e_7_of_exact() {
        // Absolute error over [-10, 10] and relative error over |x| <= 1 (where tanh is small).
        let (mut abs, mut rel) = (0.0f64, 0.0f64);
        for k in -2_000_000..=2_000_000 {
            let x = k as f32 * 5e-6;
            let exact = f64::from(x).tanh();
            let err = (f64::from(tanh(x)) - exact).abs();
            abs = abs.max(err);
            if x != 0.0 && x.abs() <= 1.0 {
                rel = rel.max(err / exact.abs());
            }
        }
        assert!(abs < 5e-7, "max |tanh error| = {abs:e}");
        assert!(rel < 5e-7, "max relative tanh error on [-1, 1] = {rel:e}");
        assert_eq!(tanh(1e-5), 1e-5);
        assert_eq!((tanh(40.0), tanh(-40.0)), (1.0, -1.0));
        assert!(tanh(f32::NAN).is_nan());
        assert_eq!(tanh(f32::INFINITY), 1.0);
    }

    #[test]
    fn activations_follow_torch() {
        let x = [-2.0f32, -0.5, 0.0, 0.5, 2.0];
        let run = |a: Activation| {
            let mut v = x;
            a.apply(&mut v);
            v
        };
        assert_eq!(run(Activation::Relu), [0.0, 0.0, 0.0, 0.5, 2.0]);
        assert_eq!(run(Activation::LeakyRelu { negative_slope: 0.1 }), [-0.2, -0.05, 0.0, 0.5, 2.0]);
        assert_eq!(run(Activation::Hardtanh { min: -1.0, max: 1.0 }), [-1.0, -0.5, 0.0, 0.5, 1.0]);
        let elu = run(Activation::Elu { alpha: 1.0 });
        assert!((elu[0] - ((-2.0f32).exp() - 1.0)).abs() < 1e-7 && elu[4] == 2.0);
        let sig = run(Activation::Sigmoid);
        assert!((sig[2] - 0.5).abs() < 1e-7 && (sig[4] - 1.0 / (1.0 + (-2.0f32).exp())).abs() < 1e-7);
        let t = run(Activation::Tanh);
        assert!((t[4] - 2.0f32.tanh()).abs() < 1e-7);
        let mut nan = [f32::NAN];
        Activation::Relu.apply(&mut nan);
        assert!(nan[0].is_nan(), "relu keeps NaN, as torch does");
    }

    #[test]
    fn normalization_and_output_maps_are_numpys_arithmetic() {
        let mean = vec![0.5, -1.0];
        let var = [4.0, 0.25];
        let n = Normalizer::new(mean, &var, 1e-8, 3.0);
        // One identity-like layer so the output is the normalized input.
        let layers =
            vec![Layer::Linear(Linear { n_in: 2, n_out: 2, weight: vec![1.0, 0.0, 0.0, 1.0], bias: vec![] })];
        let mlp = Mlp::new(2, Some(n), layers.clone(), OutputMap::Clip, vec![-10.0; 2], vec![10.0; 2]);
        let mut a = [0.0f32; 4];
        mlp.act(&[2.5, 100.0, 0.5, -1.0], &mut a, &mut Scratch::default()).unwrap();
        let z0 = ((2.5f64 - 0.5) / (4.0f64 + 1e-8).sqrt()) as f32;
        assert_eq!(a, [z0, 3.0, 0.0, 0.0], "clip_obs = 3 clips the second component");

        let bounds = (vec![-1.0f32, 0.0], vec![1.0f32, 2.0]);
        let rescale =
            Mlp::new(2, None, layers.clone(), OutputMap::Rescale, bounds.0.clone(), bounds.1.clone());
        rescale.act(&[0.5, -0.5, 1.0, 1.0], &mut a, &mut Scratch::default()).unwrap();
        assert_eq!(a, [-1.0 + 0.5 * 1.5 * 2.0, 0.5 * 0.5 * 2.0, 1.0, 2.0]);
        let squash = Mlp::new(2, None, layers, OutputMap::TanhRescale, bounds.0, bounds.1);
        squash.act(&[0.3, 0.0, 30.0, -30.0], &mut a, &mut Scratch::default()).unwrap();
        assert_eq!(a[0], -1.0 + 0.5 * (tanh(0.3) + 1.0) * 2.0);
        assert_eq!(&a[1..], &[1.0, 1.0, 0.0]);
    }

    #[test]
    fn kernels_agree_and_shapes_are_checked() {
        let layers = vec![linear(26, 64, 0.05), Layer::Activation(Activation::Tanh), linear(64, 3, 0.1)];
        let mlp = Mlp::new(26, None, layers, OutputMap::Clip, vec![-1.0; 3], vec![1.0; 3]);
        let rows = 40;
        let obs: Vec<f32> = (0..rows * 26).map(|k| ((k * 37 % 101) as f32 / 50.0) - 1.0).collect();
        let (mut a, mut b) = (vec![0.0; rows * 3], vec![0.0; rows * 3]);
        let mut s = mlp.scratch(1);
        mlp.act_with(Kernel::Dot, &obs, &mut a, &mut s).unwrap();
        mlp.act_with(Kernel::Gemm, &obs, &mut b, &mut s).unwrap();
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-6, "{x} vs {y}");
        }
        // A row's action does not depend on the other rows (dot kernel).
        let mut one = [0.0; 3];
        mlp.act_with(Kernel::Dot, &obs[26 * 5..26 * 6], &mut one, &mut s).unwrap();
        assert_eq!(one, a[15..18]);
        let err = mlp.act(&obs[1..], &mut a, &mut s).unwrap_err();
        assert!(matches!(err, PolicyError::Shape { name: "obs", .. }), "{err}");
        let err = mlp.act(&obs, &mut a[1..], &mut s).unwrap_err();
        assert!(matches!(err, PolicyError::Shape { name: "actions", expected: 120, got: 119 }), "{err}");
        assert_eq!(mlp.macs_per_row(), 26 * 64 + 64 * 3);
    }
}
