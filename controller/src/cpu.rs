//! The CPU features this build was compiled for, checked when a process starts.
//!
//! The workspace builds for x86-64-v3 (AVX2 + FMA, `.cargo/config.toml`) so that the policy
//! forward fits the control period with room to spare. A binary built that way dies with
//! SIGILL on an older CPU, somewhere in the middle of a run; this check turns that into a
//! clear refusal before anything starts.

/// Why this build cannot run on this CPU.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CpuError {
    /// The build was compiled for x86-64-v3 and this CPU lacks these of its features.
    Lacks { missing: Vec<&'static str> },
}

impl std::fmt::Display for CpuError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CpuError::Lacks { missing } => write!(
                f,
                "this binary was built for x86-64-v3 but this CPU lacks {}; rebuild for it with \
                 RUSTFLAGS=\"-C target-cpu=native\" cargo build --release (or \
                 RUSTFLAGS=\"-C target-cpu=x86-64\" for any x86-64 CPU)",
                missing.join(", ")
            ),
        }
    }
}

impl std::error::Error for CpuError {}

/// Checks that this CPU has every x86 feature the build was compiled for. The error says
/// which are missing and how to rebuild.
pub fn check() -> Result<(), CpuError> {
    #[cfg(target_arch = "x86_64")]
    {
        let mut missing: Vec<&str> = Vec::new();
        if cfg!(target_feature = "avx") && !std::arch::is_x86_feature_detected!("avx") {
            missing.push("avx");
        }
        if cfg!(target_feature = "avx2") && !std::arch::is_x86_feature_detected!("avx2") {
            missing.push("avx2");
        }
        if cfg!(target_feature = "fma") && !std::arch::is_x86_feature_detected!("fma") {
            missing.push("fma");
        }
        if !missing.is_empty() {
            return Err(CpuError::Lacks { missing });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_machine_that_built_the_tests_can_run_them() {
        // The tests run on the build machine: its CPU must pass the check it was built for.
        assert_eq!(super::check(), Ok(()));
    }

    #[test]
    fn a_missing_feature_is_named_with_the_way_to_rebuild() {
        let e = super::CpuError::Lacks {
            missing: vec!["avx2", "fma"],
        };
        assert_eq!(
            e.to_string(),
            "this binary was built for x86-64-v3 but this CPU lacks avx2, fma; rebuild for it \
             with RUSTFLAGS=\"-C target-cpu=native\" cargo build --release (or \
             RUSTFLAGS=\"-C target-cpu=x86-64\" for any x86-64 CPU)"
        );
    }
}
