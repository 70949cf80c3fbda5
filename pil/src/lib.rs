//! Processor-in-the-loop: the ttfs control core as firmware on a Cortex-M4F under QEMU
//! (`firmware/`, machine `mps2-an386`), reached over its Ethernet controller in the frames of
//! `msgs::frame`.
//!
//! - [`target`]: starts QEMU (`-icount shift=0`, the board's Ethernet on a pair of fresh unix
//!   datagram sockets), exchanges states for commands with a timeout, kills QEMU on drop.
//! - [`firmware`]: where the ELF comes from (built once, or `TTFS_FIRMWARE_ELF`).
//! - [`elf`]: flash and RAM from the ELF's section headers.
//! - [`figures`]: instructions per step, share of the period at 168 MHz, memory.
//! - [`bridge`]: `pil-bridge run`, the firmware standing where the controller process stands
//!   on the run's services (`msgs::ipc`), and the pil.json it writes.
pub mod bridge;
pub mod elf;
pub mod figures;
pub mod firmware;
pub mod target;

pub use target::{LinkError, StartError, Target, TargetConfig};
