//! What an embedded engineer reads off a PIL run: memory and instructions per control step.
use serde::Serialize;

use crate::elf::Sizes;

/// Control period [s].
pub const PERIOD: f64 = 0.01;
/// The clock the share of the period is given at [Hz] (an STM32F4-class Cortex-M4F).
pub const CLOCK_HZ: f64 = 168.0e6;

/// p50, p99 and max of a sample (nearest rank); zeros for an empty one.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Percentiles {
    pub p50: u64,
    pub p99: u64,
    pub max: u64,
}

impl Percentiles {
    pub fn of(values: &[u32]) -> Percentiles {
        if values.is_empty() {
            return Percentiles::default();
        }
        let mut v = values.to_vec();
        v.sort_unstable();
        let rank = |q: f64| {
            let i = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
            u64::from(v[i])
        };
        Percentiles {
            p50: rank(0.50),
            p99: rank(0.99),
            max: u64::from(v[v.len() - 1]),
        }
    }
}

/// Share of the control period that `instructions` take at [`CLOCK_HZ`], counting one cycle
/// per instruction [%] (a lower bound: loads, divides and flash wait states cost more).
pub fn period_share_percent(instructions: u64) -> f64 {
    instructions as f64 / CLOCK_HZ / PERIOD * 100.0
}

/// The firmware's memory: section sizes, the policies' share of flash, stack.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Memory {
    pub sections: Sizes,
    /// text + rodata + data image [bytes].
    pub flash: u64,
    /// data + bss [bytes].
    pub ram: u64,
    /// Bytes of the embedded policy files (in rodata).
    pub policy_bytes: u64,
    /// Deepest stack use measured on the target (painted at boot) [bytes].
    pub stack_high_water: u64,
    /// Stack available (RAM left after data and bss) [bytes].
    pub stack_size: u64,
}

impl Memory {
    pub fn new(sections: Sizes, policy_bytes: u64) -> Memory {
        Memory {
            sections,
            flash: sections.flash(),
            ram: sections.ram(),
            policy_bytes,
            ..Memory::default()
        }
    }
}
