//! The loss (MSE, Huber) with its gradient, and Adam.

use super::*;

/// Which loss (SPEC 10: MSE, Huber as an option).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Loss {
    Mse,
    /// Huber with threshold 1.
    Huber,
}

/// The mean loss over the selected outputs, and into `grad` its gradient with respect to each
/// row's selected output (the gradient is zero at every other output). `selected[n]` is the
/// output index of row n whose value is regressed on `target[n]` (the DQN's chosen action).
pub fn loss_and_grad_into<T: Real>(
    loss: Loss,
    output: &[T],
    outputs: usize,
    selected: &[usize],
    target: &[T],
    grad: &mut Vec<T>,
) -> T {
    let batch = selected.len();
    let inv = T::one() / T::from_f64(batch as f64);
    grad.clear();
    let mut total = T::zero();
    let half = T::from_f64(0.5);
    for n in 0..batch {
        let d = output[n * outputs + selected[n]] - target[n];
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
        grad.push(g * inv);
    }
    total * inv
}

/// [`loss_and_grad_into`] into a new vector.
pub fn loss_and_grad<T: Real>(
    loss: Loss,
    output: &[T],
    outputs: usize,
    selected: &[usize],
    target: &[T],
) -> (T, Vec<T>) {
    let mut g = Vec::with_capacity(selected.len());
    let l = loss_and_grad_into(loss, output, outputs, selected, target, &mut g);
    (l, g)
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
        Adam {
            lr,
            beta1: T::from_f64(0.9),
            beta2: T::from_f64(0.999),
            eps: T::from_f64(1e-8),
            t: 0,
            m: Grads::zeros_like(net),
            v: Grads::zeros_like(net),
            b1t: T::one(),
            b2t: T::one(),
        }
    }

    /// One step: θ -= lr m̂ / (sqrt(v̂) + eps), in PyTorch's form. With c1 = 1 - beta1^t and
    /// c2 = 1 - beta2^t (running products), per parameter:
    /// `m = fma(beta1, m, (1 - beta1) g)`, `v = fma(beta2, v, ((1 - beta2) g) g)`,
    /// `θ = fma(-(lr / c1), m / fma(sqrt(v), 1 / sqrt(c2), eps), θ)`.
    pub fn step(&mut self, net: &mut Mlp<T>, g: &Grads<T>) {
        self.t += 1;
        self.b1t = self.b1t * self.beta1;
        self.b2t = self.b2t * self.beta2;
        let c1 = T::one() - self.b1t;
        let c2 = T::one() - self.b2t;
        let s = AdamStep {
            beta1: self.beta1,
            one_minus_beta1: T::one() - self.beta1,
            beta2: self.beta2,
            one_minus_beta2: T::one() - self.beta2,
            inv_sqrt_c2: T::one() / c2.sqrt(),
            eps: self.eps,
            neg_step: -(self.lr / c1),
        };
        for (li, l) in net.layers.iter_mut().enumerate() {
            T::adam(&mut l.w, &g.w[li], &mut self.m.w[li], &mut self.v.w[li], &s);
            T::adam(&mut l.b, &g.b[li], &mut self.m.b[li], &mut self.v.b[li], &s);
        }
    }
}

/// Polyak's update: every target weight moves `tau` of the way to the online one,
/// `t + tau (n - t)`, element by element (no fused multiply-add: the same bits on every
/// machine).
pub fn polyak<T: Real>(target: &mut Mlp<T>, net: &Mlp<T>, tau: T) {
    for (t, n) in target.layers.iter_mut().zip(&net.layers) {
        for (x, &y) in t.w.iter_mut().zip(&n.w).chain(t.b.iter_mut().zip(&n.b)) {
            *x = *x + tau * (y - *x);
        }
    }
}

/// A target network's update after a learning step: Polyak's by `tau` when above 0, else a
/// copy when `copy` (every `target_update_steps`-th step).
pub fn update_target<T: Real>(target: &mut Mlp<T>, net: &Mlp<T>, tau: T, copy: bool) {
    if tau > T::zero() {
        polyak(target, net, tau);
    } else if copy {
        target.clone_from(net);
    }
}
