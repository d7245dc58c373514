//! Which instruction set the network's kernels run on.
//!
//! Every path computes the same bits (see [`super::kernels`]), so the choice is about speed
//! only: by default the best one the CPU has, detected once. A process can fix another with
//! [`set_default`] (`uwhunt` does so from the `UWHUNT_ISA` environment variable), and a
//! thread can run a closure on a given path with [`with`] (the tests force every path so).

use std::cell::Cell;
use std::sync::atomic::{AtomicU8, Ordering};

/// An instruction set the kernels are compiled for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Isa {
    /// One element at a time, `libm::fmaf`: the reference, on every architecture.
    Scalar,
    /// x86-64 SSE2, four lanes; its fma is emulated exactly through f64.
    Sse2,
    /// x86-64 AVX2 with FMA3, eight lanes.
    Avx2,
    /// x86-64 AVX-512F, sixteen lanes.
    Avx512,
}

/// A path that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IsaError {
    #[error("unknown instruction set {0:?} (known: auto, scalar, sse2, avx2, avx512)")]
    Unknown(String),
    #[error("this CPU cannot run the {isa} kernels: it lacks {lacks} (it can run: {can})")]
    Unsupported {
        isa: &'static str,
        lacks: &'static str,
        can: String,
    },
}

impl Isa {
    /// Every path, slowest first.
    pub const ALL: [Isa; 4] = [Isa::Scalar, Isa::Sse2, Isa::Avx2, Isa::Avx512];

    pub fn name(self) -> &'static str {
        match self {
            Isa::Scalar => "scalar",
            Isa::Sse2 => "sse2",
            Isa::Avx2 => "avx2",
            Isa::Avx512 => "avx512",
        }
    }

    /// What the CPU must have for this path.
    pub fn requires(self) -> &'static str {
        match self {
            Isa::Scalar => "nothing",
            Isa::Sse2 => "x86-64 (sse2)",
            Isa::Avx2 => "avx2 and fma",
            Isa::Avx512 => "avx512f",
        }
    }

    /// Whether this CPU can run the path.
    pub fn supported(self) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            match self {
                Isa::Scalar | Isa::Sse2 => true,
                Isa::Avx2 => {
                    std::arch::is_x86_feature_detected!("avx2")
                        && std::arch::is_x86_feature_detected!("fma")
                }
                Isa::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            self == Isa::Scalar
        }
    }

    /// The paths this CPU can run, slowest first.
    pub fn available() -> Vec<Isa> {
        Isa::ALL.into_iter().filter(|i| i.supported()).collect()
    }

    /// The fastest path this CPU can run.
    pub fn best() -> Isa {
        Isa::ALL
            .into_iter()
            .rev()
            .find(|i| i.supported())
            .unwrap_or(Isa::Scalar)
    }

    /// Parses a name; `auto` (or an empty string) is `None`, the detected best.
    pub fn parse(s: &str) -> Result<Option<Isa>, IsaError> {
        let t = s.trim().to_ascii_lowercase();
        if t.is_empty() || t == "auto" {
            return Ok(None);
        }
        Isa::ALL
            .into_iter()
            .find(|i| i.name() == t)
            .map(Some)
            .ok_or_else(|| IsaError::Unknown(s.to_string()))
    }

    /// `self` if the CPU can run it, the reason otherwise.
    pub fn checked(self) -> Result<Isa, IsaError> {
        if self.supported() {
            Ok(self)
        } else {
            Err(IsaError::Unsupported {
                isa: self.name(),
                lacks: self.requires(),
                can: Isa::available()
                    .iter()
                    .map(|i| i.name())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
        }
    }

    fn from_u8(v: u8) -> Isa {
        Isa::ALL[usize::from(v).min(3)]
    }
}

impl std::fmt::Display for Isa {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

const UNSET: u8 = u8::MAX;
static DEFAULT: AtomicU8 = AtomicU8::new(UNSET);

thread_local! {
    static FORCED: Cell<Option<Isa>> = const { Cell::new(None) };
}

/// The path the kernels run on in this thread now.
pub fn active() -> Isa {
    if let Some(isa) = FORCED.with(Cell::get) {
        return isa;
    }
    match DEFAULT.load(Ordering::Relaxed) {
        UNSET => {
            let best = Isa::best();
            DEFAULT.store(best as u8, Ordering::Relaxed);
            best
        }
        v => Isa::from_u8(v),
    }
}

/// Sets the process's path (`None`: the detected best). Refused if the CPU cannot run it.
pub fn set_default(isa: Option<Isa>) -> Result<Isa, IsaError> {
    let isa = isa.unwrap_or_else(Isa::best).checked()?;
    DEFAULT.store(isa as u8, Ordering::Relaxed);
    Ok(isa)
}

/// Runs `f` with this thread's kernels on `isa` (restored afterwards, also on a panic).
/// Refused if the CPU cannot run it.
pub fn with<R>(isa: Isa, f: impl FnOnce() -> R) -> Result<R, IsaError> {
    let isa = isa.checked()?;
    struct Restore(Option<Isa>);
    impl Drop for Restore {
        fn drop(&mut self) {
            FORCED.with(|c| c.set(self.0));
        }
    }
    let _restore = Restore(FORCED.with(|c| c.replace(Some(isa))));
    Ok(f())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_and_unsupported_paths_are_refused() {
        for isa in Isa::ALL {
            assert_eq!(Isa::parse(isa.name()), Ok(Some(isa)));
        }
        assert_eq!(Isa::parse("AVX2"), Ok(Some(Isa::Avx2)));
        assert_eq!(Isa::parse("auto"), Ok(None));
        assert!(matches!(Isa::parse("neon"), Err(IsaError::Unknown(_))));
        assert!(Isa::Scalar.supported() && Isa::best().supported());
        for isa in Isa::ALL {
            assert_eq!(with(isa, active).is_ok(), isa.supported(), "{isa}");
            if isa.supported() {
                assert_eq!(with(isa, active), Ok(isa));
            } else {
                let e = with(isa, active).expect_err("unsupported");
                assert!(e.to_string().contains(isa.requires()), "{e}");
            }
        }
        // Nested and restored.
        let outer = active();
        let inner = with(Isa::Scalar, || (active(), with(Isa::best(), active)));
        assert_eq!(inner, Ok((Isa::Scalar, Ok(Isa::best()))));
        assert_eq!(active(), outer);
    }
}
