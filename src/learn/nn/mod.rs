//! A small fully connected network for the DQN of SPEC 10: dense layers with ReLU between them,
//! MSE and Huber losses, and Adam. Written for bit-identical results on every machine and every
//! instruction set: each output of every operation is one chain of correctly rounded fused
//! multiply-adds in a fixed order, and the vector lanes of the kernels hold different outputs,
//! never parts of one sum ([`kernels`] states the rule; [`isa`] picks the path at run time).
//! Generic over the float type so the gradient checks can run the same code in f64.
//!
//! # The arithmetic, operation by operation
//!
//! With `fma` a correctly rounded fused multiply-add and every sum over its index ascending:
//! - forward, layer with weights `W[k][o]`: `y[n][o] = relu(fma-chain over k of x[n][k] W[k][o],
//!   starting from b[o])` (no ReLU after the last layer; `relu(a) = if 0 > a { 0 } else { a }`);
//! - the loss's gradient is one value `g[n]` per row, at the selected output `sel[n]` (the DQN
//!   regresses one action's value per sample); for the last layer the weight gradient is the
//!   fma chain over the rows n with `sel[n] = o` of `g[n] x[n][k]`, from 0, its bias gradient the
//!   plain sum of those `g[n]`, and the gradient into its input `g[n] W[k][sel[n]]` (one product);
//! - a hidden layer with output gradient `d[n][o]` has the weight gradient chain over n of
//!   `x[n][k] d[n][o]` from 0, the bias gradient chain over n of `1 · d[n][o]` (a plain sum),
//!   and the input gradient chain over o of `d[n][o] W[k][o]` from 0;
//! - an input gradient is kept where the layer's input (a ReLU output) is > 0, else +0;
//! - Adam: see [`Adam::step`].
//!
//! This arithmetic (format version 2 of the model file) replaced an earlier one with eight
//! interleaved partial sums per dot product and no fma; the pinned hashes changed with it once.

pub mod isa;
pub mod kernels;

use serde::{Deserialize, Serialize};
use std::ops::{Add, Div, Mul, Neg, Sub};

use kernels::{AdamStep, Epilogue, Gemm, Init, Kernels};

mod optim;

pub use optim::*;

/// The float types the network runs in (f32 for training, f64 for reference checks).
pub trait Real:
    Copy
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + std::fmt::Debug
    + Kernels
{
    fn zero() -> Self;
    fn one() -> Self;
    fn from_f64(x: f64) -> Self;
    fn to_f64(self) -> f64;
    fn sqrt(self) -> Self;
    /// `self * a + b` with one rounding.
    fn mul_add(self, a: Self, b: Self) -> Self;
    /// `exp(self) - 1` (libm's, the same bits on every machine).
    fn expm1(self) -> Self;
    fn abs(self) -> Self {
        if self < Self::zero() { -self } else { self }
    }
}

impl Real for f32 {
    fn zero() -> Self {
        0.0
    }
    fn one() -> Self {
        1.0
    }
    fn from_f64(x: f64) -> Self {
        x as f32
    }
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    fn sqrt(self) -> Self {
        libm::sqrtf(self)
    }
    fn expm1(self) -> Self {
        libm::expm1f(self)
    }
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        libm::fmaf(self, a, b)
    }
}

impl Real for f64 {
    fn zero() -> Self {
        0.0
    }
    fn one() -> Self {
        1.0
    }
    fn from_f64(x: f64) -> Self {
        x
    }
    fn to_f64(self) -> f64 {
        self
    }
    fn sqrt(self) -> Self {
        libm::sqrt(self)
    }
    fn expm1(self) -> Self {
        libm::expm1(self)
    }
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        libm::fma(self, a, b)
    }
}

/// One dense layer: `y[o] = b[o] + sum over k of x[k] w[k * outputs + o]`. The weights are
/// stored input-major (the row of input k holds its weights to every output), the layout the
/// batch-major kernels read.
pub use crate::msg::Dense;

impl<T: Real> Dense<T> {
    /// The weight from input `k` to output `o`.
    pub fn weight(&self, k: usize, o: usize) -> T {
        self.w[k * self.outputs + o]
    }
}

/// A network: dense layers with ReLU after every layer but the last (a plain value of
/// [`crate::msg`]; its methods are here).
pub use crate::msg::Mlp;

/// What a forward pass keeps for the backward pass: every hidden layer's output (batch ×
/// outputs, after the ReLU) and the network's output. Reused between passes, so a training
/// step allocates nothing.
#[derive(Debug, Clone)]
pub struct Trace<T> {
    pub batch: usize,
    hidden: Vec<Vec<T>>,
    /// The network's output (batch × outputs).
    pub output: Vec<T>,
}

impl<T> Default for Trace<T> {
    fn default() -> Self {
        Trace {
            batch: 0,
            hidden: Vec::new(),
            output: Vec::new(),
        }
    }
}

/// Gradients, shaped like the layers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Grads<T> {
    pub w: Vec<Vec<T>>,
    pub b: Vec<Vec<T>>,
}

impl<T: Real> Grads<T> {
    fn zeros_like(net: &Mlp<T>) -> Grads<T> {
        Grads {
            w: net
                .layers
                .iter()
                .map(|l| vec![T::zero(); l.w.len()])
                .collect(),
            b: net
                .layers
                .iter()
                .map(|l| vec![T::zero(); l.b.len()])
                .collect(),
        }
    }
}

/// The backward pass's buffers (and its result, `grads`), reused between steps.
#[derive(Debug, Clone)]
pub struct Backprop<T> {
    pub grads: Grads<T>,
    /// A layer's weights output-major (for the input gradient).
    w_out_major: Vec<T>,
    /// The last layer's weight gradient, output-major.
    g_last: Vec<T>,
    delta: Vec<T>,
    next_delta: Vec<T>,
}

impl<T: Real> Backprop<T> {
    pub fn new(net: &Mlp<T>) -> Backprop<T> {
        Backprop {
            grads: Grads::zeros_like(net),
            w_out_major: Vec::new(),
            g_last: Vec::new(),
            delta: Vec::new(),
            next_delta: Vec::new(),
        }
    }
}

/// `dst[c][r] = src[r][c]` for a rows × cols `src`.
fn transpose<T: Copy>(src: &[T], rows: usize, cols: usize, dst: &mut Vec<T>) {
    dst.clear();
    dst.reserve(rows * cols);
    for c in 0..cols {
        dst.extend((0..rows).map(|r| src[r * cols + c]));
    }
}

impl<T: Real> Mlp<T> {
    /// A network with layer sizes `sizes` (inputs first), weights from `init(fan_in)` (called in
    /// layer order, then for each output its weights from every input in order), biases zero.
    pub fn new(sizes: &[usize], mut init: impl FnMut(usize) -> T) -> Mlp<T> {
        let layers = sizes
            .windows(2)
            .map(|io| {
                let (ni, no) = (io[0], io[1]);
                let mut w = vec![T::zero(); ni * no];
                for o in 0..no {
                    for k in 0..ni {
                        w[k * no + o] = init(ni);
                    }
                }
                Dense {
                    inputs: ni,
                    outputs: no,
                    w,
                    b: vec![T::zero(); no],
                }
            })
            .collect();
        Mlp { layers }
    }

    pub fn outputs(&self) -> usize {
        self.layers.last().map_or(0, |l| l.outputs)
    }

    /// Forward pass on `batch` rows of `x` (batch × inputs) into `trace`.
    pub fn forward_into(&self, x: &[T], batch: usize, trace: &mut Trace<T>) {
        let nl = self.layers.len();
        trace.batch = batch;
        trace.hidden.resize_with(nl.saturating_sub(1), Vec::new);
        for (li, l) in self.layers.iter().enumerate() {
            let (done, rest) = trace.hidden.split_at_mut(li.min(nl - 1));
            let input: &[T] = if li == 0 { x } else { &done[li - 1] };
            let last = li + 1 == nl;
            let out = if last {
                &mut trace.output
            } else {
                &mut rest[0]
            };
            out.resize(batch * l.outputs, T::zero());
            T::gemm(
                &Gemm {
                    rows: batch,
                    cols: l.outputs,
                    depth: l.inputs,
                    a: input,
                    a_row: l.inputs,
                    a_depth: 1,
                    b: &l.w,
                    ldb: l.outputs,
                    init: Init::Bias(&l.b),
                    epilogue: if last { Epilogue::None } else { Epilogue::Relu },
                },
                out,
            );
        }
    }

    /// Forward pass on `batch` rows of `x`, in a new trace.
    pub fn forward(&self, x: &[T], batch: usize) -> Trace<T> {
        let mut t = Trace::default();
        self.forward_into(x, batch, &mut t);
        t
    }

    /// Backward pass: the gradients of the loss with respect to every parameter into
    /// `bp.grads`, given the input `x` and the trace of the forward pass on it, and the loss's
    /// gradient `grad[n]` at output `selected[n]` of each row (zero at the other outputs).
    pub fn backward_into(
        &self,
        x: &[T],
        trace: &Trace<T>,
        selected: &[usize],
        grad: &[T],
        bp: &mut Backprop<T>,
    ) {
        let batch = trace.batch;
        assert_eq!(selected.len(), batch, "one selected output per row");
        let nl = self.layers.len();
        let input = |li: usize| -> &[T] { if li == 0 { x } else { &trace.hidden[li - 1] } };
        // The last layer: one gradient value per row.
        let li = nl - 1;
        let l = &self.layers[li];
        let (ni, no) = (l.inputs, l.outputs);
        let xin = input(li);
        bp.g_last.clear();
        bp.g_last.resize(no * ni, T::zero());
        T::axpy_rows(&mut bp.g_last, xin, ni, selected, grad);
        let gw = &mut bp.grads.w[li];
        gw.clear();
        for k in 0..ni {
            gw.extend((0..no).map(|o| bp.g_last[o * ni + k]));
        }
        let gb = &mut bp.grads.b[li];
        gb.iter_mut().for_each(|v| *v = T::zero());
        for (&o, &g) in selected.iter().zip(grad) {
            gb[o] = gb[o] + g;
        }
        if li > 0 {
            transpose(&l.w, ni, no, &mut bp.w_out_major);
            bp.delta.resize(batch * ni, T::zero());
            T::scale_rows(&mut bp.delta, &bp.w_out_major, xin, ni, selected, grad);
        }
        // The hidden layers: a full output gradient (batch × outputs) in `delta`.
        for li in (0..nl - 1).rev() {
            self.backward_hidden(li, input(li), batch, bp);
        }
    }

    /// One hidden layer's gradients from the output gradient in `bp.delta` (its input `xin`),
    /// and, below the first layer, the next layer down's output gradient in its place.
    fn backward_hidden(&self, li: usize, xin: &[T], batch: usize, bp: &mut Backprop<T>) {
        let l = &self.layers[li];
        let (ni, no) = (l.inputs, l.outputs);
        let d = &bp.delta;
        T::gemm(
            &Gemm {
                rows: ni,
                cols: no,
                depth: batch,
                a: xin,
                a_row: 1,
                a_depth: ni,
                b: d,
                ldb: no,
                init: Init::Zero,
                epilogue: Epilogue::None,
            },
            &mut bp.grads.w[li],
        );
        T::gemm(
            &Gemm {
                rows: 1,
                cols: no,
                depth: batch,
                a: &[T::one()],
                a_row: 0,
                a_depth: 0,
                b: d,
                ldb: no,
                init: Init::Zero,
                epilogue: Epilogue::None,
            },
            &mut bp.grads.b[li],
        );
        if li > 0 {
            transpose(&l.w, ni, no, &mut bp.w_out_major);
            bp.next_delta.resize(batch * ni, T::zero());
            T::gemm(
                &Gemm {
                    rows: batch,
                    cols: ni,
                    depth: no,
                    a: d,
                    a_row: no,
                    a_depth: 1,
                    b: &bp.w_out_major,
                    ldb: ni,
                    init: Init::Zero,
                    epilogue: Epilogue::KeepPositive(xin),
                },
                &mut bp.next_delta,
            );
            std::mem::swap(&mut bp.delta, &mut bp.next_delta);
        }
    }

    /// Backward pass into new buffers (see [`Mlp::backward_into`]).
    pub fn backward(&self, x: &[T], trace: &Trace<T>, selected: &[usize], grad: &[T]) -> Grads<T> {
        let mut bp = Backprop::new(self);
        self.backward_into(x, trace, selected, grad, &mut bp);
        bp.grads
    }
}

/// A fixed gradient-step problem: a 30-64-64-15 network at batch 128 with random inputs,
/// chosen actions and targets, all drawn from `rng`. `uwhunt bench` times its steps and a test
/// pins the weights it reaches.
pub struct StepFixture {
    pub net: Mlp<f32>,
    pub adam: Adam<f32>,
    pub x: Vec<f32>,
    pub selected: Vec<usize>,
    pub target: Vec<f32>,
    trace: Trace<f32>,
    bp: Backprop<f32>,
    grad: Vec<f32>,
}

impl StepFixture {
    pub const BATCH: usize = 128;
    pub const SIZES: [usize; 4] = [30, 64, 64, 15];

    pub fn new(rng: &mut crate::core::rng::Stream) -> StepFixture {
        let net: Mlp<f32> = Mlp::new(&Self::SIZES, |f| {
            rng.uniform(-1.0, 1.0) as f32 / (f as f32).sqrt()
        });
        let adam = Adam::new(&net, 2e-4f32);
        let x = (0..Self::BATCH * 30)
            .map(|_| rng.uniform(-1.0, 1.0) as f32)
            .collect();
        let selected = (0..Self::BATCH).map(|_| rng.below(15) as usize).collect();
        let target = (0..Self::BATCH)
            .map(|_| rng.uniform(-1.0, 1.0) as f32)
            .collect();
        StepFixture {
            bp: Backprop::new(&net),
            net,
            adam,
            x,
            selected,
            target,
            trace: Trace::default(),
            grad: Vec::new(),
        }
    }

    /// Multiply-adds of one step: the forward pass, the backward pass (the last layer's sparse
    /// gradient counted as it is computed) and none for Adam.
    pub fn macs_per_step() -> u64 {
        let s = Self::SIZES;
        let b = Self::BATCH as u64;
        let fwd: u64 = s.windows(2).map(|w| (w[0] * w[1]) as u64).sum::<u64>() * b;
        let n = s.len() - 1;
        let mut bwd = 0u64;
        for li in 0..n {
            let (ni, no) = (s[li] as u64, s[li + 1] as u64);
            if li + 1 == n {
                bwd += b * ni * if li > 0 { 2 } else { 1 };
            } else {
                bwd += b * ni * no + b * no + if li > 0 { b * ni * no } else { 0 };
            }
        }
        fwd + bwd
    }

    /// One gradient step: forward, loss, backward, Adam.
    pub fn step(&mut self, loss: Loss) {
        self.net.forward_into(&self.x, Self::BATCH, &mut self.trace);
        loss_and_grad_into(
            loss,
            &self.trace.output,
            15,
            &self.selected,
            &self.target,
            &mut self.grad,
        );
        self.net.backward_into(
            &self.x,
            &self.trace,
            &self.selected,
            &self.grad,
            &mut self.bp,
        );
        self.adam.step(&mut self.net, &self.bp.grads);
    }
}

#[cfg(test)]
pub(crate) mod tests;
