//! Model configuration: the kind (which streams feed which network), the
//! temporal-network variant and its sizes, and the stream dimensions. This is
//! the `dram.config` object of MODEL.md's weight file.

use crate::error::ModelError;
use crate::json::Json;

/// The seven model kinds of MODEL.md (the paper's Table 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    /// `net([x])`: the avatar's own audio only.
    AvatarAudio,
    /// `net([x; y])`: the avatar's audio and pose history.
    AvatarMonadic,
    /// `net([xh])`: the interlocutor's audio only.
    HumanAudio,
    /// `net([xh; yh])`: the interlocutor's audio and pose.
    HumanMonadic,
    /// `net([xh; yh; x; y])`: all four streams, one network.
    EarlyFusion,
    /// Monadic and dyadic networks, output `zd` (no attention).
    DramNoAttention,
    /// DRAM: `y = (1 - delta) zm + delta zd`, `delta = tanh|zd - zm|`.
    Dram,
}

impl Kind {
    /// All kinds, in the order of the paper's Table 1.
    pub const ALL: [Kind; 7] = [
        Kind::HumanAudio,
        Kind::HumanMonadic,
        Kind::AvatarAudio,
        Kind::AvatarMonadic,
        Kind::EarlyFusion,
        Kind::DramNoAttention,
        Kind::Dram,
    ];

    /// The MODEL.md name, e.g. `"dram_no_attention"`.
    pub fn name(self) -> &'static str {
        match self {
            Kind::AvatarAudio => "avatar_audio",
            Kind::AvatarMonadic => "avatar_monadic",
            Kind::HumanAudio => "human_audio",
            Kind::HumanMonadic => "human_monadic",
            Kind::EarlyFusion => "early_fusion",
            Kind::DramNoAttention => "dram_no_attention",
            Kind::Dram => "dram",
        }
    }

    /// Parses a MODEL.md name.
    pub fn from_name(s: &str) -> Option<Kind> {
        Kind::ALL.into_iter().find(|k| k.name() == s)
    }

    /// Whether the kind has the two DRAM networks (`monadic`, `dyadic`).
    pub fn is_dyadic_pair(self) -> bool {
        matches!(self, Kind::Dram | Kind::DramNoAttention)
    }

    /// Whether the kind reads the avatar's previous pose `y_{t-1}`.
    pub fn reads_avatar_pose(self) -> bool {
        matches!(self, Kind::AvatarMonadic | Kind::EarlyFusion | Kind::DramNoAttention | Kind::Dram)
    }

    /// A human-readable label, as in the paper's table.
    pub fn label(self) -> &'static str {
        match self {
            Kind::AvatarAudio => "Avatar audio",
            Kind::AvatarMonadic => "Avatar monadic",
            Kind::HumanAudio => "Human audio",
            Kind::HumanMonadic => "Human monadic",
            Kind::EarlyFusion => "Early fusion",
            Kind::DramNoAttention => "DRAM w/o attention",
            Kind::Dram => "DRAM",
        }
    }
}

impl std::fmt::Display for Kind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The temporal network variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Variant {
    /// Dilated causal TCN (Bai et al. 2018, without weight norm).
    Tcn,
    /// Stacked LSTM (PyTorch semantics).
    Lstm,
}

impl Variant {
    /// `"tcn"` or `"lstm"`.
    pub fn name(self) -> &'static str {
        match self {
            Variant::Tcn => "tcn",
            Variant::Lstm => "lstm",
        }
    }

    /// Parses `"tcn"` / `"lstm"`.
    pub fn from_name(s: &str) -> Option<Variant> {
        match s {
            "tcn" => Some(Variant::Tcn),
            "lstm" => Some(Variant::Lstm),
            _ => None,
        }
    }
}

impl std::fmt::Display for Variant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// TCN sizes: `channels` C, `kernel` K, `levels` L (block `b` has dilation `2^b`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TcnSize {
    /// Channels `C`.
    pub channels: usize,
    /// Kernel size `K`.
    pub kernel: usize,
    /// Residual blocks `L`.
    pub levels: usize,
}

impl TcnSize {
    /// Receptive field `1 + 2 (K-1)(2^L - 1)` frames.
    pub fn receptive_field(&self) -> usize {
        1 + 2 * (self.kernel - 1) * ((1usize << self.levels) - 1)
    }
}

/// LSTM sizes: `hidden` H, `layers`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LstmSize {
    /// Hidden size `H`.
    pub hidden: usize,
    /// Stacked layers.
    pub layers: usize,
}

/// Named size presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// MODEL.md's reference sizes: TCN C 64, K 3, L 6; LSTM H 128, 2 layers.
    Paper,
    /// A quarter of the work: TCN C 32, K 3, L 5; LSTM H 64, 1 layer.
    Small,
    /// For tests and smoke runs: TCN C 8, K 2, L 2; LSTM H 8, 1 layer.
    Tiny,
}

impl Preset {
    /// Parses `"paper"`, `"small"`, `"tiny"`.
    pub fn from_name(s: &str) -> Option<Preset> {
        match s {
            "paper" => Some(Preset::Paper),
            "small" => Some(Preset::Small),
            "tiny" => Some(Preset::Tiny),
            _ => None,
        }
    }

    /// The TCN sizes of the preset.
    pub fn tcn(self) -> TcnSize {
        match self {
            Preset::Paper => TcnSize { channels: 64, kernel: 3, levels: 6 },
            Preset::Small => TcnSize { channels: 32, kernel: 3, levels: 5 },
            Preset::Tiny => TcnSize { channels: 8, kernel: 2, levels: 2 },
        }
    }

    /// The LSTM sizes of the preset.
    pub fn lstm(self) -> LstmSize {
        match self {
            Preset::Paper => LstmSize { hidden: 128, layers: 2 },
            Preset::Small => LstmSize { hidden: 64, layers: 1 },
            Preset::Tiny => LstmSize { hidden: 8, layers: 1 },
        }
    }
}

/// The sizes of the chosen variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NetSize {
    /// TCN sizes.
    Tcn(TcnSize),
    /// LSTM sizes.
    Lstm(LstmSize),
}

/// Everything that fixes a model's shape, and the metadata MODEL.md requires.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelConfig {
    /// The model kind.
    pub kind: Kind,
    /// Network sizes (and so the variant).
    pub size: NetSize,
    /// Audio feature dimension `a` (25 eGeMAPS LLDs in the paper).
    pub a: usize,
    /// Pose dimension `p = 4 J`.
    pub p: usize,
    /// Frames per second of the data the model was trained on.
    pub fps: f64,
    /// The `J = p / 4` joint names in pose order.
    pub joints: Vec<String>,
    /// Residual output (an extension of MODEL.md, key `"residual"`, written
    /// only when true): every network predicts the change from the previous
    /// pose, `o_t = y_{t-1} + g(u)_t` in normalised space, so holding the
    /// last pose is the starting point rather than something to learn. Only
    /// for kinds that read the avatar's pose.
    pub residual: bool,
}

/// Upper bounds that keep a hostile config from asking for absurd sizes
/// (each is far beyond any useful model).
const MAX_DIM: usize = 1 << 16;
const MAX_LEVELS: usize = 24;
const MAX_LAYERS: usize = 64;
const MAX_KERNEL: usize = 64;
/// Most floats of one forecasting session's convolution histories
/// ([`ModelConfig::stream_floats`]): 2^28, 1 GiB. Each bound above allows
/// far more (K 64 at L 24 is 2^30 frames of history per level), and a
/// session is made whole when it starts; the paper preset needs 32,388.
pub const MAX_STREAM_FLOATS: u128 = 1 << 28;

impl ModelConfig {
    /// Frames of input an output depends on, counting the current one: the
    /// TCN's receptive field, twice over less one for the DRAM pair (`f_d`
    /// reads `zm`, itself a window of the past). `None` for an LSTM, whose
    /// state reaches back to the first frame.
    pub fn history(&self) -> Option<usize> {
        match self.size {
            NetSize::Tcn(t) if self.kind.is_dyadic_pair() => Some(2 * t.receptive_field() - 1),
            NetSize::Tcn(t) => Some(t.receptive_field()),
            NetSize::Lstm(_) => None,
        }
    }

    /// Floats of one forecasting session's convolution histories (the ring
    /// buffers of `(K-1) d` frames per dilated convolution): per network and
    /// level `l` (dilation `2^l`), `(K-1) 2^l` frames of the level's input
    /// (the network's input width at level 0, `C` after) for the first
    /// convolution and of `C` for the second. 0 for an LSTM, whose state is
    /// `h, c` per layer.
    pub fn stream_floats(&self) -> u128 {
        let NetSize::Tcn(t) = self.size else { return 0 };
        let (k, c) = (t.kernel as u128, t.channels as u128);
        self.networks()
            .iter()
            .map(|&(_, width)| {
                (0..t.levels)
                    .map(|l| {
                        let input = if l == 0 { width as u128 } else { c };
                        (k.saturating_sub(1) << l) * (input + c)
                    })
                    .sum::<u128>()
            })
            .sum()
    }

    /// A config of `kind`, `variant` and preset sizes for `a`-dim audio and the named joints.
    pub fn new(
        kind: Kind,
        variant: Variant,
        preset: Preset,
        a: usize,
        joints: Vec<String>,
        fps: f64,
    ) -> Result<ModelConfig, ModelError> {
        let size = match variant {
            Variant::Tcn => NetSize::Tcn(preset.tcn()),
            Variant::Lstm => NetSize::Lstm(preset.lstm()),
        };
        let c = ModelConfig { kind, size, a, p: 4 * joints.len(), fps, joints, residual: false };
        c.validate()?;
        Ok(c)
    }

    /// The variant.
    pub fn variant(&self) -> Variant {
        match self.size {
            NetSize::Tcn(_) => Variant::Tcn,
            NetSize::Lstm(_) => Variant::Lstm,
        }
    }

    /// Number of joints `J = p / 4`.
    pub fn joint_count(&self) -> usize {
        self.p / 4
    }

    /// Checks every field; the error names the field and what was expected.
    pub fn validate(&self) -> Result<(), ModelError> {
        let bad = |field: &str, msg: String| Err(ModelError::Config { field: field.to_string(), message: msg });
        if self.a == 0 || self.a > MAX_DIM {
            return bad("a", format!("{} is not an audio dimension in 1..={MAX_DIM}", self.a));
        }
        if self.p == 0 || !self.p.is_multiple_of(4) || self.p > MAX_DIM {
            return bad("p", format!("{} is not a pose dimension (a positive multiple of 4 up to {MAX_DIM})", self.p));
        }
        if self.joints.len() * 4 != self.p {
            return bad("joints", format!("{} names, but p = {} needs {}", self.joints.len(), self.p, self.p / 4));
        }
        if !(self.fps.is_finite() && self.fps > 0.0 && self.fps <= 10_000.0) {
            return bad("fps", format!("{} is not a frame rate in (0, 10000]", self.fps));
        }
        if self.residual && !self.kind.reads_avatar_pose() {
            return bad("residual", format!("is only for kinds that read the avatar's pose, not {}", self.kind));
        }
        match self.size {
            NetSize::Tcn(t) => {
                if t.channels == 0 || t.channels > MAX_DIM {
                    return bad("C", format!("{} channels; expected 1..={MAX_DIM}", t.channels));
                }
                if t.kernel == 0 || t.kernel > MAX_KERNEL {
                    return bad("K", format!("kernel {}; expected 1..={MAX_KERNEL}", t.kernel));
                }
                if t.levels == 0 || t.levels > MAX_LEVELS {
                    return bad("L", format!("{} levels; expected 1..={MAX_LEVELS}", t.levels));
                }
                let floats = self.stream_floats();
                if floats > MAX_STREAM_FLOATS {
                    return bad(
                        "L",
                        format!(
                            "{} levels with K = {} and C = {} give every forecasting session {floats} floats ({:.1} \
                             GB) of convolution history, more than {MAX_STREAM_FLOATS} (1 GiB); lower L, K or C",
                            t.levels,
                            t.kernel,
                            t.channels,
                            floats as f64 * 4e-9
                        ),
                    );
                }
            }
            NetSize::Lstm(l) => {
                if l.hidden == 0 || l.hidden > MAX_DIM {
                    return bad("H", format!("hidden size {}; expected 1..={MAX_DIM}", l.hidden));
                }
                if l.layers == 0 || l.layers > MAX_LAYERS {
                    return bad("layers", format!("{} layers; expected 1..={MAX_LAYERS}", l.layers));
                }
            }
        }
        Ok(())
    }

    /// The network names and input widths of the kind, in parameter order.
    pub fn networks(&self) -> Vec<(&'static str, usize)> {
        let (a, p) = (self.a, self.p);
        match self.kind {
            Kind::AvatarAudio | Kind::HumanAudio => vec![("net", a)],
            Kind::AvatarMonadic | Kind::HumanMonadic => vec![("net", a + p)],
            Kind::EarlyFusion => vec![("net", 2 * (a + p))],
            Kind::Dram | Kind::DramNoAttention => vec![("monadic", a + p), ("dyadic", a + 2 * p)],
        }
    }

    /// The `dram.config` JSON object.
    pub fn to_json(&self) -> Json {
        let n = |v: usize| Json::Num(v as f64);
        let mut m = vec![
            ("kind".to_string(), Json::Str(self.kind.name().to_string())),
            ("variant".to_string(), Json::Str(self.variant().name().to_string())),
            ("a".to_string(), n(self.a)),
            ("p".to_string(), n(self.p)),
        ];
        match self.size {
            NetSize::Tcn(t) => {
                m.push(("C".to_string(), n(t.channels)));
                m.push(("K".to_string(), n(t.kernel)));
                m.push(("L".to_string(), n(t.levels)));
            }
            NetSize::Lstm(l) => {
                m.push(("H".to_string(), n(l.hidden)));
                m.push(("layers".to_string(), n(l.layers)));
            }
        }
        m.push(("fps".to_string(), Json::Num(self.fps)));
        m.push(("joints".to_string(), Json::Arr(self.joints.iter().map(|j| Json::Str(j.clone())).collect())));
        if self.residual {
            m.push(("residual".to_string(), Json::Bool(true)));
        }
        Json::Obj(m)
    }

    /// Reads a `dram.config` object (unknown keys are ignored).
    pub fn from_json(v: &Json) -> Result<ModelConfig, ModelError> {
        let field_err =
            |field: &str, msg: &str| ModelError::Config { field: field.to_string(), message: msg.to_string() };
        if !matches!(v, Json::Obj(_)) {
            return Err(field_err("dram.config", "is not a JSON object"));
        }
        let s = |key: &str| v.get(key).and_then(Json::as_str).ok_or_else(|| field_err(key, "missing or not a string"));
        let u = |key: &str| {
            v.get(key).and_then(Json::as_usize).ok_or_else(|| field_err(key, "missing or not a non-negative integer"))
        };
        let kind_s = s("kind")?;
        let kind = Kind::from_name(kind_s).ok_or_else(|| {
            field_err(
                "kind",
                &format!("unknown kind {kind_s:?}; expected one of {}", Kind::ALL.map(|k| k.name()).join(", ")),
            )
        })?;
        let variant_s = s("variant")?;
        let variant = Variant::from_name(variant_s)
            .ok_or_else(|| field_err("variant", &format!("unknown variant {variant_s:?}; expected tcn or lstm")))?;
        let size = match variant {
            Variant::Tcn => NetSize::Tcn(TcnSize { channels: u("C")?, kernel: u("K")?, levels: u("L")? }),
            Variant::Lstm => NetSize::Lstm(LstmSize { hidden: u("H")?, layers: u("layers")? }),
        };
        let fps = v.get("fps").and_then(Json::as_f64).ok_or_else(|| field_err("fps", "missing or not a number"))?;
        let joints = match v.get("joints") {
            Some(Json::Arr(a)) => a
                .iter()
                .map(|j| j.as_str().map(str::to_string).ok_or_else(|| field_err("joints", "contains a non-string")))
                .collect::<Result<Vec<_>, _>>()?,
            _ => return Err(field_err("joints", "missing or not an array of strings")),
        };
        let residual = match v.get("residual") {
            None | Some(Json::Bool(false)) => false,
            Some(Json::Bool(true)) => true,
            Some(_) => return Err(field_err("residual", "is not a boolean")),
        };
        let c = ModelConfig { kind, size, a: u("a")?, p: u("p")?, fps, joints, residual };
        c.validate()?;
        Ok(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn joints(n: usize) -> Vec<String> {
        (0..n).map(|i| format!("j{i}")).collect()
    }

    #[test]
    fn paper_preset_sizes_and_receptive_field() {
        assert_eq!(Preset::Paper.tcn().receptive_field(), 253);
        let c = ModelConfig::new(Kind::Dram, Variant::Tcn, Preset::Paper, 25, joints(12), 90.0).unwrap();
        assert_eq!(c.p, 48);
        assert_eq!(c.networks(), vec![("monadic", 73), ("dyadic", 121)]);
        assert_eq!(c.history(), Some(505));
        let c = ModelConfig::new(Kind::EarlyFusion, Variant::Tcn, Preset::Paper, 25, joints(12), 90.0).unwrap();
        assert_eq!(c.history(), Some(253));
        let c = ModelConfig::new(Kind::Dram, Variant::Lstm, Preset::Paper, 25, joints(12), 90.0).unwrap();
        assert_eq!(c.history(), None);
        assert_eq!(c.stream_floats(), 0);
    }

    #[test]
    fn streaming_history_is_counted_and_bounded() {
        // The paper's DRAM-TCN: K 3, C 64, 6 levels; networks of 73 and 121
        // inputs. Level 0 holds 2 frames of the input and of C, level l
        // 2^(l+1) frames of C twice.
        let c = ModelConfig::new(Kind::Dram, Variant::Tcn, Preset::Paper, 25, joints(12), 90.0).unwrap();
        let levels: u128 = (1..6).map(|l| (2u128 << l) * 128).sum();
        assert_eq!(c.stream_floats(), 2 * (73 + 64) + levels + 2 * (121 + 64) + levels);
        // A file small enough to pass the loader's size check (one channel,
        // a few thousand weights) whose sessions would each need 8.5 GB.
        let mut hostile =
            ModelConfig::new(Kind::AvatarMonadic, Variant::Tcn, Preset::Tiny, 25, joints(1), 90.0).unwrap();
        hostile.size = NetSize::Tcn(TcnSize { channels: 1, kernel: 64, levels: 24 });
        match hostile.validate() {
            Err(ModelError::Config { field, message }) => {
                assert_eq!(field, "L");
                assert!(message.contains("24 levels with K = 64 and C = 1"), "{message}");
            }
            other => panic!("{other:?}"),
        }
        // Large but within the bound (2.1 M floats), accepted.
        hostile.size = NetSize::Tcn(TcnSize { channels: 1, kernel: 2, levels: 20 });
        assert!(hostile.stream_floats() <= MAX_STREAM_FLOATS);
        hostile.validate().unwrap();
    }

    #[test]
    fn json_round_trip_for_every_kind_and_variant() {
        for kind in Kind::ALL {
            for variant in [Variant::Tcn, Variant::Lstm] {
                let c = ModelConfig::new(kind, variant, Preset::Small, 25, joints(12), 90.0).unwrap();
                let j = c.to_json();
                let text = j.to_string_compact();
                assert_eq!(ModelConfig::from_json(&Json::parse(&text).unwrap()).unwrap(), c, "{text}");
            }
        }
    }

    #[test]
    fn bad_configs_name_the_field() {
        let base = ModelConfig::new(Kind::Dram, Variant::Tcn, Preset::Tiny, 25, joints(12), 90.0).unwrap().to_json();
        let with = |key: &str, val: Json| {
            let Json::Obj(mut m) = base.clone() else { unreachable!() };
            m.retain(|(k, _)| k != key);
            m.push((key.to_string(), val));
            ModelConfig::from_json(&Json::Obj(m))
        };
        let field = |r: Result<ModelConfig, ModelError>| match r {
            Err(ModelError::Config { field, .. }) => field,
            other => panic!("expected a config error, got {other:?}"),
        };
        assert_eq!(field(with("kind", Json::Str("dramm".into()))), "kind");
        assert_eq!(field(with("p", Json::Num(47.0))), "p");
        assert_eq!(field(with("p", Json::Num(44.0))), "joints");
        assert_eq!(field(with("C", Json::Num(1e9))), "C");
        assert_eq!(field(with("fps", Json::Num(-1.0))), "fps");
        assert_eq!(field(with("L", Json::Str("6".into()))), "L");
        assert_eq!(field(with("variant", Json::Str("gru".into()))), "variant");
        assert_eq!(field(with("residual", Json::Num(1.0))), "residual");
        let r = with("residual", Json::Bool(true)).unwrap();
        assert!(r.residual);
        assert_eq!(ModelConfig::from_json(&r.to_json()).unwrap(), r);
        let mut audio_only = r.clone();
        audio_only.kind = Kind::HumanAudio;
        assert!(matches!(audio_only.validate(), Err(ModelError::Config { field, .. }) if field == "residual"));
        assert_eq!(field(ModelConfig::from_json(&Json::Arr(vec![]))), "dram.config");
        // Unknown keys are ignored.
        assert!(with("comment", Json::Str("hello".into())).is_ok());
    }
}
