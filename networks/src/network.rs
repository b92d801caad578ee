//! The networks, as burn modules: the learner trains them, the actors run them for inference.
//!
//! Every network starts with the same trunk: 1D convolutions over the laser beams with the
//! stacked scans as channels, flattened. The goal/velocity state joins the trunk's features
//! before the dense layers (and, for the DDPG critic, the action joins there too).
//!
//! A convolution here is written as `unfold` (im2col) followed by a `Linear` over each window,
//! channels last (`[batch, positions, channels]`). It computes exactly what `Conv1d` does (a
//! test checks it and its gradients against burn's `Conv1d`), but burn 0.22's flex backend has no
//! conv1d backward of its own and its generic fallback costs 6–7 forwards; unfold + one 2D
//! matmul trains several times faster on these small networks (docs/burn-notes.md).

use burn::module::{Module, ModuleMapper, Param, ParamId};
use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::{relu, tanh};
use burn::tensor::module::linear;

use throng_shared::config::{Algorithm, Backend, Config};
use throng_shared::seed::Rng;
use throng_shared::wire::{FRAMES, MAX_BEAMS, Observation, STATE_DIM};

/// The burn device of `backend` (CPU; no autodiff).
pub fn device(backend: Backend) -> Device {
    match backend {
        Backend::Flex => Device::flex(),
        // Deprecated in burn 0.22 in favour of flex; kept selectable for comparison.
        #[allow(deprecated)]
        Backend::Ndarray => Device::ndarray(),
    }
}

/// The shape of a network, derived from the configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct NetworkSpec {
    /// Beams per scan (the convolutions' input length).
    pub beams: usize,
    /// (output channels, kernel, stride) of each convolution.
    pub conv: Vec<(usize, usize, usize)>,
    /// Widths of the dense layers.
    pub hidden: Vec<usize>,
    /// Extra inputs joined with the state before the dense layers (the critic's action).
    pub extra_inputs: usize,
    /// Width of the output layer.
    pub outputs: usize,
    /// Value and advantage streams (DQN only).
    pub dueling: bool,
}

impl NetworkSpec {
    fn base(config: &Config, extra_inputs: usize, outputs: usize, dueling: bool) -> Self {
        let n = &config.network;
        Self {
            beams: config.laser.beams(),
            conv: n
                .conv_channels
                .iter()
                .zip(&n.conv_kernels)
                .zip(&n.conv_strides)
                .map(|((&c, &k), &s)| (c, k, s))
                .collect(),
            hidden: n.hidden.clone(),
            extra_inputs,
            outputs,
            dueling,
        }
    }

    /// The DQN network: one Q-value per discrete command.
    pub fn q_network(config: &Config) -> Self {
        Self::base(
            config,
            0,
            config.discrete_actions(),
            config.ablation.dueling,
        )
    }

    /// The DDPG/TD3 actor μ(s): one output per action component, in [-1, 1].
    pub fn policy(config: &Config) -> Self {
        Self::base(config, 0, config.continuous_action_dim(), false)
    }

    /// The DDPG critic Q(s, a).
    pub fn critic(config: &Config) -> Self {
        Self::base(config, config.continuous_action_dim(), 1, false)
    }

    /// The network the actors run: the Q-network for DQN, the policy for DDPG.
    pub fn acting(config: &Config) -> Self {
        match config.run.algorithm {
            Algorithm::Dqn => Self::q_network(config),
            Algorithm::Ddpg | Algorithm::Td3 => Self::policy(config),
        }
    }

    /// Length of the flattened trunk output.
    pub fn trunk_features(&self) -> usize {
        let mut length = self.beams;
        let mut channels = FRAMES;
        for &(c, k, s) in &self.conv {
            length = (length - k) / s + 1;
            channels = c;
        }
        length * channels
    }
}

/// One 1D convolution as unfold + `Linear`, followed by ReLU. Channels last.
#[derive(Module, Debug)]
pub struct ConvLayer {
    /// Weight `[in_channels * kernel, out_channels]`; row `c * kernel + j` holds what `Conv1d`
    /// keeps at `[.., c, j]`.
    pub linear: Linear,
    kernel: usize,
    stride: usize,
}

impl ConvLayer {
    fn new(
        in_channels: usize,
        out_channels: usize,
        kernel: usize,
        stride: usize,
        device: &Device,
    ) -> Self {
        Self {
            linear: LinearConfig::new(in_channels * kernel, out_channels).init(device),
            kernel,
            stride,
        }
    }

    /// `[batch, length, in_channels]` → `[batch, windows, out_channels]`.
    ///
    /// Each window is laid out tap-major (column j · in_channels + c), a contiguous run of the
    /// input, so building the windows copies runs rather than transposing each window; the
    /// weight keeps `Conv1d`'s order (row c · kernel + j) and its rows are reordered to match (a
    /// copy of the small weight, not of the data). The windows are multiplied as one
    /// `[batch · windows, kernel · in_channels]` matrix: left 3-dimensional, burn runs a separate
    /// small product per batch row, forward and backward.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let [batch, _, channels] = x.dims();
        let kernel = self.kernel;
        let windows: Tensor<4> = x.unfold(1, kernel, self.stride); // [B, W, C, k]
        let positions = windows.dims()[1];
        let columns = windows
            .swap_dims(2, 3)
            .reshape([batch * positions, kernel * channels]);
        let [_, outputs] = self.linear.weight.dims();
        let weight = self
            .linear
            .weight
            .val()
            .reshape([channels, kernel, outputs])
            .swap_dims(0, 1)
            .reshape([kernel * channels, outputs]);
        let bias = self.linear.bias.as_ref().map(Param::val);
        relu(linear(columns, weight, bias)).reshape([batch, positions, outputs])
    }
}

/// The convolutional trunk over the stacked scans.
#[derive(Module, Debug)]
pub struct Trunk {
    layers: Vec<ConvLayer>,
}

impl Trunk {
    fn new(spec: &NetworkSpec, device: &Device) -> Self {
        let mut channels = FRAMES;
        let layers = spec
            .conv
            .iter()
            .map(|&(c, k, s)| {
                let layer = ConvLayer::new(channels, c, k, s, device);
                channels = c;
                layer
            })
            .collect();
        Self { layers }
    }

    /// `[batch, beams, FRAMES]` → `[batch, features]`.
    pub fn forward(&self, scans: Tensor<3>) -> Tensor<2> {
        let mut x = scans;
        for layer in &self.layers {
            x = layer.forward(x);
        }
        let [batch, positions, channels] = x.dims();
        x.reshape([batch, positions * channels])
    }
}

/// Dense ReLU layers.
#[derive(Module, Debug)]
pub struct Dense {
    layers: Vec<Linear>,
}

impl Dense {
    fn new(inputs: usize, widths: &[usize], device: &Device) -> Self {
        let mut width = inputs;
        let layers = widths
            .iter()
            .map(|&w| {
                let layer = LinearConfig::new(width, w).init(device);
                width = w;
                layer
            })
            .collect();
        Self { layers }
    }

    fn forward(&self, mut x: Tensor<2>) -> Tensor<2> {
        for layer in &self.layers {
            x = relu(layer.forward(x));
        }
        x
    }
}

fn last_width(spec: &NetworkSpec) -> usize {
    spec.hidden
        .last()
        .copied()
        .unwrap_or(spec.trunk_features() + STATE_DIM + spec.extra_inputs)
}

/// The DQN network Q(s, ·), optionally with dueling heads: Q = V + A − mean(A).
#[derive(Module, Debug)]
pub struct QNetwork {
    trunk: Trunk,
    dense: Dense,
    advantage: Linear,
    value: Option<Linear>,
}

impl QNetwork {
    /// A freshly initialised network of shape `spec` (see [`initialize`] for seeding).
    pub fn new(spec: &NetworkSpec, device: &Device) -> Self {
        let width = last_width(spec);
        Self {
            trunk: Trunk::new(spec, device),
            dense: Dense::new(spec.trunk_features() + STATE_DIM, &spec.hidden, device),
            advantage: LinearConfig::new(width, spec.outputs).init(device),
            value: spec
                .dueling
                .then(|| LinearConfig::new(width, 1).init(device)),
        }
    }

    /// Scans `[batch, beams, FRAMES]` and state `[batch, STATE_DIM]` → Q-values `[batch, actions]`.
    pub fn forward(&self, scans: Tensor<3>, state: Tensor<2>) -> Tensor<2> {
        let features = Tensor::cat(vec![self.trunk.forward(scans), state], 1);
        let hidden = self.dense.forward(features);
        let advantage = self.advantage.forward(hidden.clone());
        match &self.value {
            None => advantage,
            Some(value) => {
                let mean = advantage.clone().mean_dim(1); // [B, 1]
                value.forward(hidden) + advantage - mean
            }
        }
    }
}

/// The DDPG actor μ(s): tanh outputs, in units of the robot's velocity limits.
#[derive(Module, Debug)]
pub struct PolicyNetwork {
    trunk: Trunk,
    dense: Dense,
    output: Linear,
}

impl PolicyNetwork {
    /// A freshly initialised network of shape `spec`.
    pub fn new(spec: &NetworkSpec, device: &Device) -> Self {
        Self {
            trunk: Trunk::new(spec, device),
            dense: Dense::new(spec.trunk_features() + STATE_DIM, &spec.hidden, device),
            output: LinearConfig::new(last_width(spec), spec.outputs).init(device),
        }
    }

    /// Scans and state → action `[batch, action_dim]`, already projected onto what the robot
    /// executes ([`project_actions`]): the critic scores exactly these actions.
    pub fn forward(&self, scans: Tensor<3>, state: Tensor<2>) -> Tensor<2> {
        self.forward_with_pre_activation(scans, state).0
    }

    /// [`Self::forward`], and the output layer's values before the tanh, `[batch, action_dim]`:
    /// where they are large the tanh is flat and the actor's gradient vanishes (the actor step
    /// penalises them, `actor_critic.pre_activation_weight`).
    pub fn forward_with_pre_activation(
        &self,
        scans: Tensor<3>,
        state: Tensor<2>,
    ) -> (Tensor<2>, Tensor<2>) {
        let features = Tensor::cat(vec![self.trunk.forward(scans), state], 1);
        let pre_activation = self.output.forward(self.dense.forward(features));
        (
            project_actions(tanh(pre_activation.clone())),
            pre_activation,
        )
    }

    /// Re-draws the output layer uniform in ±`bound` (Lillicrap et al.: 3e-3, so the first
    /// actions are near zero); `bound` 0 keeps it.
    pub fn with_small_output(mut self, rng: &mut Rng, bound: f64) -> Self {
        if bound > 0.0 {
            self.output = initialize_uniform(self.output, rng, bound);
        }
        self
    }
}

/// The one projection of a continuous action (units of the velocity limits) onto what the robot
/// executes: every component into [-1, 1], then the linear velocity (the first two components)
/// onto the unit disc, a / max(1, ‖a_xy‖), so |v| ≤ max_speed. μ's output, the actors' noisy
/// actions, the transitions they store and TD3's smoothed target actions all pass through it;
/// [`project_actions`] is the same on a batch of tensors.
pub fn project_action(action: &mut [f32]) {
    for a in action.iter_mut() {
        *a = a.clamp(-1.0, 1.0);
    }
    let norm = action.iter().take(2).map(|a| a * a).sum::<f32>().sqrt();
    // A projected action's norm can exceed 1 by rounding; leaving those alone makes the
    // projection idempotent, so an action projected twice is the same action.
    if norm > 1.0 + 4.0 * f32::EPSILON {
        for a in action.iter_mut().take(2) {
            *a /= norm;
        }
    }
}

/// [`project_action`] on every row of `[batch, action_dim]` (differentiable).
pub fn project_actions(actions: Tensor<2>) -> Tensor<2> {
    let [_, dim] = actions.dims();
    let actions = actions.clamp(-1.0, 1.0);
    let linear = actions.clone().narrow(1, 0, 2);
    // The small constant keeps the square root's gradient finite at a = 0.
    let norm = linear.clone().square().sum_dim(1).add_scalar(1e-12).sqrt();
    let linear = linear / norm.clamp_min(1.0);
    if dim > 2 {
        Tensor::cat(vec![linear, actions.narrow(1, 2, dim - 2)], 1)
    } else {
        linear
    }
}

/// The DDPG critic Q(s, a); the action joins the trunk's features and the state.
#[derive(Module, Debug)]
pub struct CriticNetwork {
    trunk: Trunk,
    dense: Dense,
    output: Linear,
}

impl CriticNetwork {
    /// A freshly initialised network of shape `spec`.
    pub fn new(spec: &NetworkSpec, device: &Device) -> Self {
        let inputs = spec.trunk_features() + STATE_DIM + spec.extra_inputs;
        Self {
            trunk: Trunk::new(spec, device),
            dense: Dense::new(inputs, &spec.hidden, device),
            output: LinearConfig::new(last_width(spec), 1).init(device),
        }
    }

    /// Scans, state and action `[batch, action_dim]` → Q `[batch, 1]`.
    pub fn forward(&self, scans: Tensor<3>, state: Tensor<2>, action: Tensor<2>) -> Tensor<2> {
        let features = Tensor::cat(vec![self.trunk.forward(scans), state, action], 1);
        self.output.forward(self.dense.forward(features))
    }

    /// Re-draws the output layer uniform in ±`bound` (the first Q values near 0); `bound` 0
    /// keeps it.
    pub fn with_small_output(mut self, rng: &mut Rng, bound: f64) -> Self {
        if bound > 0.0 {
            self.output = initialize_uniform(self.output, rng, bound);
        }
        self
    }
}

/// Re-initialises every parameter from `rng`, the way PyTorch initialises `Linear`: weights and
/// biases uniform in ±1/√fan_in. burn's own initialisers draw from a backend-global generator;
/// this keeps initialisation a pure function of the run seed.
pub fn initialize<M: Module>(module: M, rng: &mut Rng) -> M {
    module.map(&mut Initializer {
        rng,
        fan_in: 1,
        bound: None,
    })
}

/// Re-initialises every parameter of `module` uniform in ±`bound`, from `rng`.
pub fn initialize_uniform<M: Module>(module: M, rng: &mut Rng, bound: f64) -> M {
    module.map(&mut Initializer {
        rng,
        fan_in: 1,
        bound: Some(bound),
    })
}

/// Draws every parameter uniform in ±`bound`, or ±1/√fan_in when there is no fixed bound.
struct Initializer<'a> {
    rng: &'a mut Rng,
    fan_in: usize,
    bound: Option<f64>,
}

impl ModuleMapper for Initializer<'_> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        // burn draws parameter ids from the OS; seeded ones keep checkpoints (the optimiser
        // state is keyed by them) a function of the seed.
        let (_, tensor, mapper) = param.consume();
        let id = ParamId::from(self.rng.next_u64());
        let shape = tensor.shape();
        let dims = shape.dims::<D>();
        if D >= 2 {
            // Linear weights are [fan_in, fan_out]; the bias that follows shares fan_in.
            self.fan_in = dims[0];
        }
        let bound = self
            .bound
            .unwrap_or_else(|| 1.0 / (self.fan_in.max(1) as f64).sqrt());
        let values: Vec<f32> = (0..shape.num_elements())
            .map(|_| self.rng.range(-bound, bound) as f32)
            .collect();
        let require_grad = tensor.is_require_grad();
        let mut fresh = Tensor::<D>::from_data(TensorData::new(values, shape), &tensor.device());
        if require_grad {
            fresh = fresh.require_grad();
        }
        Param::from_mapped_value(id, fresh, mapper)
    }
}

/// A batch of observations laid out as the networks' inputs (host memory, reused).
#[derive(Debug, Clone)]
pub struct ObservationBatch {
    beams: usize,
    range_scale: f32,
    /// `[len, beams, FRAMES]`, ranges divided by the maximum range.
    pub scans: Vec<f32>,
    /// `[len, STATE_DIM]`.
    pub state: Vec<f32>,
    len: usize,
}

impl ObservationBatch {
    /// An empty batch for scans of `beams` beams with maximum range `max_range` metres.
    pub fn new(beams: usize, max_range: f64) -> Self {
        assert!(beams <= MAX_BEAMS, "validated by Config::validate");
        Self {
            beams,
            range_scale: (1.0 / (max_range * 1000.0)) as f32,
            scans: Vec::new(),
            state: Vec::new(),
            len: 0,
        }
    }

    /// The batch for the configured laser.
    pub fn for_config(config: &Config) -> Self {
        Self::new(config.laser.beams(), config.laser.max_range)
    }

    /// Empties the batch, keeping its memory.
    pub fn clear(&mut self) {
        self.scans.clear();
        self.state.clear();
        self.len = 0;
    }

    /// Observations in the batch.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Appends one observation.
    pub fn push(&mut self, obs: &Observation) {
        for beam in 0..self.beams {
            for frame in &obs.scans {
                self.scans.push(f32::from(frame[beam]) * self.range_scale);
            }
        }
        self.state.extend_from_slice(&obs.state);
        self.len += 1;
    }

    /// The batch as tensors on `device`: scans `[len, beams, FRAMES]`, state `[len, STATE_DIM]`.
    pub fn to_tensors(&self, device: &Device) -> (Tensor<3>, Tensor<2>) {
        let scans = TensorData::new(self.scans.clone(), [self.len, self.beams, FRAMES]);
        let state = TensorData::new(self.state.clone(), [self.len, STATE_DIM]);
        (
            Tensor::from_data(scans, device),
            Tensor::from_data(state, device),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::conv::Conv1dConfig;

    fn small_config() -> Config {
        Config::from_toml(
            "[laser]\nfov_deg = 90.0\n[network]\nconv_channels = [4, 6]\nconv_kernels = [5, 3]\nconv_strides = [2, 2]\nhidden = [16]\n",
            "test",
        )
        .unwrap()
    }

    fn values(t: Tensor<3>) -> Vec<f32> {
        t.into_data().try_to_vec::<f32>().unwrap()
    }

    fn assert_close(a: &[f32], b: &[f32]) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() < 1e-4 * (1.0 + y.abs()), "{x} vs {y}");
        }
    }

    #[test]
    fn conv_layer_computes_and_differentiates_what_conv1d_does() {
        let device = Device::flex().autodiff();
        let (batch, cin, cout, length, k, s) = (3, 3, 5, 41, 5, 2);
        let layer = initialize(ConvLayer::new(cin, cout, k, s, &device), &mut Rng::new(1));
        // Copy the layer's weights into a Conv1d: conv[o, c, j] = linear[c * k + j, o].
        let weight = layer
            .linear
            .weight
            .val()
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let bias = layer.linear.bias.as_ref().unwrap().val();
        let conv_index = |o: usize, c: usize, j: usize| (o * cin + c) * k + j;
        let mut conv_weight = vec![0.0f32; cout * cin * k];
        for o in 0..cout {
            for c in 0..cin {
                for j in 0..k {
                    conv_weight[conv_index(o, c, j)] = weight[(c * k + j) * cout + o];
                }
            }
        }
        let mut conv = Conv1dConfig::new(cin, cout, k).with_stride(s).init(&device);
        conv.weight = Param::from_tensor(Tensor::from_data(
            TensorData::new(conv_weight, [cout, cin, k]),
            &device,
        ));
        conv.bias = Some(Param::from_tensor(bias.detach().require_grad()));
        let mut rng = Rng::new(2);
        let mut random =
            |n: usize| -> Vec<f32> { (0..n).map(|_| rng.range(-1.0, 1.0) as f32).collect() };
        let input = random(batch * length * cin);
        let windows = (length - k) / s + 1;
        let upstream = Tensor::<3>::from_data(
            TensorData::new(random(batch * windows * cout), [batch, windows, cout]),
            &device,
        );
        // Ours is channels last [B, L, C]; Conv1d's is channels first [B, C, L].
        let x_ours = Tensor::<3>::from_data(
            TensorData::new(input.clone(), [batch, length, cin]),
            &device,
        )
        .require_grad();
        let x_theirs = x_ours.clone().detach().require_grad();
        let ours = layer.forward(x_ours.clone());
        let theirs = relu(conv.forward(x_theirs.clone().swap_dims(1, 2))).swap_dims(1, 2);
        assert_eq!(ours.dims(), theirs.dims());
        assert_close(&values(ours.clone()), &values(theirs.clone()));

        // The gradients of Σ upstream · output, for the input, the weights and the bias.
        let g_ours = (ours * upstream.clone()).sum().backward();
        let g_theirs = (theirs * upstream).sum().backward();
        let grad = |t: &Tensor<3>, g| values(t.grad(g).unwrap());
        assert_close(&grad(&x_ours, &g_ours), &grad(&x_theirs, &g_theirs));
        let w_ours = layer.linear.weight.val().grad(&g_ours).unwrap();
        let w_ours = w_ours.into_data().try_to_vec::<f32>().unwrap();
        let w_theirs = values(conv.weight.val().grad(&g_theirs).unwrap());
        for o in 0..cout {
            for c in 0..cin {
                for j in 0..k {
                    let (x, y) = (
                        w_ours[(c * k + j) * cout + o],
                        w_theirs[conv_index(o, c, j)],
                    );
                    assert!((x - y).abs() < 1e-4 * (1.0 + y.abs()), "{x} vs {y}");
                }
            }
        }
        let b_ours = layer
            .linear
            .bias
            .as_ref()
            .unwrap()
            .val()
            .grad(&g_ours)
            .unwrap();
        let b_theirs = conv.bias.as_ref().unwrap().val().grad(&g_theirs).unwrap();
        assert_close(
            &b_ours.into_data().try_to_vec::<f32>().unwrap(),
            &b_theirs.into_data().try_to_vec::<f32>().unwrap(),
        );
    }

    #[test]
    fn networks_have_the_documented_shapes() {
        let config = small_config();
        let device = Device::flex();
        let spec = NetworkSpec::q_network(&config);
        assert_eq!(spec.beams, 90);
        // 90 → (90 - 5) / 2 + 1 = 43 → (43 - 3) / 2 + 1 = 21 positions of 6 channels.
        assert_eq!(spec.trunk_features(), 126);
        let q = QNetwork::new(&spec, &device);
        let mut batch = ObservationBatch::for_config(&config);
        let obs = Observation {
            scans: [[5000; MAX_BEAMS]; FRAMES],
            scan_ids: [0; FRAMES],
            state: [0.5; STATE_DIM],
        };
        batch.push(&obs);
        batch.push(&obs);
        let (scans, state) = batch.to_tensors(&device);
        assert_eq!(q.forward(scans.clone(), state.clone()).dims(), [2, 17]);
        let policy = PolicyNetwork::new(&NetworkSpec::policy(&config), &device);
        let action = policy.forward(scans.clone(), state.clone());
        assert_eq!(action.dims(), [2, 2]);
        let critic = CriticNetwork::new(&NetworkSpec::critic(&config), &device);
        assert_eq!(critic.forward(scans, state, action).dims(), [2, 1]);
    }

    #[test]
    fn flex_and_ndarray_give_the_same_forward_output() {
        let config = Config::default();
        let spec = NetworkSpec::q_network(&config);
        let flex = initialize(QNetwork::new(&spec, &Device::flex()), &mut Rng::new(8));
        let values = crate::weights::flatten(&flex);
        let nd_device = device(Backend::Ndarray);
        let nd = crate::weights::unflatten(QNetwork::new(&spec, &nd_device), &values).unwrap();
        let mut batch = ObservationBatch::for_config(&config);
        let mut rng = Rng::new(9);
        for _ in 0..8 {
            let mut obs = Observation::ZERO;
            for frame in &mut obs.scans {
                for r in frame.iter_mut() {
                    *r = rng.below(10_001) as u16;
                }
            }
            for s in &mut obs.state {
                *s = rng.range(-1.0, 1.0) as f32;
            }
            batch.push(&obs);
        }
        let (s1, t1) = batch.to_tensors(&Device::flex());
        let (s2, t2) = batch.to_tensors(&nd_device);
        let a: Vec<f32> = flex.forward(s1, t1).into_data().iter::<f32>().collect();
        let b: Vec<f32> = nd.forward(s2, t2).into_data().iter::<f32>().collect();
        assert_eq!(a.len(), 8 * 17);
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-4, "flex {x} vs ndarray {y}");
        }
    }

    #[test]
    fn the_tensor_projection_is_the_slice_projection() {
        let mut rng = Rng::new(11);
        let rows: Vec<[f32; 3]> = (0..200)
            .map(|_| {
                [
                    rng.range(-1.6, 1.6) as f32,
                    rng.range(-1.6, 1.6) as f32,
                    rng.range(-1.6, 1.6) as f32,
                ]
            })
            .collect();
        for dim in [2usize, 3] {
            let input: Vec<f32> = rows.iter().flat_map(|r| r[..dim].to_vec()).collect();
            let projected: Vec<f32> = project_actions(Tensor::from_data(
                TensorData::new(input, [rows.len(), dim]),
                &Device::flex(),
            ))
            .into_data()
            .iter::<f32>()
            .collect();
            for (i, row) in rows.iter().enumerate() {
                let mut expected = row[..dim].to_vec();
                project_action(&mut expected);
                let got = &projected[i * dim..(i + 1) * dim];
                assert!(got[0].hypot(got[1]) <= 1.0 + 1e-6);
                for (g, e) in got.iter().zip(&expected) {
                    assert!((g - e).abs() < 1e-6, "{got:?} vs {expected:?}");
                }
            }
        }
        // A corner of the square lands on the disc; a point inside it stays.
        let mut corner = [1.0f32, -1.0];
        project_action(&mut corner);
        let s = std::f32::consts::FRAC_1_SQRT_2;
        assert!((corner[0] - s).abs() < 1e-6 && (corner[1] + s).abs() < 1e-6);
        let mut inside = [0.3f32, 0.4];
        project_action(&mut inside);
        assert_eq!(inside, [0.3, 0.4]);
    }

    #[test]
    fn initialization_is_a_function_of_the_seed() {
        let config = small_config();
        let device = Device::flex();
        let spec = NetworkSpec::q_network(&config);
        let flat = |seed| {
            let q = initialize(QNetwork::new(&spec, &device), &mut Rng::new(seed));
            crate::weights::flatten(&q)
        };
        assert_eq!(flat(3), flat(3));
        assert_ne!(flat(3), flat(4));
    }
}
