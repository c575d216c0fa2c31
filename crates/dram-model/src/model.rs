//! A model: its config, networks, the flat parameter buffer with named views,
//! and the normalisation statistics; forward and backward over a batch of
//! sequences with teacher forcing.
//!
//! Sequences are in normalised space and laid out `[B, T, dim]`. Step `t` of
//! a sequence reads the four streams of frame `t-1` ([`Inputs`]) and predicts
//! frame `t`; the caller shifts (see MODEL.md "The models").

use crate::config::{Kind, ModelConfig, NetSize};
use crate::dropout::Dropout;
use crate::error::{ModelError, check_finite};
use crate::layout::ParamLayout;
use crate::lstm_net::{LstmNet, LstmNetStream};
use crate::norm::Normalization;
use crate::packed::{NetPacked, Packed};
use crate::rng::Rng;
use crate::tcn::{TcnBackWorkspace, TcnCache, TcnNet, TcnStream};
use dram_conv::{ConvWorkspace, SeqDims};
use dram_kernels::{Kernels, ShapeError};
use dram_lstm::LstmStack;

/// The network of a model slot.
#[derive(Debug, Clone)]
pub(crate) enum Net {
    Tcn(TcnNet),
    Lstm(LstmNet),
}

impl Net {
    fn param_len(&self) -> usize {
        match self {
            Net::Tcn(n) => n.param_len(),
            Net::Lstm(n) => n.param_len(),
        }
    }

    fn flops_per_frame(&self) -> usize {
        match self {
            Net::Tcn(n) => n.flops_per_frame(),
            Net::Lstm(n) => n.flops_per_frame(),
        }
    }

    /// A fresh streaming state; `int8`: for int8 weights (a TCN keeps its
    /// histories quantised).
    pub(crate) fn stream(&self, int8: bool) -> NetStream {
        match self {
            Net::Tcn(n) => NetStream::Tcn(n.stream(int8)),
            Net::Lstm(n) => NetStream::Lstm(n.stream()),
        }
    }

    pub(crate) fn step(
        &self,
        k: &Kernels,
        w: &NetPacked,
        x_t: &[f32],
        s: &mut NetStream,
        out: &mut [f32],
    ) -> Result<(), ShapeError> {
        match (self, w, s) {
            (Net::Tcn(n), NetPacked::Tcn(w), NetStream::Tcn(s)) => n.step(k, w, x_t, s, out),
            (Net::Lstm(n), NetPacked::Lstm(w), NetStream::Lstm(s)) => n.step(k, w, x_t, s, out),
            _ => Err(ShapeError::Mismatch {
                op: "net_step",
                what: "streaming state of another variant",
                left: 0,
                right: 1,
            }),
        }
    }
}

/// Streaming state of one network.
#[derive(Debug, Clone)]
pub(crate) enum NetStream {
    Tcn(TcnStream),
    Lstm(LstmNetStream),
}

impl NetStream {
    pub(crate) fn reset(&mut self) {
        match self {
            NetStream::Tcn(s) => s.reset(),
            NetStream::Lstm(s) => s.reset(),
        }
    }
}

/// A piece of a network's input frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Part {
    /// Avatar audio `x`.
    X,
    /// Avatar pose `y`.
    Y,
    /// Human audio `xh`.
    Xh,
    /// Human pose `yh`.
    Yh,
    /// The monadic network's output `zm` (dyadic network only).
    Zm,
}

/// The input parts of network `slot` of `kind`, in MODEL.md's order.
pub(crate) fn parts(kind: Kind, slot: usize) -> &'static [Part] {
    use Part::*;
    match (kind, slot) {
        (Kind::AvatarAudio, _) => &[X],
        (Kind::AvatarMonadic, _) => &[X, Y],
        (Kind::HumanAudio, _) => &[Xh],
        (Kind::HumanMonadic, _) => &[Xh, Yh],
        (Kind::EarlyFusion, _) => &[Xh, Yh, X, Y],
        (Kind::Dram | Kind::DramNoAttention, 0) => &[X, Y],
        (Kind::Dram | Kind::DramNoAttention, _) => &[Xh, Yh, Zm],
    }
}

/// The four input streams of a batch, normalised, `[B, T, dim]`: entry `t`
/// holds frame `t-1` of the session (the caller shifts). Streams the kind
/// does not read may be empty.
#[derive(Debug, Clone, Copy)]
pub struct Inputs<'a> {
    /// Avatar audio `[B, T, a]`.
    pub avatar_audio: &'a [f32],
    /// Avatar pose `[B, T, p]` (recorded, or the model's own output).
    pub avatar_pose: &'a [f32],
    /// Human audio `[B, T, a]`.
    pub human_audio: &'a [f32],
    /// Human pose `[B, T, p]`.
    pub human_pose: &'a [f32],
}

impl<'a> Inputs<'a> {
    fn part(&self, p: Part) -> &'a [f32] {
        match p {
            Part::X => self.avatar_audio,
            Part::Y => self.avatar_pose,
            Part::Xh => self.human_audio,
            Part::Yh => self.human_pose,
            Part::Zm => &[],
        }
    }
}

fn part_name(p: Part) -> &'static str {
    match p {
        Part::X => "avatar_audio",
        Part::Y => "avatar_pose",
        Part::Xh => "human_audio",
        Part::Yh => "human_pose",
        Part::Zm => "zm",
    }
}

/// Per-call scratch and the forward pass's caches, reused across calls.
#[derive(Debug, Default)]
pub struct Workspace {
    net_in: [Vec<f32>; 2],
    outs: [Vec<f32>; 2],
    tcn: [TcnCache; 2],
    lstm: [Option<LstmStack>; 2],
    delta: Vec<f32>,
    conv: ConvWorkspace,
    tcn_back: TcnBackWorkspace,
    dh: Vec<f32>,
    dnet_in: Vec<f32>,
    dz: [Vec<f32>; 2],
    seq: Option<SeqDims>,
    dropout: Option<Dropout>,
    /// The dropout of the last forward (what its backward must replay).
    dropped: Option<Dropout>,
}

impl Workspace {
    /// An empty workspace.
    pub fn new() -> Workspace {
        Workspace::default()
    }

    /// Training dropout for the forward passes that follow (until set
    /// again): the TCN blocks' activations after each relu, or the output of
    /// every LSTM layer but the top one as the next reads it (PyTorch's
    /// `nn.LSTM(dropout=p)`), with masks from `dropout.seed` (see
    /// [`Dropout`]); `None`, the default, is MODEL.md's forward. Backward
    /// replays the last forward's masks.
    pub fn set_dropout(&mut self, dropout: Option<Dropout>) {
        self.dropout = dropout;
    }

    /// `delta [B, T, p]` of the last DRAM forward pass (empty for other kinds).
    pub fn delta(&self) -> &[f32] {
        &self.delta
    }

    /// The relu on/off pattern of every TCN activation of the last forward
    /// (tests use it to keep finite differences away from relu kinks).
    #[cfg(test)]
    pub(crate) fn relu_pattern(&self) -> Vec<bool> {
        self.tcn.iter().flat_map(|c| c.relu_pattern()).collect()
    }

    /// The monadic forecast `zm [B, T, p]` of the last forward of a DRAM kind.
    pub fn zm(&self) -> &[f32] {
        &self.outs[0]
    }

    /// The dyadic forecast `zd [B, T, p]` of the last forward of a kind
    /// with a monadic network feeding a dyadic one (for
    /// `dram_no_attention` it is the output).
    pub fn zd(&self) -> &[f32] {
        &self.outs[1]
    }
}

/// Gradients of extra loss terms for [`Model::backward_with`], each
/// `[B, T, p]` like the output.
#[derive(Debug, Clone, Copy, Default)]
pub struct ExtraGrads<'a> {
    /// At the monadic forecast `zm` (e.g. a loss that keeps `f_m` a monadic
    /// forecaster); kinds with a monadic network feeding a dyadic one.
    pub dzm: Option<&'a [f32]>,
    /// At DRAM's residual `delta = tanh|zd - zm|` (e.g. a sparsity penalty,
    /// so that `delta` marks only where the interlocutor matters); DRAM only.
    pub ddelta: Option<&'a [f32]>,
    /// At the dyadic forecast `zd` (e.g. a loss that makes `f_d` a
    /// forecaster of its own, so that `|zd - zm|` is large only where the
    /// interlocutor tells `f_d` something `f_m` cannot know); kinds with a
    /// monadic network feeding a dyadic one.
    pub dzd: Option<&'a [f32]>,
}

/// The precision of the weights single streaming steps read
/// ([`Model::set_weight_precision`]); sums, activations and states are f32
/// in all three.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum WeightPrecision {
    /// The trained weights (the default).
    #[default]
    F32,
    /// IEEE half precision: half the bytes, each weight rounded to 11
    /// significant bits.
    F16,
    /// Int8 per output row with 7-bit inputs quantised per product, a
    /// TCN's convolution histories per frame as they enter the history
    /// (`dram_kernels::int8`): a quarter of the bytes of weights and TCN
    /// histories, integer dot products; forecasts move by about 1% of their
    /// range.
    Int8,
}

impl WeightPrecision {
    /// All precisions.
    pub const ALL: [WeightPrecision; 3] = [WeightPrecision::F32, WeightPrecision::F16, WeightPrecision::Int8];

    /// `f32`, `f16` or `int8`.
    pub fn name(self) -> &'static str {
        match self {
            WeightPrecision::F32 => "f32",
            WeightPrecision::F16 => "f16",
            WeightPrecision::Int8 => "int8",
        }
    }

    /// From [`WeightPrecision::name`].
    pub fn from_name(name: &str) -> Option<WeightPrecision> {
        WeightPrecision::ALL.into_iter().find(|p| p.name() == name)
    }
}

impl core::fmt::Display for WeightPrecision {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// A DRAM model or baseline of one kind and variant.
#[derive(Debug, Clone)]
pub struct Model {
    config: ModelConfig,
    layout: ParamLayout,
    nets: Vec<Net>,
    offsets: Vec<usize>,
    in_dims: Vec<usize>,
    params: Vec<f32>,
    norm: Normalization,
    precision: WeightPrecision,
    packed: std::sync::OnceLock<Packed>,
}

/// `acc += v`, elementwise (lengths checked by the callers).
pub(crate) fn add_into(acc: &mut [f32], v: &[f32]) {
    for (a, b) in acc.iter_mut().zip(v) {
        *a += *b;
    }
}

fn resized(buf: &mut Vec<f32>, n: usize) -> &mut [f32] {
    if buf.len() != n {
        buf.resize(n, 0.0);
    }
    &mut buf[..]
}

impl Model {
    /// The parameter layout of `config`, without allocating the parameters
    /// (loaders check a file's size against it before allocating).
    pub fn layout_of(config: &ModelConfig) -> Result<ParamLayout, ModelError> {
        config.validate()?;
        let mut layout = ParamLayout::new();
        for (name, d_in) in config.networks() {
            match config.size {
                NetSize::Tcn(t) => {
                    TcnNet::new(name, d_in, config.p, t, &mut layout)?;
                }
                NetSize::Lstm(l) => {
                    LstmNet::new(name, d_in, config.p, l, &mut layout)?;
                }
            }
        }
        Ok(layout)
    }

    /// A model of `config` with zero parameters and identity normalisation.
    pub fn zeros(config: ModelConfig) -> Result<Model, ModelError> {
        config.validate()?;
        let mut layout = ParamLayout::new();
        let mut nets = Vec::new();
        let mut offsets = Vec::new();
        for (name, d_in) in config.networks() {
            offsets.push(layout.len());
            let net = match config.size {
                NetSize::Tcn(t) => Net::Tcn(TcnNet::new(name, d_in, config.p, t, &mut layout)?),
                NetSize::Lstm(l) => Net::Lstm(LstmNet::new(name, d_in, config.p, l, &mut layout)?),
            };
            nets.push(net);
        }
        let params = vec![0.0; layout.len()];
        let norm = Normalization::identity(config.a, config.p);
        let in_dims = config.networks().iter().map(|n| n.1).collect();
        Ok(Model {
            config,
            layout,
            nets,
            offsets,
            in_dims,
            params,
            norm,
            precision: WeightPrecision::F32,
            packed: std::sync::OnceLock::new(),
        })
    }

    /// A freshly initialised model: TCN convolution and head weights
    /// `N(0, 0.01)` (Bai et al.), biases `U(+-1/sqrt(fan_in))` (PyTorch's
    /// default); LSTM tensors `U(+-1/sqrt(H))` (PyTorch's `nn.LSTM`), LSTM
    /// head `U(+-1/sqrt(H))` (PyTorch's `nn.Linear`). Deterministic in `seed`.
    pub fn init(config: ModelConfig, seed: u64) -> Result<Model, ModelError> {
        let mut m = Model::zeros(config)?;
        let mut rng = Rng::new(seed);
        let lstm = matches!(m.config.size, NetSize::Lstm(_));
        for t in m.layout.tensors() {
            let fan_in: usize = t.shape.iter().skip(1).product::<usize>().max(1);
            let is_bias = t.shape.len() == 1;
            let dst = &mut m.params[t.range()];
            if t.name.contains(".lstm.") {
                let NetSize::Lstm(l) = m.config.size else { unreachable!() };
                let b = 1.0 / (l.hidden as f64).sqrt();
                dst.iter_mut().for_each(|v| *v = rng.uniform(-b, b) as f32);
            } else if is_bias || lstm {
                // Biases: PyTorch's default bound uses the fan-in of the weight.
                let fan = if is_bias {
                    m.layout
                        .get(&t.name.replace(".bias", ".weight"))
                        .map_or(1, |w| w.shape.iter().skip(1).product::<usize>().max(1))
                } else {
                    fan_in
                };
                let b = 1.0 / (fan as f64).sqrt();
                dst.iter_mut().for_each(|v| *v = rng.uniform(-b, b) as f32);
            } else {
                dst.iter_mut().for_each(|v| *v = (0.01 * rng.normal()) as f32);
            }
        }
        Ok(m)
    }

    /// A model from its parts (e.g. a file): checks the parameter count,
    /// finiteness and the normalisation statistics.
    pub fn from_parts(config: ModelConfig, params: Vec<f32>, norm: Normalization) -> Result<Model, ModelError> {
        let mut m = Model::zeros(config)?;
        ShapeError::check_len("Model::from_parts", "params", m.params.len(), params.len())?;
        if let Some(i) = params.iter().position(|v| !v.is_finite()) {
            let name = m.layout.tensors().iter().find(|t| t.range().contains(&i)).map_or("?", |t| t.name.as_str());
            return Err(ModelError::Incompatible(format!("parameter tensor `{name}` has a non-finite value")));
        }
        norm.validate(m.config.a, m.config.p)?;
        m.params = params;
        m.norm = norm;
        Ok(m)
    }

    /// The config.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// The named tensors of the flat parameter buffer.
    pub fn layout(&self) -> &ParamLayout {
        &self.layout
    }

    /// The flat parameter buffer.
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// The flat parameter buffer, for an optimiser. (The per-frame weights
    /// are repacked from it at the next streaming step or state.)
    pub fn params_mut(&mut self) -> &mut [f32] {
        self.packed = std::sync::OnceLock::new();
        &mut self.params
    }

    /// Whether streaming steps read half-precision weights.
    pub fn half_precision_weights(&self) -> bool {
        self.precision == WeightPrecision::F16
    }

    /// Opt-in half-precision weights for the per-frame path
    /// (`set_weight_precision(F16)`, or back to `F32`).
    pub fn set_half_precision_weights(&mut self, on: bool) {
        self.set_weight_precision(if on { WeightPrecision::F16 } else { WeightPrecision::F32 });
    }

    /// The precision of the weights single streaming steps read.
    pub fn weight_precision(&self) -> WeightPrecision {
        self.precision
    }

    /// Opt-in lower-precision weights for streaming steps (see
    /// [`WeightPrecision`]). Training and batch forward passes stay f32;
    /// batched steps stay f32 at f16 and run the batched int8 product at
    /// int8 (equal to the single int8 steps bit for bit).
    pub fn set_weight_precision(&mut self, precision: WeightPrecision) {
        if precision != self.precision {
            self.precision = precision;
            self.packed = std::sync::OnceLock::new();
        }
    }

    /// Bytes of weights one streaming step reads.
    pub fn stream_weight_bytes(&self) -> usize {
        self.packed().bytes()
    }

    /// The packed per-frame weights, built on first use.
    pub(crate) fn packed(&self) -> &Packed {
        self.packed.get_or_init(|| Packed::build(self, self.precision))
    }

    /// The normalisation statistics.
    pub fn norm(&self) -> &Normalization {
        &self.norm
    }

    /// Starts from the weights and normalisation statistics of `other` (to
    /// fine-tune a trained model, or to start DRAM from a trained DRAM w/o
    /// attention, which has the same tensors). Every tensor of this model
    /// must be in `other` under its name with its shape, and both must read
    /// the same streams (audio dimension, joints, frame rate, output
    /// parameterisation). Returns the names of `other`'s tensors that were
    /// not used.
    pub fn init_from(&mut self, other: &Model) -> Result<Vec<String>, ModelError> {
        let (a, b) = (&self.config, &other.config);
        let field = |field: &str, message: String| Err(ModelError::Config { field: field.into(), message });
        if a.a != b.a {
            return field("a", format!("the initial model reads {} audio features, this one {}", b.a, a.a));
        }
        if a.joints != b.joints {
            return field("joints", format!("the initial model has joints {:?}, this one {:?}", b.joints, a.joints));
        }
        if a.fps != b.fps {
            return field("fps", format!("the initial model runs at {} fps, this one at {}", b.fps, a.fps));
        }
        if a.residual != b.residual {
            return field(
                "residual",
                format!("the initial model has residual = {}, this one {}", b.residual, a.residual),
            );
        }
        for t in self.layout.tensors() {
            match other.layout.get(&t.name) {
                None => {
                    return Err(ModelError::Incompatible(format!(
                        "tensor `{}` is not in the initial model (a {} {}); its tensors: {}",
                        t.name,
                        b.kind.name(),
                        b.variant().name(),
                        other.layout.tensors().iter().map(|t| t.name.as_str()).take(4).collect::<Vec<_>>().join(", ")
                            + ", ..."
                    )));
                }
                Some(o) if o.shape != t.shape => {
                    return Err(ModelError::Incompatible(format!(
                        "tensor `{}` has shape {:?} in the initial model, {:?} in this one",
                        t.name, o.shape, t.shape
                    )));
                }
                Some(_) => {}
            }
        }
        other.norm.validate(a.a, a.p)?;
        self.packed = std::sync::OnceLock::new();
        for t in self.layout.tensors() {
            if let Some(src) = other.layout.view(&other.params, &t.name) {
                self.params[t.range()].copy_from_slice(src);
            }
        }
        self.norm = other.norm.clone();
        Ok(other
            .layout
            .tensors()
            .iter()
            .filter(|t| self.layout.get(&t.name).is_none())
            .map(|t| t.name.clone())
            .collect())
    }

    /// Replaces the normalisation statistics (checked against `a` and `p`).
    pub fn set_norm(&mut self, norm: Normalization) -> Result<(), ModelError> {
        norm.validate(self.config.a, self.config.p)?;
        self.norm = norm;
        Ok(())
    }

    /// Forward multiply-adds x2 per frame (all networks).
    pub fn flops_per_frame(&self) -> usize {
        self.nets.iter().map(Net::flops_per_frame).sum()
    }

    /// Whether the kind's first network is a monadic forecaster whose output
    /// `zm` feeds a dyadic network (DRAM, DRAM w/o attention).
    pub fn has_monadic_forecast(&self) -> bool {
        self.nets.len() == 2 && parts(self.config.kind, 1).contains(&Part::Zm)
    }

    pub(crate) fn nets(&self) -> &[Net] {
        &self.nets
    }

    pub(crate) fn net_params(&self, slot: usize) -> &[f32] {
        let off = self.offsets[slot];
        &self.params[off..off + self.nets[slot].param_len()]
    }

    /// The input width of network `slot`.
    pub(crate) fn net_input_dim(&self, slot: usize) -> usize {
        self.in_dims[slot]
    }

    fn part_dim(&self, p: Part) -> usize {
        match p {
            Part::X | Part::Xh => self.config.a,
            Part::Y | Part::Yh | Part::Zm => self.config.p,
        }
    }

    fn check_inputs(&self, op: &'static str, seq: SeqDims, inputs: &Inputs<'_>) -> Result<(), ModelError> {
        for slot in 0..self.nets.len() {
            for &p in parts(self.config.kind, slot) {
                if p == Part::Zm {
                    continue;
                }
                let want = seq.len(op, part_name(p), self.part_dim(p))?;
                ShapeError::check_len(op, part_name(p), want, inputs.part(p).len())?;
                check_finite(part_name(p), inputs.part(p))?;
            }
        }
        Ok(())
    }

    /// Concatenates the parts of network `slot`'s input frame by frame.
    fn assemble(&self, slot: usize, frames: usize, inputs: &Inputs<'_>, zm: &[f32], out: &mut [f32]) {
        let ps = parts(self.config.kind, slot);
        let width = self.net_input_dim(slot);
        for f in 0..frames {
            let mut col = 0;
            for &p in ps {
                let d = self.part_dim(p);
                let src = if p == Part::Zm { zm } else { inputs.part(p) };
                out[f * width + col..f * width + col + d].copy_from_slice(&src[f * d..(f + 1) * d]);
                col += d;
            }
        }
    }

    fn net_forward(&self, k: &Kernels, slot: usize, seq: SeqDims, ws: &mut Workspace) -> Result<(), ShapeError> {
        let n_out = seq.len("model_forward", "out", self.config.p)?;
        let Workspace { net_in, outs, tcn, lstm, conv, dropout, .. } = ws;
        let out = resized(&mut outs[slot], n_out);
        let drop = dropout.as_ref().map(|d| (d, slot));
        match &self.nets[slot] {
            Net::Tcn(n) => n.forward(k, self.net_params(slot), seq, &net_in[slot], out, &mut tcn[slot], conv, drop),
            Net::Lstm(n) => n.forward(k, self.net_params(slot), seq, &net_in[slot], out, &mut lstm[slot], conv, drop),
        }
    }

    /// Teacher-forced forward over a batch: writes the prediction `out [B, T, p]`
    /// (normalised); for DRAM, `ws.delta()` then holds `delta [B, T, p]`.
    pub fn forward(
        &self,
        k: &Kernels,
        seq: SeqDims,
        inputs: &Inputs<'_>,
        ws: &mut Workspace,
        out: &mut [f32],
    ) -> Result<(), ModelError> {
        self.forward_shifted(k, seq, inputs, &[], ws, out)
    }

    /// [`Model::forward`] with the monadic forecast shifted as the dyadic
    /// network reads it: `f_d` is fed `zm + zm_shift[b]` at every step of
    /// sequence `b` (`zm_shift [B, p]`, constant over time), while the
    /// mixture and `ws.zm()` keep `zm` itself. A training perturbation: the
    /// dyadic network learns not to take the absolute pose from `zm`. Empty:
    /// no shift (exactly [`Model::forward`]); otherwise the kind needs a
    /// monadic network feeding a dyadic one ([`Model::has_monadic_forecast`]).
    /// A constant added to an input leaves [`Model::backward`] as it is.
    pub fn forward_shifted(
        &self,
        k: &Kernels,
        seq: SeqDims,
        inputs: &Inputs<'_>,
        zm_shift: &[f32],
        ws: &mut Workspace,
        out: &mut [f32],
    ) -> Result<(), ModelError> {
        let op = "model_forward";
        self.check_inputs(op, seq, inputs)?;
        if !zm_shift.is_empty() {
            if !self.has_monadic_forecast() {
                return Err(ModelError::Incompatible(format!(
                    "{op}: a shift of zm needs a monadic network feeding a dyadic one, not kind {}",
                    self.config.kind
                )));
            }
            let want = seq.batch * self.config.p;
            ShapeError::check_len(op, "zm_shift", want, zm_shift.len())?;
            check_finite("zm_shift", zm_shift)?;
        }
        if let Some(d) = &ws.dropout {
            d.check().map_err(|m| ModelError::Config { field: "dropout".into(), message: m })?;
        }
        ws.dropped = ws.dropout;
        let frames = seq.frames(op)?;
        let n_out = seq.len(op, "out", self.config.p)?;
        ShapeError::check_len(op, "out", n_out, out.len())?;
        ws.seq = None;
        let w0 = self.net_input_dim(0);
        let mut buf = std::mem::take(&mut ws.net_in[0]);
        self.assemble(0, frames, inputs, &[], resized(&mut buf, frames * w0));
        ws.net_in[0] = buf;
        self.net_forward(k, 0, seq, ws)?;
        if self.config.residual {
            add_into(&mut ws.outs[0], inputs.avatar_pose);
        }
        if self.nets.len() == 1 {
            out.copy_from_slice(&ws.outs[0]);
        } else {
            let w1 = self.net_input_dim(1);
            let mut buf = std::mem::take(&mut ws.net_in[1]);
            self.assemble(1, frames, inputs, &ws.outs[0], resized(&mut buf, frames * w1));
            if !zm_shift.is_empty() {
                let (p, t) = (self.config.p, seq.time);
                let zm_col = w1 - p;
                for f in 0..frames {
                    let sh = &zm_shift[(f / t) * p..(f / t + 1) * p];
                    for (v, &s) in buf[f * w1 + zm_col..(f + 1) * w1].iter_mut().zip(sh) {
                        *v += s;
                    }
                }
            }
            ws.net_in[1] = buf;
            self.net_forward(k, 1, seq, ws)?;
            if self.config.residual {
                add_into(&mut ws.outs[1], inputs.avatar_pose);
            }
            if self.config.kind == Kind::Dram {
                let delta = resized(&mut ws.delta, n_out);
                dram_attention::attention_forward(k, &ws.outs[0], &ws.outs[1], delta, out)?;
            } else {
                out.copy_from_slice(&ws.outs[1]);
            }
        }
        if self.config.kind != Kind::Dram {
            ws.delta.clear();
        }
        ws.seq = Some(seq);
        Ok(())
    }

    /// Backward of the last [`Model::forward`] in `ws` (which keeps the
    /// assembled inputs and caches; `seq` must match): from `dout [B, T, p]`, accumulates the parameter gradient
    /// `dparams` (the layout of [`Model::params`]) and, if given, the gradient
    /// of the avatar-pose input `davatar_pose [B, T, p]` (the stream a
    /// free-running forecast feeds back).
    pub fn backward(
        &self,
        k: &Kernels,
        seq: SeqDims,
        ws: &mut Workspace,
        dout: &[f32],
        dparams: &mut [f32],
        davatar_pose: Option<&mut [f32]>,
    ) -> Result<(), ModelError> {
        self.backward_with(k, seq, ws, dout, ExtraGrads::default(), dparams, davatar_pose)
    }

    /// [`Model::backward`] with the gradients of extra loss terms on the
    /// model's intermediate outputs ([`ExtraGrads`]): at the monadic
    /// forecast `zm` (kinds whose monadic network feeds a dyadic one,
    /// [`Model::has_monadic_forecast`]) and at DRAM's residual `delta`
    /// (DRAM only); other kinds refuse them.
    #[allow(clippy::too_many_arguments)]
    pub fn backward_with(
        &self,
        k: &Kernels,
        seq: SeqDims,
        ws: &mut Workspace,
        dout: &[f32],
        extra: ExtraGrads<'_>,
        dparams: &mut [f32],
        mut davatar_pose: Option<&mut [f32]>,
    ) -> Result<(), ModelError> {
        let op = "model_backward";
        let ExtraGrads { dzm, ddelta, dzd } = extra;
        for (name, given) in [("zm", dzm.is_some()), ("zd", dzd.is_some())] {
            if given && !self.has_monadic_forecast() {
                return Err(ModelError::Incompatible(format!(
                    "model_backward: a gradient at {name} needs a monadic network feeding a dyadic one, not kind {}",
                    self.config.kind
                )));
            }
        }
        if ddelta.is_some() && self.config.kind != Kind::Dram {
            return Err(ModelError::Incompatible(format!(
                "model_backward: a gradient at delta needs DRAM's attention, not kind {}",
                self.config.kind
            )));
        }
        if ws.seq != Some(seq) {
            return Err(ModelError::Incompatible(
                "model_backward: the workspace does not hold a forward pass of this batch shape".into(),
            ));
        }
        let n_out = seq.len(op, "dout", self.config.p)?;
        ShapeError::check_len(op, "dout", n_out, dout.len())?;
        ShapeError::check_len(op, "dparams", self.params.len(), dparams.len())?;
        if let Some(d) = &davatar_pose {
            ShapeError::check_len(op, "davatar_pose", n_out, d.len())?;
        }
        if let Some(d) = dzm {
            ShapeError::check_len(op, "dzm", n_out, d.len())?;
        }
        if let Some(d) = ddelta {
            ShapeError::check_len(op, "ddelta", n_out, d.len())?;
        }
        if let Some(d) = dzd {
            ShapeError::check_len(op, "dzd", n_out, d.len())?;
        }
        let frames = seq.frames(op)?;
        let p = self.config.p;
        // Gradient at each network's output.
        let mut dz0 = std::mem::take(&mut ws.dz[0]);
        resized(&mut dz0, n_out).fill(0.0);
        if let Some(d) = dzm {
            add_into(&mut dz0, d);
        }
        if self.nets.len() == 2 {
            let mut dz1 = std::mem::take(&mut ws.dz[1]);
            resized(&mut dz1, n_out).fill(0.0);
            if self.config.kind == Kind::Dram {
                dram_attention::attention_backward(
                    &ws.outs[0],
                    &ws.outs[1],
                    &ws.delta,
                    dout,
                    ddelta,
                    &mut dz0,
                    &mut dz1,
                )?;
            } else {
                dz1.copy_from_slice(dout);
            }
            if let Some(d) = dzd {
                add_into(&mut dz1, d);
            }
            // Dyadic network; its input gradient carries zm's share back.
            let w1 = self.net_input_dim(1);
            let mut dnet = std::mem::take(&mut ws.dnet_in);
            resized(&mut dnet, frames * w1).fill(0.0);
            self.net_backward(k, 1, seq, ws, &dz1, dparams, Some(&mut dnet))?;
            let zm_col = w1 - p;
            #[cfg(test)]
            let frames = if mutation::drop_zm_path() { 0 } else { frames };
            for f in 0..frames {
                for i in 0..p {
                    dz0[f * p + i] += dnet[f * w1 + zm_col + i];
                }
            }
            ws.dnet_in = dnet;
            if self.config.residual
                && let Some(dy) = davatar_pose.as_deref_mut()
            {
                add_into(dy, &dz1);
            }
            ws.dz[1] = dz1;
        } else {
            dz0.copy_from_slice(dout);
        }
        if self.config.residual
            && let Some(dy) = davatar_pose.as_deref_mut()
        {
            add_into(dy, &dz0);
        }
        let wants_dx = davatar_pose.is_some() && parts(self.config.kind, 0).contains(&Part::Y);
        let w0 = self.net_input_dim(0);
        let mut dnet = std::mem::take(&mut ws.dnet_in);
        if wants_dx {
            resized(&mut dnet, frames * w0).fill(0.0);
        }
        let r = self.net_backward(k, 0, seq, ws, &dz0, dparams, if wants_dx { Some(&mut dnet) } else { None });
        ws.dz[0] = dz0;
        r?;
        if let (true, Some(dy)) = (wants_dx, davatar_pose) {
            let mut col = 0;
            for &part in parts(self.config.kind, 0) {
                let d = self.part_dim(part);
                if part == Part::Y {
                    for f in 0..frames {
                        for i in 0..d {
                            dy[f * d + i] += dnet[f * w0 + col + i];
                        }
                    }
                }
                col += d;
            }
        }
        ws.dnet_in = dnet;
        Ok(())
    }

    fn net_backward(
        &self,
        k: &Kernels,
        slot: usize,
        seq: SeqDims,
        ws: &mut Workspace,
        dz: &[f32],
        dparams: &mut [f32],
        dx: Option<&mut [f32]>,
    ) -> Result<(), ShapeError> {
        let off = self.offsets[slot];
        let len = self.nets[slot].param_len();
        let dflat = &mut dparams[off..off + len];
        let Workspace { net_in, tcn, lstm, conv, tcn_back, dh, dropped, .. } = ws;
        let drop = dropped.as_ref().map(|d| (d, slot));
        match &self.nets[slot] {
            Net::Tcn(n) => {
                n.backward(k, self.net_params(slot), seq, &net_in[slot], &tcn[slot], dz, dflat, dx, tcn_back)
            }
            Net::Lstm(n) => {
                n.backward(k, self.net_params(slot), seq, &net_in[slot], &mut lstm[slot], dz, dflat, dx, conv, dh, drop)
            }
        }
    }
}

/// A test-only switch that drops the gradient path from the dyadic network's
/// input back into `zm` (MODEL.md: "gradients flow ... through `zm_t` into
/// `f_d`"), to show the whole-model gradient check rejects it.
#[cfg(test)]
pub(crate) mod mutation {
    use std::cell::Cell;
    thread_local!(static ON: Cell<bool> = const { Cell::new(false) });
    pub(crate) fn drop_zm_path() -> bool {
        ON.with(|c| c.get())
    }
    pub(crate) fn with<R>(f: impl FnOnce() -> R) -> R {
        ON.with(|c| c.set(true));
        let r = f();
        ON.with(|c| c.set(false));
        r
    }
}

#[cfg(test)]
pub(crate) mod testutil {
    use super::*;
    use crate::config::{LstmSize, NetSize, TcnSize, Variant};
    use crate::norm::Stats;
    use dram_testing::Rng;

    /// A small config: a = 3, two joints (p = 8); TCN C 4, K 2, L 2 (so both
    /// a downsample and an identity residual occur); LSTM H 4, 2 layers.
    pub(crate) fn tiny(kind: Kind, variant: Variant) -> ModelConfig {
        let size = match variant {
            Variant::Tcn => NetSize::Tcn(TcnSize { channels: 4, kernel: 2, levels: 2 }),
            Variant::Lstm => NetSize::Lstm(LstmSize { hidden: 4, layers: 2 }),
        };
        ModelConfig { kind, size, a: 3, p: 8, fps: 30.0, joints: vec!["a".into(), "b".into()], residual: false }
    }

    /// A model with parameters large enough that every path matters, and
    /// non-trivial normalisation statistics.
    pub(crate) fn random_model(kind: Kind, variant: Variant, seed: u64) -> Model {
        scaled_model(kind, variant, seed, 0.4)
    }

    /// As [`random_model`] with parameters `N(0, scale^2)`.
    pub(crate) fn scaled_model(kind: Kind, variant: Variant, seed: u64, scale: f64) -> Model {
        model_of(tiny(kind, variant), seed, scale)
    }

    /// Every model the tests cover: 7 kinds x 2 variants, plus the residual
    /// form of the 4 kinds that read the avatar's pose.
    pub(crate) fn all_models(seed: u64, scale: f64) -> Vec<Model> {
        let mut v = Vec::new();
        for variant in [Variant::Tcn, Variant::Lstm] {
            for kind in Kind::ALL {
                v.push(scaled_model(kind, variant, seed, scale));
                if kind.reads_avatar_pose() {
                    let mut c = tiny(kind, variant);
                    c.residual = true;
                    v.push(model_of(c, seed, scale));
                }
            }
        }
        v
    }

    pub(crate) fn model_of(config: ModelConfig, seed: u64, scale: f64) -> Model {
        let mut m = Model::init(config, seed).unwrap();
        let mut rng = Rng::new(seed ^ 77);
        for v in m.params_mut() {
            *v = (rng.normal() * scale) as f32;
        }
        let mut stats = |d: usize| Stats::new(rng.vec_f32(d, -0.5, 0.5), rng.vec_f32(d, 0.5, 2.0)).unwrap();
        let norm = Normalization {
            avatar_audio: stats(3),
            avatar_pose: stats(8),
            human_audio: stats(3),
            human_pose: stats(8),
        };
        m.set_norm(norm).unwrap();
        m
    }

    /// Random normalised inputs and targets `[B, T, dim]`.
    pub(crate) struct Batch {
        pub(crate) seq: SeqDims,
        pub(crate) x: Vec<f32>,
        pub(crate) y: Vec<f32>,
        pub(crate) xh: Vec<f32>,
        pub(crate) yh: Vec<f32>,
        pub(crate) target: Vec<f32>,
    }

    impl Batch {
        pub(crate) fn random(batch: usize, time: usize, seed: u64) -> Batch {
            let mut rng = Rng::new(seed);
            let n = batch * time;
            Batch {
                seq: SeqDims::new(batch, time),
                x: rng.vec_f32(n * 3, -1.0, 1.0),
                y: rng.vec_f32(n * 8, -1.0, 1.0),
                xh: rng.vec_f32(n * 3, -1.0, 1.0),
                yh: rng.vec_f32(n * 8, -1.0, 1.0),
                target: rng.vec_f32(n * 8, -1.0, 1.0),
            }
        }

        pub(crate) fn inputs(&self) -> Inputs<'_> {
            Inputs { avatar_audio: &self.x, avatar_pose: &self.y, human_audio: &self.xh, human_pose: &self.yh }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::testutil::*;
    use super::*;
    use crate::config::Variant;
    use dram_loss::{LossDims, mse_backward, mse_forward};
    use dram_testing::Rng;

    /// The MSE of the forecast of [`Model::forward_shifted`] (`shift` empty:
    /// of [`Model::forward`]).
    fn loss_shifted(m: &Model, b: &Batch, shift: &[f32], ws: &mut Workspace) -> f64 {
        let mut out = vec![0.0f32; b.target.len()];
        m.forward_shifted(dram_kernels::kernels(), b.seq, &b.inputs(), shift, ws, &mut out).unwrap();
        mse_forward(LossDims::new(b.seq.batch, b.seq.time, 8), &out, &b.target, None).unwrap()
    }

    /// A network input wider than an int8 frame (4096; here 4100 audio
    /// features) steps at int8 on the chunked products: building its frames
    /// matrices panicked inside `new_state`. The int8 forecast stays near
    /// the f32 one.
    #[test]
    fn int8_steps_networks_wider_than_a_frame() {
        use crate::config::{LstmSize, NetSize, TcnSize};
        let k = dram_kernels::kernels();
        for (a, size) in [
            (4100, NetSize::Tcn(TcnSize { channels: 16, kernel: 2, levels: 1 })),
            (4100, NetSize::Lstm(LstmSize { hidden: 8, layers: 1 })),
        ] {
            let cfg = ModelConfig {
                kind: Kind::AvatarAudio,
                size,
                a,
                p: 4,
                fps: 30.0,
                joints: vec!["head".into()],
                residual: false,
            };
            let mut f32m = Model::init(cfg, 5).unwrap();
            let mut r = Rng::new(3);
            for v in f32m.params_mut() {
                *v = (r.normal() * 0.05) as f32;
            }
            let mut i8m = f32m.clone();
            i8m.set_weight_precision(WeightPrecision::Int8);
            let (mut s32, mut s8) = (f32m.new_state(), i8m.new_state());
            // Really int8 (a quarter of the bytes), not f32 in its place.
            let (b8, b32) = (i8m.stream_weight_bytes(), f32m.stream_weight_bytes());
            assert!(3 * b8 < b32, "{size:?}: {b8} bytes at int8 against {b32} at f32");
            let mut rng = Rng::new(9);
            for _ in 0..4 {
                let (x, xh, yh) = (rng.vec_f32(a, -1.0, 1.0), rng.vec_f32(a, -1.0, 1.0), rng.vec_f32(4, -1.0, 1.0));
                let want = f32m.step(k, &mut s32, &x, &xh, &yh).unwrap().pose.to_vec();
                let got = i8m.step(k, &mut s8, &x, &xh, &yh).unwrap().pose.to_vec();
                for (g, w) in got.iter().zip(&want) {
                    assert!((g - w).abs() < 0.05 * (1.0 + w.abs()), "{size:?}: int8 {g} against f32 {w}");
                }
            }
        }
    }

    #[test]
    fn init_from_copies_matching_tensors_and_names_what_does_not_fit() {
        for variant in [Variant::Tcn, Variant::Lstm] {
            // DRAM w/o attention and DRAM have the same tensors.
            let src = random_model(Kind::DramNoAttention, variant, 3);
            let mut m = Model::init(tiny(Kind::Dram, variant), 9).unwrap();
            assert_ne!(m.params(), src.params());
            let unused = m.init_from(&src).unwrap();
            assert!(unused.is_empty(), "{unused:?}");
            assert_eq!(m.params(), src.params());
            assert_eq!(m.norm(), src.norm());
            assert_eq!(m.config().kind, Kind::Dram);
            // The per-frame weights are repacked from the new parameters.
            let (x, xh, yh) = (vec![0.1f32; 3], vec![0.2f32; 3], vec![0.3f32; 8]);
            let k = dram_kernels::kernels();
            let fresh = Model::from_parts(m.config().clone(), src.params().to_vec(), src.norm().clone()).unwrap();
            let (mut s1, mut s2) = (m.new_state(), fresh.new_state());
            let a = m.step(k, &mut s1, &x, &xh, &yh).unwrap().pose.to_vec();
            let b = fresh.step(k, &mut s2, &x, &xh, &yh).unwrap().pose.to_vec();
            assert_eq!(a, b);
            // An avatar-monadic model has none of DRAM's tensors.
            let other = random_model(Kind::AvatarMonadic, variant, 4);
            let e = Model::init(tiny(Kind::Dram, variant), 9).unwrap().init_from(&other).unwrap_err().to_string();
            assert!(e.contains("tensor `monadic.") && e.contains("not in the initial model"), "{e}");
            // DRAM into a DRAM w/o attention works the other way round too.
            let mut na = Model::init(tiny(Kind::DramNoAttention, variant), 1).unwrap();
            assert!(na.init_from(&src).unwrap().is_empty());
        }
        // Other sizes, streams and rates are refused by name.
        let src = random_model(Kind::Dram, Variant::Tcn, 3);
        let mut wide = tiny(Kind::Dram, Variant::Tcn);
        wide.size = NetSize::Tcn(crate::config::TcnSize { channels: 5, kernel: 2, levels: 2 });
        let e = Model::init(wide, 1).unwrap().init_from(&src).unwrap_err().to_string();
        assert!(e.contains("has shape"), "{e}");
        let mut c = tiny(Kind::Dram, Variant::Tcn);
        c.fps = 90.0;
        assert!(Model::init(c, 1).unwrap().init_from(&src).unwrap_err().to_string().contains("fps"));
        let mut c = tiny(Kind::Dram, Variant::Tcn);
        c.joints = vec!["a".into(), "c".into()];
        assert!(Model::init(c, 1).unwrap().init_from(&src).unwrap_err().to_string().contains("joints"));
        let lstm = random_model(Kind::Dram, Variant::Lstm, 3);
        assert!(Model::init(tiny(Kind::Dram, Variant::Tcn), 1).unwrap().init_from(&lstm).is_err());
    }

    /// Analytic gradient of the MSE loss (parameters, and the avatar-pose input).
    fn grads(m: &Model, b: &Batch) -> (Vec<f32>, Vec<f32>) {
        grads_shifted(m, b, &[])
    }

    /// [`grads`] through [`Model::forward_shifted`].
    fn grads_shifted(m: &Model, b: &Batch, shift: &[f32]) -> (Vec<f32>, Vec<f32>) {
        grads_with(m, b, shift, None)
    }

    /// [`grads_shifted`] with training dropout.
    fn grads_with(m: &Model, b: &Batch, shift: &[f32], drop: Option<Dropout>) -> (Vec<f32>, Vec<f32>) {
        let k = dram_kernels::kernels();
        let mut ws = Workspace::new();
        ws.set_dropout(drop);
        let mut out = vec![0.0f32; b.target.len()];
        m.forward_shifted(k, b.seq, &b.inputs(), shift, &mut ws, &mut out).unwrap();
        let dims = LossDims::new(b.seq.batch, b.seq.time, 8);
        let mut dout = vec![0.0f32; out.len()];
        mse_backward(dims, &out, &b.target, None, 1.0, &mut dout, None).unwrap();
        let mut g = vec![0.0f32; m.params().len()];
        let mut dy = vec![0.0f32; b.y.len()];
        m.backward(k, b.seq, &mut ws, &dout, &mut g, Some(&mut dy)).unwrap();
        (g, dy)
    }

    /// Directional central differences along random unit directions supported
    /// on one tensor at a time (f32 model, loss in f64): each tensor's
    /// gradient must agree to `1e-2` relative (the f32 forward's rounding
    /// noise is ~1e-4 at eps 1e-3).
    fn check_model(m: &Model, b: &Batch, seed: u64) -> Result<(), String> {
        check_model_shifted(m, b, &[], seed)
    }

    /// [`check_model`] with `zm` shifted as the dyadic network reads it.
    fn check_model_shifted(m: &Model, b: &Batch, shift: &[f32], seed: u64) -> Result<(), String> {
        check_model_with(m, b, shift, None, seed)
    }

    /// [`check_model_shifted`] with training dropout (the same masks in
    /// every forward, as a training step's forward and backward share them).
    fn check_model_with(m: &Model, b: &Batch, shift: &[f32], drop: Option<Dropout>, seed: u64) -> Result<(), String> {
        let (g, dy) = grads_with(m, b, shift, drop);
        let mut ws = Workspace::new();
        ws.set_dropout(drop);
        let loss = |m: &Model, b: &Batch, ws: &mut Workspace| (loss_shifted(m, b, shift, ws), ws.relu_pattern());
        check_gradient(m, b, &g, &dy, &mut ws, &loss, seed, 3e-4)
    }

    /// The objective of a gradient check: its value at a model and batch
    /// (f64), and the pattern of its kinks (relu on/off, ...) there.
    type Objective<'a> = dyn Fn(&Model, &Batch, &mut Workspace) -> (f64, Vec<bool>) + 'a;

    /// Directional central differences of `loss` against the analytic
    /// parameter gradient `g` and avatar-pose input gradient `dy` (see
    /// [`check_model`] for the directions), to `1e-2` relative plus `atol`
    /// (the f32 forward's rounding noise in the difference quotient, which
    /// grows with the objective's size); a direction whose segment changes
    /// the kink pattern is replaced by another.
    #[allow(clippy::too_many_arguments)]
    fn check_gradient(
        m: &Model,
        b: &Batch,
        g: &[f32],
        dy: &[f32],
        ws: &mut Workspace,
        loss: &Objective<'_>,
        seed: u64,
        atol: f64,
    ) -> Result<(), String> {
        let mut rng = Rng::new(seed);
        // f32 losses: a step of 3e-3 keeps the rounding noise of (lp - lm) / 2 eps
        // well inside the tolerance (at 1e-3 it reached it); the ReLU pattern
        // check below keeps the segment on one linear piece.
        let eps = 3e-3;
        let mut probe = m.clone();
        for t in m.layout().tensors() {
            let base = m.params()[t.range()].to_vec();
            let mut checked = 0;
            for _attempt in 0..40 {
                let mut v: Vec<f64> = (0..t.len()).map(|_| rng.normal()).collect();
                let nv = v.iter().map(|x| x * x).sum::<f64>().sqrt();
                v.iter_mut().for_each(|x| *x /= nv);
                let an: f64 = v.iter().zip(&g[t.range()]).map(|(a, b)| a * *b as f64).sum();
                let set = |probe: &mut Model, sign: f64| {
                    for (i, o) in t.range().enumerate() {
                        probe.params_mut()[o] = (base[i] as f64 + sign * eps * v[i]) as f32;
                    }
                };
                set(&mut probe, 1.0);
                let (lp, pattern_plus) = loss(&probe, b, ws);
                set(&mut probe, -1.0);
                let (lm, pattern_minus) = loss(&probe, b, ws);
                probe.params_mut()[t.range()].copy_from_slice(&base);
                if pattern_plus != pattern_minus {
                    continue; // the segment crosses a relu kink: pick another direction
                }
                let fd = (lp - lm) / (2.0 * eps);
                if (fd - an).abs() > 1e-2 * fd.abs().max(an.abs()) + atol {
                    return Err(format!("{}: analytic {an:e} vs finite difference {fd:e}", t.name));
                }
                checked += 1;
                if checked == 2 {
                    break;
                }
            }
            if checked == 0 {
                return Err(format!("{}: every probe direction crossed a relu kink", t.name));
            }
        }
        // The avatar-pose input (what a free-running forecast feeds back).
        let mut v: Vec<f64> = (0..b.y.len()).map(|_| rng.normal()).collect();
        let nv = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        v.iter_mut().for_each(|x| *x /= nv);
        let an: f64 = v.iter().zip(dy).map(|(a, b)| a * *b as f64).sum();
        let shifted = |sign: f64| {
            let mut bb = Batch {
                seq: b.seq,
                x: b.x.clone(),
                y: b.y.clone(),
                xh: b.xh.clone(),
                yh: b.yh.clone(),
                target: b.target.clone(),
            };
            for (y, d) in bb.y.iter_mut().zip(&v) {
                *y = (*y as f64 + sign * eps * d) as f32;
            }
            bb
        };
        let fd = (loss(m, &shifted(1.0), ws).0 - loss(m, &shifted(-1.0), ws).0) / (2.0 * eps);
        if (fd - an).abs() > 1e-2 * fd.abs().max(an.abs()) + atol {
            return Err(format!("avatar_pose input: analytic {an:e} vs finite difference {fd:e}"));
        }
        Ok(())
    }

    /// Whole-model gradient property: every kind, both variants, several
    /// seeds and batch shapes.
    #[test]
    fn whole_model_gradients_match_finite_differences() {
        for (seed, batch, time) in [(1u64, 1usize, 9usize), (2, 2, 6), (3, 3, 4)] {
            for m in all_models(seed, 0.4) {
                let b = Batch::random(batch, time, seed + 100);
                let c = m.config();
                check_model(&m, &b, seed + 200)
                    .unwrap_or_else(|e| panic!("{} {} residual {} seed {seed}: {e}", c.kind, c.variant(), c.residual));
            }
        }
    }

    /// Dropout's backward: every kind, both variants (the TCN blocks'
    /// activations; between the two LSTM layers), random shapes and masks,
    /// through the finite differences of the same masked forward; the masks
    /// drop (the forecast differs from the undropped one); a bad rate is
    /// refused.
    #[test]
    fn dropout_gradients_match_finite_differences() {
        for (seed, batch, time, rate) in [(1u64, 1usize, 9usize, 0.3f32), (2, 2, 6, 0.5), (3, 3, 5, 0.1)] {
            let drop = Some(Dropout { rate, seed: seed + 40 });
            for m in all_models(seed, 0.4) {
                let b = Batch::random(batch, time, seed + 100);
                let c = m.config();
                check_model_with(&m, &b, &[], drop, seed + 200)
                    .unwrap_or_else(|e| panic!("{} {} residual {} seed {seed}: {e}", c.kind, c.variant(), c.residual));
                let mut ws = Workspace::new();
                let (mut plain, mut dropped) = (vec![0.0f32; b.target.len()], vec![0.0f32; b.target.len()]);
                let k = dram_kernels::kernels();
                m.forward(k, b.seq, &b.inputs(), &mut ws, &mut plain).unwrap();
                ws.set_dropout(drop);
                m.forward(k, b.seq, &b.inputs(), &mut ws, &mut dropped).unwrap();
                assert_ne!(plain, dropped, "{} {}: dropout changed nothing", c.kind, c.variant());
            }
        }
        let b = Batch::random(1, 4, 3);
        let mut ws = Workspace::new();
        let mut out = vec![0.0f32; b.target.len()];
        let tcn = random_model(Kind::Dram, Variant::Tcn, 3);
        ws.set_dropout(Some(Dropout { rate: 1.0, seed: 1 }));
        let e = tcn.forward(dram_kernels::kernels(), b.seq, &b.inputs(), &mut ws, &mut out).unwrap_err();
        assert!(e.to_string().contains("dropout rate must be in [0, 1)"), "{e}");
    }

    #[test]
    fn gradient_check_rejects_a_dropped_zm_path() {
        for variant in [Variant::Tcn, Variant::Lstm] {
            for kind in [Kind::Dram, Kind::DramNoAttention] {
                let m = random_model(kind, variant, 5);
                let b = Batch::random(2, 6, 6);
                assert!(check_model(&m, &b, 7).is_ok());
                let err = mutation::with(|| check_model(&m, &b, 7)).expect_err("dropped zm path not caught");
                assert!(err.starts_with("monadic."), "{kind} {variant}: {err}");
            }
        }
    }

    /// A shift of `zm` as the dyadic network reads it: `f_d`'s input holds
    /// `zm + shift[b]` at every step of sequence `b`, `zm` itself and the
    /// monadic network are untouched, the forecast changes, an empty shift
    /// is the plain forward, and the gradients still match finite
    /// differences. Other kinds, a wrong length and a NaN are refused by name.
    #[test]
    fn a_shift_of_zm_reaches_the_dyadic_network_only() {
        let k = dram_kernels::kernels();
        let (bs, t, p) = (2usize, 5usize, 8usize);
        for variant in [Variant::Tcn, Variant::Lstm] {
            for kind in Kind::ALL {
                let m = random_model(kind, variant, 11);
                let b = Batch::random(bs, t, 12);
                let shift: Vec<f32> = (0..bs * p).map(|i| 0.3 * ((i % 5) as f32 - 2.0) + 0.1).collect();
                let (mut ws0, mut ws1) = (Workspace::new(), Workspace::new());
                let (mut out0, mut out1) = (vec![0.0f32; bs * t * p], vec![0.0f32; bs * t * p]);
                let r = m.forward_shifted(k, b.seq, &b.inputs(), &shift, &mut ws1, &mut out1);
                if !m.has_monadic_forecast() {
                    let e = r.unwrap_err().to_string();
                    assert!(e.contains("shift of zm") && e.contains("not kind"), "{kind}: {e}");
                    m.forward_shifted(k, b.seq, &b.inputs(), &[], &mut ws1, &mut out1).unwrap();
                    continue;
                }
                r.unwrap();
                m.forward(k, b.seq, &b.inputs(), &mut ws0, &mut out0).unwrap();
                assert_eq!(ws0.zm(), ws1.zm(), "{kind} {variant}: zm itself is not shifted");
                assert_ne!(out0, out1, "{kind} {variant}: the forecast reads the shift");
                let w1 = m.net_input_dim(1);
                for f in 0..bs * t {
                    for i in 0..p {
                        let (got, plain) = (ws1.net_in[1][f * w1 + w1 - p + i], ws0.net_in[1][f * w1 + w1 - p + i]);
                        assert_eq!(got, ws0.zm()[f * p + i] + shift[(f / t) * p + i], "{kind} frame {f} dim {i}");
                        assert_eq!(plain, ws0.zm()[f * p + i]);
                    }
                    assert_eq!(ws1.net_in[1][f * w1..f * w1 + w1 - p], ws0.net_in[1][f * w1..f * w1 + w1 - p]);
                }
                let mut ws2 = Workspace::new();
                let mut out2 = vec![0.0f32; bs * t * p];
                m.forward_shifted(k, b.seq, &b.inputs(), &[], &mut ws2, &mut out2).unwrap();
                assert_eq!(out2, out0, "{kind}: an empty shift is the plain forward");
                check_model_shifted(&m, &b, &shift, 13).unwrap_or_else(|e| panic!("{kind} {variant}: {e}"));
                let e = m.forward_shifted(k, b.seq, &b.inputs(), &shift[1..], &mut ws1, &mut out1).unwrap_err();
                assert!(e.to_string().contains("zm_shift") && e.to_string().contains("15"), "{e}");
                let mut nan = shift.clone();
                nan[3] = f32::NAN;
                let e = m.forward_shifted(k, b.seq, &b.inputs(), &nan, &mut ws1, &mut out1).unwrap_err();
                assert!(e.to_string().contains("zm_shift") && e.to_string().contains("index 3"), "{e}");
            }
        }
    }

    #[test]
    fn backward_is_repeatable_and_accumulates() {
        let m = random_model(Kind::Dram, Variant::Tcn, 9);
        let b = Batch::random(2, 7, 10);
        let (g1, _) = grads(&m, &b);
        let (g2, _) = grads(&m, &b);
        assert_eq!(g1, g2, "repeated backward passes must agree exactly");
        // Accumulation: backward into a buffer holding g1 gives 2 g1.
        let k = dram_kernels::kernels();
        let mut ws = Workspace::new();
        let mut out = vec![0.0f32; b.target.len()];
        m.forward(k, b.seq, &b.inputs(), &mut ws, &mut out).unwrap();
        let dims = LossDims::new(2, 7, 8);
        let mut dout = vec![0.0f32; out.len()];
        mse_backward(dims, &out, &b.target, None, 1.0, &mut dout, None).unwrap();
        let mut g = g1.clone();
        m.backward(k, b.seq, &mut ws, &dout, &mut g, None).unwrap();
        for (a, b) in g.iter().zip(&g1) {
            assert!((a - 2.0 * b).abs() <= 1e-6 * b.abs() + 1e-9, "{a} vs 2 x {b}");
        }
    }

    /// A gradient at `zm`: only the kinds with a monadic forecast take it,
    /// of the right length; it reaches the monadic network's parameters
    /// only (the loss on `zm` does not depend on `f_d`); its scale is
    /// checked by finite differences in
    /// `extra_gradients_match_finite_differences_of_functionals_of_zm_delta_zd`.
    #[test]
    fn a_gradient_at_zm_reaches_the_monadic_network_only() {
        let k = dram_kernels::kernels();
        for kind in Kind::ALL {
            let m = random_model(kind, Variant::Tcn, 3);
            let b = Batch::random(2, 5, 4);
            let mut ws = Workspace::new();
            let mut out = vec![0.0f32; b.target.len()];
            m.forward(k, b.seq, &b.inputs(), &mut ws, &mut out).unwrap();
            let zero = vec![0.0f32; out.len()];
            let dzm: Vec<f32> = (0..out.len()).map(|i| (i % 7) as f32 - 3.0).collect();
            let mut g = vec![0.0f32; m.params().len()];
            let r = m.backward_with(
                k,
                b.seq,
                &mut ws,
                &zero,
                ExtraGrads { dzm: Some(&dzm), ..ExtraGrads::default() },
                &mut g,
                None,
            );
            assert_eq!(m.has_monadic_forecast(), matches!(kind, Kind::Dram | Kind::DramNoAttention), "{kind}");
            if !m.has_monadic_forecast() {
                assert!(r.unwrap_err().to_string().contains("not kind"), "{kind}");
                continue;
            }
            r.unwrap();
            let f_m = m.offsets[1];
            assert!(g[..f_m].iter().any(|&v| v != 0.0), "{kind}: f_m gets a gradient");
            assert!(g[f_m..].iter().all(|&v| v == 0.0), "{kind}: f_d gets none");
            let short = ExtraGrads { dzm: Some(&dzm[1..]), ..ExtraGrads::default() };
            let e = m.backward_with(k, b.seq, &mut ws, &zero, short, &mut g, None).unwrap_err();
            assert!(e.to_string().contains("dzm"), "{e}");
        }
    }

    /// A gradient at `delta`: DRAM only, of the right length; it reaches
    /// both networks (delta depends on zd - zm); its scale is checked by
    /// finite differences in
    /// `extra_gradients_match_finite_differences_of_functionals_of_zm_delta_zd`.
    #[test]
    fn a_gradient_at_delta_reaches_both_networks_of_dram_only() {
        let k = dram_kernels::kernels();
        for kind in Kind::ALL {
            let m = random_model(kind, Variant::Tcn, 4);
            let b = Batch::random(2, 5, 4);
            let mut ws = Workspace::new();
            let mut out = vec![0.0f32; b.target.len()];
            m.forward(k, b.seq, &b.inputs(), &mut ws, &mut out).unwrap();
            let zero = vec![0.0f32; out.len()];
            let dd = vec![0.25f32; out.len()];
            let mut g = vec![0.0f32; m.params().len()];
            let r = m.backward_with(
                k,
                b.seq,
                &mut ws,
                &zero,
                ExtraGrads { ddelta: Some(&dd), ..ExtraGrads::default() },
                &mut g,
                None,
            );
            if kind != Kind::Dram {
                assert!(r.unwrap_err().to_string().contains("delta"), "{kind}");
                continue;
            }
            r.unwrap();
            let f_m = m.offsets[1];
            assert!(g[..f_m].iter().any(|&v| v != 0.0), "f_m gets a gradient");
            assert!(g[f_m..].iter().any(|&v| v != 0.0), "f_d gets a gradient");
            let short = ExtraGrads { ddelta: Some(&dd[1..]), ..ExtraGrads::default() };
            let e = m.backward_with(k, b.seq, &mut ws, &zero, short, &mut g, None).unwrap_err();
            assert!(e.to_string().contains("ddelta"), "{e}");
        }
    }

    /// A gradient at `zd`: only the kinds with a monadic network feeding a
    /// dyadic one take it, of the right length. For `dram_no_attention`,
    /// whose output is `zd`, it is exactly a gradient at the output; for
    /// DRAM it reaches both networks (`zd` reads `zm`). Its scale is checked
    /// by finite differences in
    /// `extra_gradients_match_finite_differences_of_functionals_of_zm_delta_zd`.
    #[test]
    fn a_gradient_at_zd_is_the_dyadic_forecasts_own() {
        let k = dram_kernels::kernels();
        for kind in Kind::ALL {
            let m = random_model(kind, Variant::Tcn, 5);
            let b = Batch::random(2, 5, 4);
            let mut ws = Workspace::new();
            let mut out = vec![0.0f32; b.target.len()];
            m.forward(k, b.seq, &b.inputs(), &mut ws, &mut out).unwrap();
            let zero = vec![0.0f32; out.len()];
            let dzd: Vec<f32> = (0..out.len()).map(|i| (i % 5) as f32 - 2.0).collect();
            let mut g = vec![0.0f32; m.params().len()];
            let extra = ExtraGrads { dzd: Some(&dzd), ..ExtraGrads::default() };
            let r = m.backward_with(k, b.seq, &mut ws, &zero, extra, &mut g, None);
            if !m.has_monadic_forecast() {
                assert!(r.unwrap_err().to_string().contains("gradient at zd"), "{kind}");
                continue;
            }
            r.unwrap();
            let f_m = m.offsets[1];
            assert!(g[..f_m].iter().any(|&v| v != 0.0), "{kind}: f_m gets a gradient through zm");
            assert!(g[f_m..].iter().any(|&v| v != 0.0), "{kind}: f_d gets a gradient");
            if kind == Kind::DramNoAttention {
                assert_eq!(ws.zd(), &out[..], "zd is the output");
                let mut want = vec![0.0f32; m.params().len()];
                m.backward(k, b.seq, &mut ws, &dzd, &mut want, None).unwrap();
                assert_eq!(g, want, "a gradient at zd is one at the output");
            }
            let short = ExtraGrads { dzd: Some(&dzd[1..]), ..ExtraGrads::default() };
            let e = m.backward_with(k, b.seq, &mut ws, &zero, short, &mut g, None).unwrap_err();
            assert!(e.to_string().contains("dzd"), "{e}");
        }
    }

    /// Weights `w` of the linear functionals `sum(w * zm)`, `sum(w * delta)`
    /// and `sum(w * zd)` of the intermediate outputs (`None`: not in the
    /// objective), each `[B, T, p]`.
    #[derive(Clone, Default)]
    struct Functionals {
        zm: Option<Vec<f32>>,
        delta: Option<Vec<f32>>,
        zd: Option<Vec<f32>>,
    }

    impl Functionals {
        fn extra(&self) -> ExtraGrads<'_> {
            ExtraGrads { dzm: self.zm.as_deref(), ddelta: self.delta.as_deref(), dzd: self.zd.as_deref() }
        }
    }

    /// The MSE of the forecast plus the functionals `f` of the intermediate
    /// outputs (in f64), and the kinks there: the relu pattern and, for
    /// DRAM, the signs of `zd - zm` (`delta = tanh|zd - zm|`).
    fn loss_with_functionals(m: &Model, b: &Batch, f: &Functionals, ws: &mut Workspace) -> (f64, Vec<bool>) {
        let mut l = loss_shifted(m, b, &[], ws);
        let dot = |w: &Option<Vec<f32>>, x: &[f32]| {
            w.as_ref().map_or(0.0, |w| w.iter().zip(x).map(|(&a, &b)| a as f64 * b as f64).sum::<f64>())
        };
        l += dot(&f.zm, ws.zm()) + dot(&f.delta, ws.delta()) + dot(&f.zd, ws.zd());
        let mut pattern = ws.relu_pattern();
        if m.config().kind == Kind::Dram {
            pattern.extend(ws.zd().iter().zip(ws.zm()).map(|(d, m)| d > m));
        }
        (l, pattern)
    }

    /// The analytic gradient of [`loss_with_functionals`] of `f`, its
    /// extra gradients passed to [`Model::backward_with`] as `given` says.
    fn grads_with_functionals(m: &Model, b: &Batch, given: &Functionals) -> (Vec<f32>, Vec<f32>) {
        let k = dram_kernels::kernels();
        let mut ws = Workspace::new();
        let mut out = vec![0.0f32; b.target.len()];
        m.forward(k, b.seq, &b.inputs(), &mut ws, &mut out).unwrap();
        let mut dout = vec![0.0f32; out.len()];
        mse_backward(LossDims::new(b.seq.batch, b.seq.time, 8), &out, &b.target, None, 1.0, &mut dout, None).unwrap();
        let mut g = vec![0.0f32; m.params().len()];
        let mut dy = vec![0.0f32; b.y.len()];
        m.backward_with(k, b.seq, &mut ws, &dout, given.extra(), &mut g, Some(&mut dy)).unwrap();
        (g, dy)
    }

    /// The finite-difference check of the objective `f` against the
    /// gradient computed with the extra gradients `given`.
    fn check_functionals(m: &Model, b: &Batch, f: &Functionals, given: &Functionals, seed: u64) -> Result<(), String> {
        let (g, dy) = grads_with_functionals(m, b, given);
        let loss = |m: &Model, b: &Batch, ws: &mut Workspace| loss_with_functionals(m, b, f, ws);
        // The objective (about -3.6 here, against an MSE below 1) carries
        // more f32 rounding into (lp - lm) / 2 eps: 3.7e-4 of it on the
        // scalar tier along a direction whose derivative is 9e-4. A doubled
        // or dropped extra gradient is off by 1e-2 or more.
        check_gradient(m, b, &g, &dy, &mut Workspace::new(), &loss, seed, 1e-3)
    }

    /// The scale of the extra gradients: `dzm`, `ddelta` and `dzd` are the
    /// gradients of `sum(w * zm)`, `sum(w * delta)` and `sum(w * zd)` (random
    /// `w`), each with the MSE of the output and all three together, by
    /// central differences of the f32 model (loss in f64, [`check_model`]'s
    /// tolerance) through every parameter tensor and the avatar-pose input:
    /// DRAM and DRAM w/o attention, TCN and LSTM, plain and residual. An
    /// extra gradient passed at twice its scale, or not at all, fails it.
    #[test]
    fn extra_gradients_match_finite_differences_of_functionals_of_zm_delta_zd() {
        let mut rng = Rng::new(31);
        let n = 2 * 5 * 8;
        let mut w = || Some(rng.vec_f32(n, -0.3, 0.3));
        let (wm, wd, wz) = (w(), w(), w());
        for variant in [Variant::Tcn, Variant::Lstm] {
            for kind in [Kind::Dram, Kind::DramNoAttention] {
                for residual in [false, true] {
                    let mut c = tiny(kind, variant);
                    c.residual = residual;
                    let m = model_of(c, 31, 0.4);
                    let b = Batch::random(2, 5, 31);
                    let dram = kind == Kind::Dram;
                    if dram {
                        // Seeds with every |zd - zm| away from the kink of
                        // delta = tanh|zd - zm|: an element within a step's
                        // reach of 0 makes nearly every direction cross it.
                        let (mut ws, mut out) = (Workspace::new(), vec![0.0f32; n]);
                        m.forward(dram_kernels::kernels(), b.seq, &b.inputs(), &mut ws, &mut out).unwrap();
                        assert!(ws.zd().iter().zip(ws.zm()).all(|(d, m)| (d - m).abs() > 0.03), "{variant} {residual}");
                    }
                    let mut cases = vec![
                        ("zm", Functionals { zm: wm.clone(), ..Functionals::default() }),
                        ("zd", Functionals { zd: wz.clone(), ..Functionals::default() }),
                    ];
                    if dram {
                        cases.push(("delta", Functionals { delta: wd.clone(), ..Functionals::default() }));
                    }
                    let all =
                        Functionals { zm: wm.clone(), delta: if dram { wd.clone() } else { None }, zd: wz.clone() };
                    cases.push(("all three", all));
                    for (name, f) in &cases {
                        check_functionals(&m, &b, f, f, 34)
                            .unwrap_or_else(|e| panic!("{kind} {variant} residual {residual}, {name}: {e}"));
                    }
                    // The check sees each extra gradient's scale: twice it, or none, fails.
                    for (name, f) in cases.iter().filter(|(n, _)| *n != "all three") {
                        let twice = |v: &Option<Vec<f32>>| v.as_ref().map(|v| v.iter().map(|x| 2.0 * x).collect());
                        let doubled = Functionals { zm: twice(&f.zm), delta: twice(&f.delta), zd: twice(&f.zd) };
                        for (what, given) in [("doubled", doubled), ("dropped", Functionals::default())] {
                            assert!(
                                check_functionals(&m, &b, f, &given, 34).is_err(),
                                "{kind} {variant} residual {residual}: the {what} gradient at {name} passed"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn shape_and_value_errors_name_the_stream() {
        let m = random_model(Kind::EarlyFusion, Variant::Tcn, 1);
        let b = Batch::random(1, 5, 2);
        let k = dram_kernels::kernels();
        let mut ws = Workspace::new();
        let mut out = vec![0.0f32; 40];
        let mut bad = b.inputs();
        bad.human_pose = &b.yh[..39];
        let e = m.forward(k, b.seq, &bad, &mut ws, &mut out).unwrap_err().to_string();
        assert!(e.contains("human_pose") && e.contains("39"), "{e}");
        let mut nan = b.xh.clone();
        nan[4] = f32::NAN;
        let mut bad = b.inputs();
        bad.human_audio = &nan;
        let e = m.forward(k, b.seq, &bad, &mut ws, &mut out).unwrap_err().to_string();
        assert!(e.contains("human_audio") && e.contains("index 4"), "{e}");
        // Backward without a matching forward.
        let mut g = vec![0.0f32; m.params().len()];
        assert!(m.backward(k, SeqDims::new(2, 5), &mut Workspace::new(), &out, &mut g, None).is_err());
        // Kinds that do not read a stream accept it empty.
        let m = random_model(Kind::AvatarAudio, Variant::Lstm, 1);
        let only = Inputs { avatar_audio: &b.x, avatar_pose: &[], human_audio: &[], human_pose: &[] };
        m.forward(k, b.seq, &only, &mut ws, &mut out).unwrap();
    }

    #[test]
    fn parameter_names_follow_the_state_dict() {
        let m = Model::zeros(tiny(Kind::Dram, Variant::Tcn)).unwrap();
        let names: Vec<&str> = m.layout().tensors().iter().map(|t| t.name.as_str()).collect();
        assert_eq!(
            &names[..6],
            &[
                "monadic.blocks.0.conv1.weight",
                "monadic.blocks.0.conv1.bias",
                "monadic.blocks.0.conv2.weight",
                "monadic.blocks.0.conv2.bias",
                "monadic.blocks.0.downsample.weight",
                "monadic.blocks.0.downsample.bias",
            ]
        );
        assert_eq!(m.layout().get("monadic.blocks.0.conv1.weight").unwrap().shape, vec![4, 11, 2]);
        assert!(m.layout().get("monadic.blocks.1.downsample.weight").is_none(), "C -> C blocks have no downsample");
        assert_eq!(m.layout().get("dyadic.blocks.0.conv1.weight").unwrap().shape, vec![4, 3 + 8 + 8, 2]);
        assert_eq!(m.layout().get("dyadic.head.weight").unwrap().shape, vec![8, 4]);
        let m = Model::zeros(tiny(Kind::HumanMonadic, Variant::Lstm)).unwrap();
        let names: Vec<&str> = m.layout().tensors().iter().map(|t| t.name.as_str()).collect();
        assert_eq!(
            names,
            vec![
                "net.lstm.weight_ih_l0",
                "net.lstm.weight_hh_l0",
                "net.lstm.bias_ih_l0",
                "net.lstm.bias_hh_l0",
                "net.lstm.weight_ih_l1",
                "net.lstm.weight_hh_l1",
                "net.lstm.bias_ih_l1",
                "net.lstm.bias_hh_l1",
                "net.head.weight",
                "net.head.bias",
            ]
        );
        assert_eq!(m.layout().get("net.lstm.weight_ih_l0").unwrap().shape, vec![16, 11]);
        assert_eq!(m.layout().get("net.lstm.weight_ih_l1").unwrap().shape, vec![16, 4]);
    }

    /// Backward replays the masks of the last forward, whatever
    /// `set_dropout` says since: a gradient after dropout is switched off,
    /// or to other masks, between forward and backward is the one with the
    /// forward's masks (every kind, both variants).
    #[test]
    fn backward_replays_the_forwards_dropout_after_set_dropout() {
        let k = dram_kernels::kernels();
        let drop = Some(Dropout { rate: 0.4, seed: 21 });
        for m in all_models(6, 0.4) {
            let c = m.config();
            let b = Batch::random(2, 6, 22);
            let (want, want_dy) = grads_with(&m, &b, &[], drop);
            let (plain, _) = grads_with(&m, &b, &[], None);
            assert_ne!(want, plain, "{} {}: dropout changes the gradient", c.kind, c.variant());
            for after in [None, Some(Dropout { rate: 0.4, seed: 23 }), Some(Dropout { rate: 0.1, seed: 21 })] {
                let mut ws = Workspace::new();
                ws.set_dropout(drop);
                let mut out = vec![0.0f32; b.target.len()];
                m.forward(k, b.seq, &b.inputs(), &mut ws, &mut out).unwrap();
                ws.set_dropout(after);
                let mut dout = vec![0.0f32; out.len()];
                mse_backward(LossDims::new(2, 6, 8), &out, &b.target, None, 1.0, &mut dout, None).unwrap();
                let mut g = vec![0.0f32; m.params().len()];
                let mut dy = vec![0.0f32; b.y.len()];
                m.backward(k, b.seq, &mut ws, &dout, &mut g, Some(&mut dy)).unwrap();
                assert_eq!(g, want, "{} {} then {after:?}", c.kind, c.variant());
                assert_eq!(dy, want_dy, "{} {} then {after:?}", c.kind, c.variant());
            }
        }
    }
}
