//! What a run is, as both the launcher that starts it ([`crate::launcher`]) and the writers
//! that describe it ([`crate::outputs`]) name it: which controller stands in the loop and
//! which key it trusts.
use std::path::PathBuf;

/// What stands where the controller process stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ControllerKind {
    /// `controller run`: the control core on this machine (software in the loop).
    Sil,
    /// `pil-bridge run`: the control core as firmware on a Cortex-M4F under QEMU
    /// (processor in the loop); the bridge starts QEMU.
    Pil,
}

impl ControllerKind {
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Sil => "sil",
            ControllerKind::Pil => "pil",
        }
    }
}

/// The key a run's controller trusts (`[policies] trust`), as summary.json and the report
/// name it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TrustPlan {
    pub file: PathBuf,
    pub key_id: String,
}
