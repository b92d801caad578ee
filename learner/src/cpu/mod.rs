//! What every agent needs around burn's autodiff: the training device, gradients computed on
//! both cores, Adam fused with global gradient-norm clipping, the Huber loss, and soft target
//! updates.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::prelude::*;
use rayon::prelude::*;
use throng_shared::config::Backend;

use crate::batch::DeviceBatch;

/// Makes this thread and burn's worker threads (rayon's global pool, built here) treat
/// subnormal floats as zero. Adam's second moments of parameters whose gradients are (nearly)
/// always zero decay geometrically into the subnormal range, where every multiplication takes
/// about a hundred times longer on x86: in a real run Adam's `mul_scalar` was then 37 % of the
/// learner's time (BENCHMARKS.md, Learner). Call it before anything touches burn; results stay
/// a function of the seed (every thread flushes alike).
pub fn start_compute_threads() -> Result<(), rayon::ThreadPoolBuildError> {
    flush_subnormals_to_zero();
    rayon::ThreadPoolBuilder::new()
        .start_handler(|_| flush_subnormals_to_zero())
        .build_global()
}

/// Sets this thread's flush-to-zero and denormals-are-zero modes (x86-64: MXCSR bits 15 and 6;
/// aarch64: FPCR.FZ).
fn flush_subnormals_to_zero() {
    #[cfg(target_arch = "aarch64")]
    // SAFETY: mrs/msr read and write this thread's floating-point control register only.
    unsafe {
        let mut fpcr: u64;
        std::arch::asm!("mrs {}, fpcr", out(reg) fpcr, options(nomem, nostack));
        fpcr |= 1 << 24;
        std::arch::asm!("msr fpcr, {}", in(reg) fpcr, options(nomem, nostack));
    }
    #[cfg(target_arch = "x86_64")]
    {
        let mut csr: u32 = 0;
        // SAFETY: stmxcsr/ldmxcsr read and write this thread's SSE control register only.
        unsafe {
            std::arch::asm!("stmxcsr [{}]", in(reg) &mut csr, options(nostack));
            csr |= (1 << 15) | (1 << 6);
            std::arch::asm!("ldmxcsr [{}]", in(reg) &csr, options(nostack, readonly));
        }
    }
}

/// The training device: `backend` with autodiff.
pub fn training_device(backend: Backend) -> Device {
    throng_networks::network::device(backend).autodiff()
}

/// The gradients of a loss that sums over a batch, computed on the batch's pieces
/// ([`DeviceBatch::pieces`]) at once: one rayon task per piece, taken by whichever compute
/// thread is free, so that a core another process holds for a moment does not hold up the
/// update (with exactly one piece per core, the other core waits at the join). Returns the
/// pieces' gradients, which [`Adam::step`] adds. burn's own threading splits each operation
/// instead, and on layers this small waking the second thread for each of an update's hundreds
/// of operations costs more than it saves (BENCHMARKS.md, Learner); the pieces wake it once.
///
/// `loss(network, piece, start)` returns the share of the loss of `piece` (rows `start..` of
/// `batch`): its sum divided by the whole batch's size, so the shares add up to the loss. It
/// also returns whatever else the caller needs of the piece. Each piece runs on its own leaf
/// copy of `module` (the same parameter tensors, nothing copied), so burn records graphs that
/// do not share a node and can be differentiated side by side.
///
/// Returns the pieces' gradients, the loss, and the pieces' extras in batch order.
pub fn gradients_by_parts<M, R, F>(
    module: &M,
    batch: &DeviceBatch,
    loss: F,
) -> (Vec<GradientsParams>, f32, Vec<R>)
where
    M: Module + Sync,
    R: Send,
    F: Fn(&M, &DeviceBatch, usize) -> (Tensor<1>, R) + Sync,
{
    struct FreshLeaves;
    impl ModuleMapper for FreshLeaves {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let (id, tensor, mapper) = param.consume();
            Param::from_mapped_value(id, tensor.detach().require_grad(), mapper)
        }
    }
    let results: Vec<_> = batch
        .pieces()
        .par_iter()
        .with_max_len(1)
        .map(|(start, rows)| {
            let network = module.clone().map(&mut FreshLeaves);
            let (share, extra) = loss(&network, rows, *start);
            let value = share.clone().into_scalar::<f32>();
            (
                GradientsParams::from_grads(share.backward(), &network),
                value,
                extra,
            )
        })
        .collect();
    let mut grads = Vec::with_capacity(results.len());
    let mut extras = Vec::with_capacity(results.len());
    let mut total = 0.0;
    for (g, value, extra) in results {
        grads.push(g);
        total += value;
        extras.push(extra);
    }
    (grads, total, extras)
}

/// `f` on the batch's pieces at once, its `[rows, ·]` results joined in batch order: for what
/// needs no gradients, such as the targets. `f(piece, start)` sees rows `start..` of `batch`.
pub fn map_parts<F>(batch: &DeviceBatch, f: F) -> Tensor<2>
where
    F: Fn(&DeviceBatch, usize) -> Tensor<2> + Sync,
{
    let results: Vec<Tensor<2>> = batch
        .pieces()
        .par_iter()
        .with_max_len(1)
        .map(|(start, rows)| f(rows, *start))
        .collect();
    Tensor::cat(results, 0)
}

/// Adam's decay rates and ε (burn's and PyTorch's β, PyTorch's and the DQN literature's ε).
const BETA_1: f32 = 0.9;
const BETA_2: f32 = 0.999;
const EPSILON: f32 = 1e-8;

/// Parameters with fewer elements than this are stepped on one core (waking the other costs
/// more than it saves).
const SPLIT_MIN: usize = 16_384;

/// Adam (Kingma & Ba 2015, in burn's arithmetic: the same result to the last bit) fused with
/// what precedes it in every update: adding the batch pieces' gradients and clipping their sum
/// by its global norm, min(1, max_norm / ‖g‖) as PyTorch's `clip_grad_norm_` (burn's own
/// clipping is per tensor). burn's Adam makes 13 element-wise passes over the parameters, the
/// sum and the clipping 4 more, each allocating, all on the learner's main thread while the
/// compute threads wait (BENCHMARKS.md, Learner); this makes two, each split over both cores.
#[derive(Debug, Clone)]
pub struct Adam {
    learning_rate: f32,
    /// 0 = no clipping.
    max_norm: f64,
    /// Steps taken.
    time: u64,
    /// First and second moments of each parameter, in the module's visiting order (empty
    /// before the first step).
    moments: Vec<Moments>,
}

/// One parameter's moments (empty until its first gradient).
#[derive(Debug, Clone, Default, PartialEq)]
struct Moments {
    first: Vec<f32>,
    second: Vec<f32>,
}

/// What the saved state starts with, and its layout version.
const STATE_MAGIC: &[u8; 8] = b"ADAMv001";

impl Adam {
    /// Adam stepping by `learning_rate`, the gradient clipped to `max_norm` (0 = not clipped).
    pub fn new(learning_rate: f64, max_norm: f64) -> Self {
        Self {
            learning_rate: learning_rate as f32,
            max_norm,
            time: 0,
            moments: Vec::new(),
        }
    }

    /// One step of `module` along the sum of the pieces' gradients `grads`. Returns the stepped
    /// module and the gradient's global norm before clipping.
    pub fn step<M: Module>(&mut self, module: M, grads: Vec<GradientsParams>) -> (M, f64) {
        // Pass 1: g = g₁ + … + gₖ for each parameter, and ‖g‖².
        let mut sum = SumParts {
            grads,
            summed: Vec::new(),
            squares: 0.0,
        };
        module.visit(&mut sum);
        let norm = sum.squares.sqrt();
        let scale = if self.max_norm > 0.0 && norm > self.max_norm {
            (self.max_norm / norm) as f32
        } else {
            1.0
        };
        // Pass 2: the moments and the parameters.
        self.time += 1;
        let time = self.time.min(i32::MAX as u64) as i32;
        let bias_correction_2 = (1.0 - BETA_2.powi(time)).sqrt();
        let rule = Rule {
            scale,
            learning_rate: self.learning_rate,
            factor: bias_correction_2 / (1.0 - BETA_1.powi(time)),
            epsilon: EPSILON * bias_correction_2,
        };
        let module = module.map(&mut Step {
            rule,
            summed: sum.summed.into_iter(),
            moments: &mut self.moments,
            index: 0,
        });
        (module, norm)
    }

    /// The state (step count and moments) as bytes, a function of the state alone.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(
            24 + self
                .moments
                .iter()
                .map(|m| 8 + 8 * m.first.len())
                .sum::<usize>(),
        );
        out.extend_from_slice(STATE_MAGIC);
        out.extend_from_slice(&self.time.to_le_bytes());
        out.extend_from_slice(&(self.moments.len() as u64).to_le_bytes());
        for m in &self.moments {
            out.extend_from_slice(&(m.first.len() as u64).to_le_bytes());
            for x in m.first.iter().chain(&m.second) {
                out.extend_from_slice(&x.to_le_bytes());
            }
        }
        out
    }

    /// Restores the state of [`Adam::to_bytes`] for `module`. Refuses bytes that do not fit its
    /// parameters, or that hold a moment no Adam step can produce (not finite, a negative
    /// second moment).
    pub fn restore<M: Module>(&mut self, bytes: &[u8], module: &M) -> Result<(), String> {
        struct Sizes(Vec<usize>);
        impl ModuleVisitor for Sizes {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                self.0.push(param.shape().num_elements());
            }
        }
        let mut sizes = Sizes(Vec::new());
        module.visit(&mut sizes);
        /// The next `n` bytes of `rest`.
        fn take<'a>(rest: &mut &'a [u8], n: usize) -> Result<&'a [u8], String> {
            let (head, tail) = rest
                .split_at_checked(n)
                .ok_or("the Adam state is truncated")?;
            *rest = tail;
            Ok(head)
        }
        fn word(rest: &mut &[u8]) -> Result<u64, String> {
            let mut le = [0u8; 8];
            le.copy_from_slice(take(rest, 8)?);
            Ok(u64::from_le_bytes(le))
        }
        let mut rest = bytes
            .strip_prefix(STATE_MAGIC.as_slice())
            .ok_or("not an Adam state of this version")?;
        let time = word(&mut rest)?;
        let count = word(&mut rest)?;
        if count != 0 && count != sizes.0.len() as u64 {
            return Err(format!(
                "the Adam state has {count} parameters, the network {}",
                sizes.0.len()
            ));
        }
        let mut moments = Vec::with_capacity(sizes.0.len().min(count as usize));
        for (i, &size) in sizes.0.iter().take(count as usize).enumerate() {
            // 0: a parameter without a gradient yet.
            let len = word(&mut rest)?;
            if len != size as u64 && len != 0 {
                return Err(format!(
                    "parameter {i} has {size} elements, its Adam state {len}"
                ));
            }
            let floats: Vec<f32> = take(&mut rest, 8 * len as usize)?
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            let (first, second) = floats.split_at(len as usize);
            let possible = first.iter().all(|m| m.is_finite())
                && second.iter().all(|v| v.is_finite() && *v >= 0.0);
            if !possible {
                return Err(format!(
                    "parameter {i}'s Adam moments hold values no step can produce"
                ));
            }
            moments.push(Moments {
                first: first.to_vec(),
                second: second.to_vec(),
            });
        }
        if !rest.is_empty() {
            return Err(format!("{} bytes after the Adam state", rest.len()));
        }
        self.time = time;
        self.moments = moments;
        Ok(())
    }
}

/// Adds the other pieces' gradients of each parameter to the first's, in visiting order, and
/// sums the squares of the result.
struct SumParts {
    grads: Vec<GradientsParams>,
    /// Per parameter: g₁ + … + gₖ, or `None` when it got no gradient.
    summed: Vec<Option<TensorData>>,
    squares: f64,
}

impl ModuleVisitor for SumParts {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let mut parts = self
            .grads
            .iter_mut()
            .filter_map(|g| g.remove::<D>(param.id))
            .map(Tensor::into_data);
        let Some(mut sum) = parts.next() else {
            self.summed.push(None);
            return;
        };
        let others: Vec<TensorData> = parts.collect();
        let others: Vec<&[f32]> = others
            .iter()
            .map(|o| o.as_slice().expect("gradients are f32"))
            .collect();
        let values: &mut [f32] = sum.as_mut_slice().expect("gradients are f32");
        let mid = split_point(values.len());
        let (v1, v2) = values.split_at_mut(mid);
        let (s1, s2) = on_both_cores(
            mid,
            || add_and_square(v1, &others, 0),
            || add_and_square(v2, &others, mid),
        );
        self.squares += s1 + s2;
        self.summed.push(Some(sum));
    }
}

/// Where a parameter of `len` elements is split between the cores (at `len`: not split).
fn split_point(len: usize) -> usize {
    if len >= SPLIT_MIN { len / 2 } else { len }
}

/// `a` and `b` at once when `mid` (the first part's length) comes from a split parameter,
/// else one after the other (`b` then has nothing to do).
fn on_both_cores<A: Send, B: Send>(
    mid: usize,
    a: impl FnOnce() -> A + Send,
    b: impl FnOnce() -> B + Send,
) -> (A, B) {
    if 2 * mid >= SPLIT_MIN {
        rayon::join(a, b)
    } else {
        (a(), b())
    }
}

/// `values += others[i][offset..]` for every `i`, block by block so that each block of
/// `values` is added to while in cache; returns Σ values², summed in 8 lanes so that it
/// vectorises (the lanes are added in a fixed order: the same sum every run).
fn add_and_square(values: &mut [f32], others: &[&[f32]], offset: usize) -> f64 {
    const BLOCK: usize = 1024;
    let mut lanes = [0f64; 8];
    let mut tail = 0f64;
    for (b, block) in values.chunks_mut(BLOCK).enumerate() {
        let range = offset + b * BLOCK..offset + b * BLOCK + block.len();
        for other in others {
            for (v, o) in block.iter_mut().zip(&other[range.clone()]) {
                *v += o;
            }
        }
        let chunks = block.chunks_exact(8);
        tail += chunks
            .remainder()
            .iter()
            .map(|x| f64::from(*x).powi(2))
            .sum::<f64>();
        for chunk in chunks {
            for (lane, x) in lanes.iter_mut().zip(chunk) {
                *lane += f64::from(*x) * f64::from(*x);
            }
        }
    }
    lanes.iter().sum::<f64>() + tail
}

/// One step's constants.
#[derive(Clone, Copy)]
struct Rule {
    /// The clipping factor.
    scale: f32,
    learning_rate: f32,
    /// √(1 − β₂ᵗ) / (1 − β₁ᵗ).
    factor: f32,
    /// ε √(1 − β₂ᵗ).
    epsilon: f32,
}

impl Rule {
    /// Adam on one run of elements: the parameters, their summed gradients and their moments;
    /// burn's operations in burn's order, element by element.
    fn apply(self, params: &mut [f32], grads: &[f32], first: &mut [f32], second: &mut [f32]) {
        for (((p, g), m), v) in params.iter_mut().zip(grads).zip(first).zip(second) {
            let g = *g * self.scale;
            *m = *m * BETA_1 + g * (1.0 - BETA_1);
            *v = *v * BETA_2 + g * g * (1.0 - BETA_2);
            let step = *m * self.factor / (v.sqrt() + self.epsilon);
            *p -= step * self.learning_rate;
        }
    }
}

/// Steps each parameter that has a summed gradient, in visiting order.
struct Step<'a> {
    rule: Rule,
    summed: std::vec::IntoIter<Option<TensorData>>,
    moments: &'a mut Vec<Moments>,
    index: usize,
}

impl ModuleMapper for Step<'_> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let (id, tensor, mapper) = param.consume();
        let index = self.index;
        self.index += 1;
        let Some(Some(grad)) = self.summed.next() else {
            return Param::from_mapped_value(id, tensor, mapper);
        };
        let (autodiff, require_grad) = (tensor.is_autodiff(), tensor.is_require_grad());
        let inner = tensor.inner();
        let device = inner.device();
        let mut data = inner.into_data();
        let params: &mut [f32] = data.as_mut_slice().expect("parameters are f32");
        let grads: &[f32] = grad.as_slice().expect("gradients are f32");
        if self.moments.len() <= index {
            self.moments.resize_with(index + 1, Moments::default);
        }
        let Moments { first, second } = &mut self.moments[index];
        if first.len() != params.len() {
            // The first gradient of this parameter: both moments start at 0.
            *first = vec![0.0; params.len()];
            *second = vec![0.0; params.len()];
        }
        let mid = split_point(params.len());
        let (p1, p2) = params.split_at_mut(mid);
        let (g1, g2) = grads.split_at(mid);
        let (m1, m2) = first.split_at_mut(mid);
        let (v1, v2) = second.split_at_mut(mid);
        let rule = self.rule;
        on_both_cores(
            mid,
            || rule.apply(p1, g1, m1, v1),
            || rule.apply(p2, g2, m2, v2),
        );
        let mut stepped = Tensor::from_data(data, &device);
        if autodiff {
            stepped = Tensor::from_inner(stepped);
        }
        if require_grad {
            stepped = stepped.require_grad();
        }
        Param::from_mapped_value(id, stepped, mapper)
    }
}

/// The Huber loss of `td` with threshold `delta`, element-wise: ½x² for |x| ≤ δ, else
/// δ(|x| − ½δ).
pub fn huber(td: Tensor<2>, delta: f64) -> Tensor<2> {
    let abs = td.abs();
    let quadratic = abs.clone().clamp_max(delta);
    let linear = abs - quadratic.clone();
    quadratic.square().mul_scalar(0.5) + linear.mul_scalar(delta)
}

/// θ' ← τ θ + (1 − τ) θ' for every parameter of `target`, `online` visited in the same order.
/// Both must be networks of the same shape; `online` should be a plain (non-autodiff) copy.
pub fn soft_update<M: Module>(target: M, online: &M, tau: f64) -> M {
    struct Collect(Vec<Tensor<1>>);
    impl ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let t = param.val();
            let n = t.shape().num_elements();
            self.0.push(t.reshape([n]));
        }
    }
    struct Blend {
        online: std::vec::IntoIter<Tensor<1>>,
        tau: f64,
    }
    impl ModuleMapper for Blend {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let (id, target, mapper) = param.consume();
            let shape = target.shape();
            let Some(online) = self.online.next() else {
                unreachable!("soft_update of networks with different layouts")
            };
            let online: Tensor<D> = online.reshape(shape);
            let blended = online.mul_scalar(self.tau) + target.mul_scalar(1.0 - self.tau);
            Param::from_mapped_value(id, blended, mapper)
        }
    }
    let mut collect = Collect(Vec::new());
    online.visit(&mut collect);
    target.map(&mut Blend {
        online: collect.0.into_iter(),
        tau,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use throng_networks::network::{NetworkSpec, QNetwork, initialize};
    use throng_networks::weights::flatten;
    use throng_shared::config::Config;
    use throng_shared::seed::Rng;

    use crate::batch::tests::tiny_batch;
    use throng_networks::network::CriticNetwork;

    /// A critic whose dense layer (25 k weights) is split between the cores, and a batch.
    fn critic_and_batch() -> (CriticNetwork, DeviceBatch) {
        let config = Config::from_toml(
            "[run]\nalgorithm = \"ddpg\"\n[network]\nconv_channels = [4, 6]\nconv_kernels = [5, 3]\nconv_strides = [2, 2]\nhidden = [48]\n",
            "test",
        )
        .unwrap();
        let device = training_device(Backend::Flex);
        let critic = initialize(
            CriticNetwork::new(&NetworkSpec::critic(&config), &device),
            &mut Rng::new(11),
        );
        (critic, tiny_batch(&config, 16, 1.0, 12))
    }

    /// The pieces' gradients of Σ (Q(s, a) − R)².
    fn pieces(critic: &CriticNetwork, batch: &DeviceBatch) -> Vec<GradientsParams> {
        gradients_by_parts(critic, batch, |critic, piece, _| {
            let q = critic.forward(
                piece.scans.clone(),
                piece.state.clone(),
                piece.action.clone(),
            );
            ((q - piece.reward.clone()).square().sum(), ())
        })
        .0
    }

    /// g₁ + … + gₖ (added in that order, as [`Adam::step`] does), scaled by `factor`, as
    /// burn's optimiser takes it.
    fn summed(critic: &CriticNetwork, grads: Vec<GradientsParams>, factor: f64) -> GradientsParams {
        struct Add {
            grads: Vec<GradientsParams>,
            sum: GradientsParams,
            factor: f64,
        }
        impl ModuleVisitor for Add {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                let sum = self
                    .grads
                    .iter_mut()
                    .filter_map(|g| g.remove::<D>(param.id))
                    .reduce(|a, b| a + b);
                if let Some(sum) = sum {
                    self.sum.register(param.id, sum.mul_scalar(self.factor));
                }
            }
        }
        let mut add = Add {
            grads,
            sum: GradientsParams::new(),
            factor,
        };
        critic.visit(&mut add);
        add.sum
    }

    fn params(critic: &CriticNetwork) -> Vec<f32> {
        flatten(&critic.valid())
    }

    /// Every gradient of `grads`, flattened in the critic's visiting order.
    fn gradient_values(critic: &CriticNetwork, grads: &GradientsParams) -> Vec<f32> {
        struct Values<'a>(&'a GradientsParams, Vec<f32>);
        impl ModuleVisitor for Values<'_> {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                let g = self.0.get::<D>(param.id).unwrap().into_data();
                self.1.extend(g.iter::<f32>());
            }
        }
        let mut values = Values(grads, Vec::new());
        critic.visit(&mut values);
        values.1
    }

    #[test]
    fn the_pieces_cover_the_batch_and_their_gradients_add_up_to_the_whole_batchs() {
        let (critic, mut batch) = critic_and_batch();
        batch.parts = 1;
        let whole = gradient_values(&critic, &summed(&critic, pieces(&critic, &batch), 1.0));
        // 3 does not divide 16; 16 is one row per piece; 40 is more pieces than rows.
        for parts in [2, 3, 4, 16, 40] {
            batch.parts = parts;
            let cut = batch.pieces();
            assert_eq!(cut.len(), parts.min(16));
            let mut next = 0;
            for (start, piece) in &cut {
                assert_eq!(*start, next, "{parts} pieces");
                assert_eq!(piece.keys, batch.keys[next..next + piece.len()]);
                next += piece.len();
            }
            assert_eq!(next, 16);
            let grads = pieces(&critic, &batch);
            assert_eq!(grads.len(), parts.min(16));
            let sum = gradient_values(&critic, &summed(&critic, grads, 1.0));
            for (a, b) in sum.iter().zip(&whole) {
                assert!(
                    (a - b).abs() <= 1e-4 * (1.0 + b.abs()),
                    "{parts} pieces: {a} vs {b}"
                );
            }
        }
    }

    #[test]
    fn adam_steps_as_burns_adam_to_the_last_bit() {
        let (critic, batch) = critic_and_batch();
        let mut burn_adam = burn::optim::AdamConfig::new().with_epsilon(1e-8).init();
        let mut ours = Adam::new(1e-3, 0.0);
        let (mut a, mut b) = (critic.clone(), critic);
        for _ in 0..5 {
            let grads = summed(&b, pieces(&b, &batch), 1.0);
            b = burn_adam.step(1e-3, b, grads);
            a = ours.step(a.clone(), pieces(&a, &batch)).0;
            assert_eq!(params(&a), params(&b));
        }
    }

    #[test]
    fn the_gradient_is_clipped_by_its_global_norm() {
        let (critic, batch) = critic_and_batch();
        let grads = summed(&critic, pieces(&critic, &batch), 1.0);
        let norm = {
            struct Squares<'a>(&'a GradientsParams, f64);
            impl ModuleVisitor for Squares<'_> {
                fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                    let g = self.0.get::<D>(param.id).unwrap().into_data();
                    self.1 += g.iter::<f32>().map(|x| f64::from(x).powi(2)).sum::<f64>();
                }
            }
            let mut squares = Squares(&grads, 0.0);
            critic.visit(&mut squares);
            squares.1.sqrt()
        };
        // Clipped to half its norm: as burn's Adam on the gradient scaled by one half.
        let mut ours = Adam::new(1e-3, norm / 2.0);
        let (stepped, reported) = ours.step(critic.clone(), pieces(&critic, &batch));
        assert!(
            (reported - norm).abs() <= 1e-9 * norm,
            "{reported} vs {norm}"
        );
        let mut burn_adam = burn::optim::AdamConfig::new().with_epsilon(1e-8).init();
        let expected = burn_adam.step(
            1e-3,
            critic.clone(),
            summed(&critic, pieces(&critic, &batch), 0.5),
        );
        for (a, b) in params(&stepped).iter().zip(params(&expected)) {
            assert!((a - b).abs() <= 1e-6 * b.abs().max(1e-3), "{a} vs {b}");
        }
        // Above the norm nothing is clipped: a plain step.
        let mut unclipped = Adam::new(1e-3, 2.0 * norm);
        let mut plain = Adam::new(1e-3, 0.0);
        assert_eq!(
            params(&unclipped.step(critic.clone(), pieces(&critic, &batch)).0),
            params(&plain.step(critic.clone(), pieces(&critic, &batch)).0)
        );
    }

    #[test]
    fn a_restored_state_steps_exactly_as_the_saved_one() {
        let (critic, batch) = critic_and_batch();
        let mut adam = Adam::new(1e-3, 1.0);
        let mut critic = adam.step(critic.clone(), pieces(&critic, &batch)).0;
        critic = adam.step(critic.clone(), pieces(&critic, &batch)).0;
        let bytes = adam.to_bytes();
        let mut restored = Adam::new(1e-3, 1.0);
        restored.restore(&bytes, &critic).unwrap();
        assert_eq!(restored.to_bytes(), bytes);
        let a = adam.step(critic.clone(), pieces(&critic, &batch)).0;
        let b = restored.step(critic.clone(), pieces(&critic, &batch)).0;
        assert_eq!(params(&a), params(&b));
    }

    #[test]
    fn a_damaged_state_is_refused_with_a_reason() {
        let (critic, batch) = critic_and_batch();
        let mut adam = Adam::new(1e-3, 1.0);
        let critic = adam.step(critic.clone(), pieces(&critic, &batch)).0;
        let bytes = adam.to_bytes();
        let refused = |bytes: &[u8]| Adam::new(1e-3, 1.0).restore(bytes, &critic).unwrap_err();
        assert!(refused(&bytes[..bytes.len() - 3]).contains("truncated"));
        assert!(refused(&[&bytes[..], &[0]].concat()).contains("after"));
        assert!(refused(b"burnpack").contains("not an Adam state"));
        let mut wrong_count = bytes.clone();
        wrong_count[16] += 1;
        assert!(refused(&wrong_count).contains("parameters"));
        // The first parameter's first second moment (after magic, time, count, length and
        // its first moments), made negative, then NaN.
        let first_len = u64::from_le_bytes(bytes[24..32].try_into().unwrap()) as usize;
        let at = 32 + 4 * first_len;
        for bad in [-1.0f32, f32::NAN] {
            let mut damaged = bytes.clone();
            damaged[at..at + 4].copy_from_slice(&bad.to_le_bytes());
            assert!(refused(&damaged).contains("no step can produce"));
        }
        // A state for another network.
        let (other, _) = critic_and_batch();
        let small = Config::from_toml("[run]\nalgorithm = \"ddpg\"\n", "t").unwrap();
        let bigger = initialize(
            CriticNetwork::new(
                &NetworkSpec::critic(&small),
                &training_device(Backend::Flex),
            ),
            &mut Rng::new(1),
        );
        assert!(Adam::new(1e-3, 1.0).restore(&bytes, &other).is_ok());
        assert!(
            Adam::new(1e-3, 1.0)
                .restore(&bytes, &bigger)
                .unwrap_err()
                .contains("elements")
        );
    }

    #[test]
    fn a_soft_update_moves_every_parameter_by_tau_of_the_difference() {
        let config = Config::default();
        let device = Device::flex();
        let spec = NetworkSpec::q_network(&config);
        let online = initialize(QNetwork::new(&spec, &device), &mut Rng::new(1));
        let target = initialize(QNetwork::new(&spec, &device), &mut Rng::new(2));
        let (before, theta) = (flatten(&target), flatten(&online));
        let tau = 0.05;
        let after = flatten(&soft_update(target, &online, tau));
        assert_eq!(after.len(), before.len());
        for ((a, b), o) in after.iter().zip(&before).zip(&theta) {
            let expected = b + (tau as f32) * (o - b);
            assert!(
                (a - expected).abs() <= 1e-6 * (1.0 + expected.abs()),
                "{a} vs {expected}"
            );
        }
    }

    #[test]
    fn huber_is_quadratic_inside_and_linear_outside() {
        let device = Device::flex();
        let td = Tensor::<2>::from_data(
            TensorData::new(vec![0.5f32, -2.0, 3.0, 0.0], [4, 1]),
            &device,
        );
        let loss: Vec<f32> = huber(td, 1.0).into_data().iter::<f32>().collect();
        assert_eq!(loss, vec![0.125, 1.5, 2.5, 0.0]);
    }
}
