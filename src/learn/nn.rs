//! A small fully connected network for the DQN of SPEC 10: dense layers with ReLU between them,
//! MSE and Huber losses, and Adam. Written for bit-identical results on every machine: plain
//! IEEE arithmetic in a fixed loop order, no FMA (Rust never fuses on its own), no runtime CPU
//! dispatch, no parallel reductions. Generic over the float type so the gradient checks can run
//! the same code in f64.

use serde::{Deserialize, Serialize};
use std::ops::{Add, Div, Mul, Neg, Sub};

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
{
    fn zero() -> Self;
    fn one() -> Self;
    fn from_f64(x: f64) -> Self;
    fn to_f64(self) -> f64;
    fn sqrt(self) -> Self;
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
}

/// The dot product in a fixed order: eight interleaved partial sums (element i goes to sum
/// i mod 8), added pairwise at the end. The order is part of the arithmetic, so the result is
/// the same on every machine; the eight independent sums let the compiler use SIMD without
/// reassociating anything.
#[inline]
fn dot<T: Real>(a: &[T], b: &[T]) -> T {
    let mut s = [T::zero(); 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for j in 0..8 {
            s[j] = s[j] + x[j] * y[j];
        }
    }
    for (j, (x, y)) in ra.iter().zip(rb).enumerate() {
        s[j] = s[j] + *x * *y;
    }
    ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]))
}

/// Four dot products of consecutive rows of `rows` (4 × x.len()) with `x`, each in exactly
/// [`dot`]'s order.
#[inline]
fn dot4<T: Real>(rows: &[T], x: &[T]) -> [T; 4] {
    let k = x.len();
    let (r0, r1, r2, r3) = (
        &rows[..k],
        &rows[k..2 * k],
        &rows[2 * k..3 * k],
        &rows[3 * k..4 * k],
    );
    let mut s = [[T::zero(); 8]; 4];
    let full = k / 8 * 8;
    let mut i = 0;
    while i < full {
        let xc = &x[i..i + 8];
        let (a, b, c, d) = (&r0[i..i + 8], &r1[i..i + 8], &r2[i..i + 8], &r3[i..i + 8]);
        for j in 0..8 {
            s[0][j] = s[0][j] + a[j] * xc[j];
            s[1][j] = s[1][j] + b[j] * xc[j];
            s[2][j] = s[2][j] + c[j] * xc[j];
            s[3][j] = s[3][j] + d[j] * xc[j];
        }
        i += 8;
    }
    for j in 0..k - full {
        s[0][j] = s[0][j] + r0[full + j] * x[full + j];
        s[1][j] = s[1][j] + r1[full + j] * x[full + j];
        s[2][j] = s[2][j] + r2[full + j] * x[full + j];
        s[3][j] = s[3][j] + r3[full + j] * x[full + j];
    }
    let fold = |s: &[T; 8]| ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]));
    [fold(&s[0]), fold(&s[1]), fold(&s[2]), fold(&s[3])]
}

/// One dense layer: y = W x + b, W row-major (out × in).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dense<T> {
    pub inputs: usize,
    pub outputs: usize,
    pub w: Vec<T>,
    pub b: Vec<T>,
}

/// A network: dense layers with ReLU after every layer but the last.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mlp<T> {
    pub layers: Vec<Dense<T>>,
}

/// What a forward pass keeps for the backward pass: every layer's input (batch × inputs).
#[derive(Debug, Clone)]
pub struct Trace<T> {
    pub batch: usize,
    inputs: Vec<Vec<T>>,
    /// The network's output (batch × outputs).
    pub output: Vec<T>,
}

/// Gradients, shaped like the layers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Grads<T> {
    pub w: Vec<Vec<T>>,
    pub b: Vec<Vec<T>>,
}

impl<T: Real> Mlp<T> {
    /// A network with layer sizes `sizes` (inputs first), weights from `init(fan_in)` (called in
    /// layer order, then row-major order), biases zero.
    pub fn new(sizes: &[usize], mut init: impl FnMut(usize) -> T) -> Mlp<T> {
        let layers = sizes
            .windows(2)
            .map(|io| Dense {
                inputs: io[0],
                outputs: io[1],
                w: (0..io[0] * io[1]).map(|_| init(io[0])).collect(),
                b: vec![T::zero(); io[1]],
            })
            .collect();
        Mlp { layers }
    }

    pub fn outputs(&self) -> usize {
        self.layers.last().map_or(0, |l| l.outputs)
    }

    /// Forward pass on `batch` rows of `x` (batch × inputs).
    pub fn forward(&self, x: &[T], batch: usize) -> Trace<T> {
        let mut inputs = Vec::with_capacity(self.layers.len());
        let mut cur = x.to_vec();
        let last = self.layers.len() - 1;
        for (li, l) in self.layers.iter().enumerate() {
            let mut out = vec![T::zero(); batch * l.outputs];
            let relu = |acc: T| {
                if li < last && acc < T::zero() {
                    T::zero()
                } else {
                    acc
                }
            };
            let k = l.inputs;
            for n in 0..batch {
                let xin = &cur[n * k..(n + 1) * k];
                let o_out = &mut out[n * l.outputs..(n + 1) * l.outputs];
                // Four outputs at a time share the loads of x; each dot is still summed in
                // `dot`'s order, so the blocking does not change a bit.
                let mut o = 0;
                while o + 4 <= l.outputs {
                    let d = dot4(&l.w[o * k..(o + 4) * k], xin);
                    for j in 0..4 {
                        o_out[o + j] = relu(l.b[o + j] + d[j]);
                    }
                    o += 4;
                }
                while o < l.outputs {
                    o_out[o] = relu(l.b[o] + dot(&l.w[o * k..(o + 1) * k], xin));
                    o += 1;
                }
            }
            inputs.push(cur);
            cur = out;
        }
        Trace {
            batch,
            inputs,
            output: cur,
        }
    }

    /// Backward pass: gradients of the loss with respect to every parameter, given the loss's
    /// gradient with respect to the output (batch × outputs).
    pub fn backward(&self, trace: &Trace<T>, d_output: &[T]) -> Grads<T> {
        let batch = trace.batch;
        let nl = self.layers.len();
        let mut gw: Vec<Vec<T>> = self
            .layers
            .iter()
            .map(|l| vec![T::zero(); l.w.len()])
            .collect();
        let mut gb: Vec<Vec<T>> = self
            .layers
            .iter()
            .map(|l| vec![T::zero(); l.b.len()])
            .collect();
        let mut delta = d_output.to_vec();
        for li in (0..nl).rev() {
            let l = &self.layers[li];
            let xin = &trace.inputs[li];
            let (ni, no) = (l.inputs, l.outputs);
            // Bias: sum over the batch in sample order.
            for n in 0..batch {
                for o in 0..no {
                    gb[li][o] = gb[li][o] + delta[n * no + o];
                }
            }
            // Weights: gw[o][i] += d[n][o] x[n][i] for n in order, every element on its own,
            // so the loops can go in any nest: blocks of eight inputs stay in registers while
            // the batch streams past.
            weight_grads(&mut gw[li], &delta, xin, batch, ni, no);
            if li > 0 {
                // The input of this layer is the ReLU output of the previous one:
                // prev[n][i] = sum over o in order of d[n][o] W[o][i], then masked by the ReLU.
                let mut prev = vec![T::zero(); batch * ni];
                input_grads(&mut prev, &delta, &l.w, batch, ni, no);
                for (p, x) in prev.iter_mut().zip(xin) {
                    if !(*x > T::zero()) {
                        *p = T::zero();
                    }
                }
                delta = prev;
            }
        }
        Grads { w: gw, b: gb }
    }
}

/// gw[o][i] += d[n][o] x[n][i], n ascending, for every (o, i) (see [`Mlp::backward`]).
/// Blocks of four outputs by eight inputs stay in registers while the batch streams past
/// (32 independent sums, so the adds do not wait on each other).
fn weight_grads<T: Real>(gw: &mut [T], d: &[T], x: &[T], batch: usize, ni: usize, no: usize) {
    let mut i0 = 0;
    while i0 < ni {
        let w = (ni - i0).min(8);
        let mut o = 0;
        while o < no {
            let q = (no - o).min(4);
            let mut acc = [[T::zero(); 8]; 4];
            for (r, a) in acc.iter_mut().enumerate().take(q) {
                a[..w].copy_from_slice(&gw[(o + r) * ni + i0..(o + r) * ni + i0 + w]);
            }
            if w == 8 && q == 4 {
                for n in 0..batch {
                    let k = &d[n * no + o..n * no + o + 4];
                    let xc = &x[n * ni + i0..n * ni + i0 + 8];
                    for j in 0..8 {
                        acc[0][j] = acc[0][j] + k[0] * xc[j];
                        acc[1][j] = acc[1][j] + k[1] * xc[j];
                        acc[2][j] = acc[2][j] + k[2] * xc[j];
                        acc[3][j] = acc[3][j] + k[3] * xc[j];
                    }
                }
            } else {
                for n in 0..batch {
                    for (r, a) in acc.iter_mut().enumerate().take(q) {
                        let k = d[n * no + o + r];
                        for j in 0..w {
                            a[j] = a[j] + k * x[n * ni + i0 + j];
                        }
                    }
                }
            }
            for (r, a) in acc.iter().enumerate().take(q) {
                gw[(o + r) * ni + i0..(o + r) * ni + i0 + w].copy_from_slice(&a[..w]);
            }
            o += q;
        }
        i0 += 8;
    }
}

/// prev[n][i] += d[n][o] W[o][i], o ascending, for every (n, i) (see [`Mlp::backward`]).
/// Blocks of four samples by eight inputs stay in registers while the outputs stream past.
fn input_grads<T: Real>(prev: &mut [T], d: &[T], wt: &[T], batch: usize, ni: usize, no: usize) {
    let mut i0 = 0;
    while i0 < ni {
        let w = (ni - i0).min(8);
        let mut n = 0;
        while n < batch {
            let q = (batch - n).min(4);
            let mut acc = [[T::zero(); 8]; 4];
            if w == 8 && q == 4 {
                for o in 0..no {
                    let wc = &wt[o * ni + i0..o * ni + i0 + 8];
                    let k = [
                        d[n * no + o],
                        d[(n + 1) * no + o],
                        d[(n + 2) * no + o],
                        d[(n + 3) * no + o],
                    ];
                    for j in 0..8 {
                        acc[0][j] = acc[0][j] + k[0] * wc[j];
                        acc[1][j] = acc[1][j] + k[1] * wc[j];
                        acc[2][j] = acc[2][j] + k[2] * wc[j];
                        acc[3][j] = acc[3][j] + k[3] * wc[j];
                    }
                }
            } else {
                for o in 0..no {
                    for (r, a) in acc.iter_mut().enumerate().take(q) {
                        let k = d[(n + r) * no + o];
                        for j in 0..w {
                            a[j] = a[j] + k * wt[o * ni + i0 + j];
                        }
                    }
                }
            }
            for (r, a) in acc.iter().enumerate().take(q) {
                prev[(n + r) * ni + i0..(n + r) * ni + i0 + w].copy_from_slice(&a[..w]);
            }
            n += q;
        }
        i0 += 8;
    }
}

/// Which loss (SPEC 10: MSE, Huber as an option).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Loss {
    Mse,
    /// Huber with threshold 1.
    Huber,
}

/// The mean loss over the selected outputs, and its gradient with respect to the whole output
/// (zero where nothing is selected). `selected[n]` is the output index of row n whose value is
/// regressed on `target[n]` (the DQN's chosen action).
pub fn loss_and_grad<T: Real>(
    loss: Loss,
    output: &[T],
    outputs: usize,
    selected: &[usize],
    target: &[T],
) -> (T, Vec<T>) {
    let batch = selected.len();
    let inv = T::one() / T::from_f64(batch as f64);
    let mut grad = vec![T::zero(); output.len()];
    let mut total = T::zero();
    let half = T::from_f64(0.5);
    for n in 0..batch {
        let k = n * outputs + selected[n];
        let d = output[k] - target[n];
        let (l, g) = match loss {
            Loss::Mse => (half * d * d, d),
            Loss::Huber => {
                if d.abs() <= T::one() {
                    (half * d * d, d)
                } else if d > T::zero() {
                    (d - half, T::one())
                } else {
                    (-d - half, -T::one())
                }
            }
        };
        total = total + l;
        grad[k] = g * inv;
    }
    (total * inv, grad)
}

/// Adam (Kingma and Ba), with bias correction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Adam<T> {
    pub lr: T,
    pub beta1: T,
    pub beta2: T,
    pub eps: T,
    pub t: u64,
    m: Grads<T>,
    v: Grads<T>,
    /// beta1^t and beta2^t, kept as products so no pow is needed.
    b1t: T,
    b2t: T,
}

impl<T: Real> Adam<T> {
    pub fn new(net: &Mlp<T>, lr: T) -> Adam<T> {
        let zeros = Grads {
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
        };
        Adam {
            lr,
            beta1: T::from_f64(0.9),
            beta2: T::from_f64(0.999),
            eps: T::from_f64(1e-8),
            t: 0,
            m: zeros.clone(),
            v: zeros,
            b1t: T::one(),
            b2t: T::one(),
        }
    }

    /// One step: θ -= lr m̂ / (sqrt(v̂) + eps).
    pub fn step(&mut self, net: &mut Mlp<T>, g: &Grads<T>) {
        self.t += 1;
        self.b1t = self.b1t * self.beta1;
        self.b2t = self.b2t * self.beta2;
        let c1 = T::one() - self.b1t;
        let c2 = T::one() - self.b2t;
        let (b1, b2) = (self.beta1, self.beta2);
        let update = |p: &mut [T], g: &[T], m: &mut [T], v: &mut [T]| {
            for i in 0..p.len() {
                m[i] = b1 * m[i] + (T::one() - b1) * g[i];
                v[i] = b2 * v[i] + (T::one() - b2) * g[i] * g[i];
                let mh = m[i] / c1;
                let vh = v[i] / c2;
                p[i] = p[i] - self.lr * mh / (vh.sqrt() + self.eps);
            }
        };
        for (li, l) in net.layers.iter_mut().enumerate() {
            update(&mut l.w, &g.w[li], &mut self.m.w[li], &mut self.v.w[li]);
            update(&mut l.b, &g.b[li], &mut self.m.b[li], &mut self.v.b[li]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::rng::Stream;

    fn net64(sizes: &[usize], seed: u64) -> Mlp<f64> {
        let mut rng = Stream::new(seed, 0, "net-init");
        let mut n = Mlp::new(sizes, |fan_in| {
            rng.uniform(-1.0, 1.0) / libm::sqrt(fan_in as f64)
        });
        for l in &mut n.layers {
            for b in &mut l.b {
                *b = rng.uniform(-0.1, 0.1);
            }
        }
        n
    }

    fn total_loss(
        net: &Mlp<f64>,
        loss: Loss,
        x: &[f64],
        batch: usize,
        sel: &[usize],
        target: &[f64],
    ) -> f64 {
        let t = net.forward(x, batch);
        loss_and_grad(loss, &t.output, net.outputs(), sel, target).0
    }

    #[test]
    fn gradients_match_finite_differences() {
        for (loss, seed) in [(Loss::Mse, 1), (Loss::Huber, 2)] {
            let sizes = [7, 9, 8, 5];
            let mut net = net64(&sizes, seed);
            let mut rng = Stream::new(seed, 1, "replay-memory");
            let batch = 6;
            let x: Vec<f64> = (0..batch * 7).map(|_| rng.uniform(-2.0, 2.0)).collect();
            let sel: Vec<usize> = (0..batch).map(|_| rng.below(5) as usize).collect();
            let target: Vec<f64> = (0..batch).map(|_| rng.uniform(-3.0, 3.0)).collect();
            let t = net.forward(&x, batch);
            let (_, d_out) = loss_and_grad(loss, &t.output, 5, &sel, &target);
            let g = net.backward(&t, &d_out);
            let h = 1e-6;
            let mut worst: f64 = 0.0;
            for li in 0..net.layers.len() {
                for k in 0..net.layers[li].w.len() {
                    let orig = net.layers[li].w[k];
                    net.layers[li].w[k] = orig + h;
                    let up = total_loss(&net, loss, &x, batch, &sel, &target);
                    net.layers[li].w[k] = orig - h;
                    let down = total_loss(&net, loss, &x, batch, &sel, &target);
                    net.layers[li].w[k] = orig;
                    let fd = (up - down) / (2.0 * h);
                    worst = worst.max((fd - g.w[li][k]).abs() / fd.abs().max(1e-3));
                }
                for k in 0..net.layers[li].b.len() {
                    let orig = net.layers[li].b[k];
                    net.layers[li].b[k] = orig + h;
                    let up = total_loss(&net, loss, &x, batch, &sel, &target);
                    net.layers[li].b[k] = orig - h;
                    let down = total_loss(&net, loss, &x, batch, &sel, &target);
                    net.layers[li].b[k] = orig;
                    let fd = (up - down) / (2.0 * h);
                    worst = worst.max((fd - g.b[li][k]).abs() / fd.abs().max(1e-3));
                }
            }
            assert!(
                worst < 1e-5,
                "{loss:?}: worst relative gradient error {worst:e}"
            );
        }
    }

    #[test]
    fn f32_gradients_agree_with_the_f64_reference() {
        let n64 = net64(&[30, 64, 64, 15], 3);
        let n32 = Mlp {
            layers: n64
                .layers
                .iter()
                .map(|l| Dense {
                    inputs: l.inputs,
                    outputs: l.outputs,
                    w: l.w.iter().map(|&v| v as f32).collect(),
                    b: l.b.iter().map(|&v| v as f32).collect(),
                })
                .collect(),
        };
        let mut rng = Stream::new(4, 0, "replay-memory");
        let batch = 16;
        let x: Vec<f64> = (0..batch * 30).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let sel: Vec<usize> = (0..batch).map(|_| rng.below(15) as usize).collect();
        let target: Vec<f64> = (0..batch).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let t64 = n64.forward(&x, batch);
        let g64 = n64.backward(
            &t64,
            &loss_and_grad(Loss::Mse, &t64.output, 15, &sel, &target).1,
        );
        let x32: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        let tg32: Vec<f32> = target.iter().map(|&v| v as f32).collect();
        let t32 = n32.forward(&x32, batch);
        let g32 = n32.backward(
            &t32,
            &loss_and_grad(Loss::Mse, &t32.output, 15, &sel, &tg32).1,
        );
        for li in 0..3 {
            for (a, b) in g64.w[li].iter().zip(&g32.w[li]) {
                assert!(
                    (a - f64::from(*b)).abs() < 1e-4 * a.abs().max(1e-2),
                    "{a} vs {b}"
                );
            }
        }
    }

    #[test]
    fn adam_step_matches_a_hand_computation() {
        // One parameter, gradient g: after step 1, m = 0.1 g, v = 0.001 g^2, m̂ = g, v̂ = g^2,
        // θ1 = θ0 - lr g / (|g| + eps). After step 2 with gradient g2, by hand below.
        let mut net: Mlp<f64> = Mlp {
            layers: vec![Dense {
                inputs: 1,
                outputs: 1,
                w: vec![0.5],
                b: vec![0.0],
            }],
        };
        let mut adam = Adam::new(&net, 0.01);
        let grads = |g: f64| Grads {
            w: vec![vec![g]],
            b: vec![vec![0.0]],
        };
        adam.step(&mut net, &grads(2.0));
        let want1 = 0.5 - 0.01 * 2.0 / (2.0 + 1e-8);
        assert!((net.layers[0].w[0] - want1).abs() < 1e-15);
        adam.step(&mut net, &grads(-1.0));
        let m = 0.9 * (0.1 * 2.0) + 0.1 * -1.0;
        let v = 0.999 * (0.001 * 4.0) + 0.001 * 1.0;
        let mh = m / (1.0 - 0.81);
        let vh = v / (1.0 - 0.999 * 0.999);
        let want2 = want1 - 0.01 * mh / (libm::sqrt(vh) + 1e-8);
        assert!(
            (net.layers[0].w[0] - want2).abs() < 1e-15,
            "{} vs {want2}",
            net.layers[0].w[0]
        );
        // A bias with zero gradient stays put.
        assert_eq!(net.layers[0].b[0], 0.0);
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
}

impl StepFixture {
    pub const BATCH: usize = 128;

    pub fn new(rng: &mut crate::core::rng::Stream) -> StepFixture {
        let net: Mlp<f32> = Mlp::new(&[30, 64, 64, 15], |f| {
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
            net,
            adam,
            x,
            selected,
            target,
        }
    }

    /// One gradient step: forward, loss, backward, Adam.
    pub fn step(&mut self, loss: Loss) {
        let t = self.net.forward(&self.x, Self::BATCH);
        let (_, d) = loss_and_grad(loss, &t.output, 15, &self.selected, &self.target);
        let g = self.net.backward(&t, &d);
        self.adam.step(&mut self.net, &g);
    }
}

#[cfg(test)]
mod pinned {
    use super::*;
    use crate::core::rng::Stream;

    /// FNV-1a of the f32 weights after ten Adam steps on fixed data. It pins the arithmetic
    /// order: if it changes, models trained before and after differ (bump the format).
    pub fn trained_hash() -> u64 {
        let mut rng = Stream::new(9, 0, "net-init");
        let mut fixture = StepFixture::new(&mut rng);
        for _ in 0..10 {
            fixture.step(Loss::Huber);
        }
        let net = fixture.net;
        let bytes: Vec<u8> = net
            .layers
            .iter()
            .flat_map(|l| l.w.iter().chain(&l.b))
            .flat_map(|v| v.to_bits().to_le_bytes())
            .collect();
        crate::config::fnv1a64(&bytes)
    }

    #[test]
    fn training_arithmetic_is_pinned() {
        assert_eq!(trained_hash(), PINNED, "the network's arithmetic changed");
    }

    const PINNED: u64 = 4_567_333_045_650_224_305;
}
