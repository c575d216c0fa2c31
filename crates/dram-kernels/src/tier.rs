//! Instruction-set tiers, their run-time detection and the one-time choice.
//!
//! `wide` picks its instruction set at compile time only, so a plain
//! `cargo build --release` would run SSE2 code whatever CPU it meets. This
//! module detects the CPU's features once, at the first kernel call, and picks
//! the best tier; the `DRAM_SIMD` environment variable forces one
//! (`scalar`, `portable`, `avx2`, `avx512`, `avx512vnni`). A forced tier the CPU lacks falls
//! back to the best supported tier below it, and [`Selection::note`] says so.

use std::sync::OnceLock;

/// The environment variable that forces a tier.
pub const TIER_ENV: &str = "DRAM_SIMD";

/// An instruction-set tier, from slowest to fastest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Tier {
    /// The naive scalar reference kernels (libm activations, naive GEMM).
    Scalar,
    /// `wide` vectors as compiled for the target (SSE2 on x86-64, NEON on
    /// aarch64); GEMM by `matrixmultiply`.
    Portable,
    /// AVX2 + FMA (+ F16C), 8 lanes, entered through `#[target_feature]`.
    Avx2,
    /// AVX-512F (+ AVX2, FMA), 16 lanes, entered through `#[target_feature]`.
    Avx512,
    /// AVX-512 with VNNI (+ AVX-512VL): the f32 kernels of [`Tier::Avx512`],
    /// and the int8 products on `vpdpbusd` (one instruction for the three of
    /// AVX2's `vpmaddubsw`, `vpmaddwd`, `vpaddd`; the same integers).
    Avx512Vnni,
}

impl Tier {
    /// All tiers, slowest first.
    pub const ALL: [Tier; 5] = [Tier::Scalar, Tier::Portable, Tier::Avx2, Tier::Avx512, Tier::Avx512Vnni];

    /// The name used by `DRAM_SIMD` and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Tier::Scalar => "scalar",
            Tier::Portable => "portable",
            Tier::Avx2 => "avx2",
            Tier::Avx512 => "avx512",
            Tier::Avx512Vnni => "avx512vnni",
        }
    }

    /// Parses a tier name (case-insensitive, surrounding white space ignored).
    pub fn from_name(name: &str) -> Option<Tier> {
        let n = name.trim().to_ascii_lowercase();
        Tier::ALL.into_iter().find(|t| t.name() == n)
    }

    /// Whether this CPU can run the tier.
    pub fn is_supported(self) -> bool {
        match self {
            Tier::Scalar | Tier::Portable => true,
            Tier::Avx2 => detect_avx2(),
            Tier::Avx512 => detect_avx512(),
            Tier::Avx512Vnni => detect_avx512_vnni(),
        }
    }

    /// The SIMD width of the tier in f32 lanes (1 for the scalar tier).
    pub fn lanes(self) -> usize {
        match self {
            Tier::Scalar => 1,
            Tier::Portable => 8,
            Tier::Avx2 => 8,
            Tier::Avx512 | Tier::Avx512Vnni => 16,
        }
    }
}

impl core::fmt::Display for Tier {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(target_arch = "x86_64")]
fn detect_avx2() -> bool {
    std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("fma")
        && std::arch::is_x86_feature_detected!("f16c")
}

#[cfg(not(target_arch = "x86_64"))]
fn detect_avx2() -> bool {
    false
}

#[cfg(target_arch = "x86_64")]
fn detect_avx512() -> bool {
    detect_avx2() && std::arch::is_x86_feature_detected!("avx512f")
}

#[cfg(not(target_arch = "x86_64"))]
fn detect_avx512() -> bool {
    false
}

#[cfg(target_arch = "x86_64")]
fn detect_avx512_vnni() -> bool {
    detect_avx512()
        && std::arch::is_x86_feature_detected!("avx512vl")
        && std::arch::is_x86_feature_detected!("avx512vnni")
}

#[cfg(not(target_arch = "x86_64"))]
fn detect_avx512_vnni() -> bool {
    false
}

/// The tiers this CPU supports, slowest first.
pub fn supported_tiers() -> Vec<Tier> {
    Tier::ALL.into_iter().filter(|t| t.is_supported()).collect()
}

/// The best tier this CPU supports.
pub fn best_tier() -> Tier {
    Tier::ALL.into_iter().rev().find(|t| t.is_supported()).unwrap_or(Tier::Scalar)
}

/// The outcome of the one-time tier choice.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Selection {
    /// The tier every dispatched kernel runs.
    pub tier: Tier,
    /// The value of `DRAM_SIMD`, if it was set.
    pub requested: Option<String>,
    /// Why the tier differs from the request, if it does.
    pub note: Option<String>,
}

/// Chooses a tier from an optional request (the value of `DRAM_SIMD`).
pub fn choose(requested: Option<&str>) -> Selection {
    let best = best_tier();
    let Some(req) = requested.filter(|r| !r.trim().is_empty()) else {
        return Selection { tier: best, requested: None, note: None };
    };
    match Tier::from_name(req) {
        None => Selection {
            tier: best,
            requested: Some(req.to_string()),
            note: Some(format!(
                "{TIER_ENV}={req:?} is not a tier (expected one of scalar, portable, avx2, avx512, avx512vnni); using {best}"
            )),
        },
        Some(t) if t.is_supported() => Selection { tier: t, requested: Some(req.to_string()), note: None },
        Some(t) => {
            let fallback = Tier::ALL.into_iter().rev().find(|c| *c < t && c.is_supported()).unwrap_or(Tier::Scalar);
            Selection {
                tier: fallback,
                requested: Some(req.to_string()),
                note: Some(format!("{TIER_ENV}={req:?}: this CPU does not support {t}; using {fallback}")),
            }
        }
    }
}

static SELECTION: OnceLock<Selection> = OnceLock::new();

/// The process-wide tier choice, made once from `DRAM_SIMD` and the CPU.
pub fn selection() -> &'static Selection {
    SELECTION.get_or_init(|| {
        let env = std::env::var(TIER_ENV).ok();
        choose(env.as_deref())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for t in Tier::ALL {
            assert_eq!(Tier::from_name(t.name()), Some(t));
            assert_eq!(Tier::from_name(&format!(" {} ", t.name().to_uppercase())), Some(t));
        }
        assert_eq!(Tier::from_name("sse9"), None);
    }

    #[test]
    fn scalar_and_portable_are_always_supported() {
        let s = supported_tiers();
        assert!(s.contains(&Tier::Scalar) && s.contains(&Tier::Portable));
        assert!(s.contains(&best_tier()));
    }

    #[test]
    fn choose_honours_supported_requests_and_explains_others() {
        assert_eq!(choose(None).tier, best_tier());
        assert_eq!(choose(Some("")).tier, best_tier());
        for t in supported_tiers() {
            let s = choose(Some(t.name()));
            assert_eq!(s.tier, t);
            assert_eq!(s.note, None);
        }
        let bad = choose(Some("sse9"));
        assert_eq!(bad.tier, best_tier());
        assert!(bad.note.unwrap().contains("sse9"));
        for t in Tier::ALL.into_iter().filter(|t| !t.is_supported()) {
            let s = choose(Some(t.name()));
            assert!(s.tier < t);
            assert!(s.note.unwrap().contains(t.name()));
        }
    }

    /// When CI forces a tier (`DRAM_SIMD=avx2 cargo test ...`), the tier the
    /// kernels run must be that tier: a silent fallback fails the run.
    #[test]
    fn forced_tier_is_the_tier_used() {
        if let Ok(req) = std::env::var(TIER_ENV) {
            let want = Tier::from_name(&req).unwrap_or_else(|| panic!("{TIER_ENV}={req:?} is not a tier name"));
            assert!(want.is_supported(), "{TIER_ENV}={req}: this CPU does not support it; do not force it here");
            assert_eq!(selection().tier, want, "forced tier was not the tier used");
            assert_eq!(crate::kernels().tier(), want);
        }
    }
}
