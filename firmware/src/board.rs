//! The mps2-an386 pieces the firmware touches: CMSDK APB UART0, SysTick, the stack.
//!
//! Instruction counting: under `qemu -icount shift=0` every instruction advances the virtual
//! clock by 1 ns, and SysTick (processor clock source) counts the board's 25 MHz SYSCLK in that
//! virtual time, so one tick is 40 instructions. [`instructions_per_tick`] measures the factor
//! at boot on a loop of known length instead of assuming it, so the step counts stay right if
//! the clock or the shift changes; the resolution of one measurement is one tick.
use core::ptr::{read_volatile, write_volatile};

/// CMSDK APB UART0.
const UART0: usize = 0x4000_4000;
const UART_DATA: *mut u32 = UART0 as *mut u32;
const UART_STATE: *const u32 = (UART0 + 0x04) as *const u32;
const UART_CTRL: *mut u32 = (UART0 + 0x08) as *mut u32;
const UART_INTSTATUS: *mut u32 = (UART0 + 0x0C) as *mut u32;
const UART_BAUDDIV: *mut u32 = (UART0 + 0x10) as *mut u32;
const STATE_TX_FULL: u32 = 1 << 0;
const STATE_RX_FULL: u32 = 1 << 1;
const CTRL_TX_EN: u32 = 1 << 0;
const CTRL_RX_EN: u32 = 1 << 1;
const CTRL_RX_INT_EN: u32 = 1 << 3;
const INT_RX: u32 = 1 << 1;
/// UART0's receive interrupt on mps2-an385/an386.
const UART0_RX_IRQ: u32 = 0;
const NVIC_ISER0: *mut u32 = 0xE000_E100 as *mut u32;
const NVIC_ICPR0: *mut u32 = 0xE000_E280 as *mut u32;

/// SysTick (ARMv7-M system control space).
const SYST_CSR: *mut u32 = 0xE000_E010 as *mut u32;
const SYST_RVR: *mut u32 = 0xE000_E014 as *mut u32;
const SYST_CVR: *mut u32 = 0xE000_E018 as *mut u32;
const SYST_ENABLE: u32 = 1 << 0;
const SYST_CLKSOURCE_CPU: u32 = 1 << 2;
const SYST_MASK: u32 = 0x00FF_FFFF;

/// What an unused stack word holds.
const PAINT: u32 = 0xC0FF_EE11;
/// Words below the stack pointer at the time of painting left alone (the frame of `main`'s
/// caller chain is above it; this is margin for the painting function's own frame).
const PAINT_MARGIN_WORDS: usize = 16;

extern "C" {
    /// Top of the stack (cortex-m-rt: the end of RAM).
    static _stack_start: u32;
    /// End of .bss/.uninit: the stack may grow down to here (cortex-m-rt's heap start; this
    /// firmware has no heap).
    static __sheap: u32;
}

/// Enables UART0 and its receive interrupt, which is never taken (PRIMASK stays set): it only
/// wakes the core from the WFI in [`uart_read`].
pub fn uart_init() {
    // SAFETY: UART0's and the NVIC's registers at their documented addresses on this board;
    // nothing else drives UART0. With PRIMASK set no handler ever runs, so enabling the
    // interrupt in the NVIC cannot enter one.
    unsafe {
        core::arch::asm!("cpsid i", options(nomem, nostack));
        write_volatile(UART_BAUDDIV, 16);
        write_volatile(UART_CTRL, CTRL_TX_EN | CTRL_RX_EN | CTRL_RX_INT_EN);
        write_volatile(NVIC_ISER0, 1 << UART0_RX_IRQ);
    }
}

/// Waits for and returns one received byte, asleep (WFI) while the line is idle.
///
/// Sleeping rather than spinning matters under QEMU: a spinning core keeps the emulator's
/// CPU thread busy and delays the delivery of each received byte (a state frame took ~3 ms
/// to arrive spinning); asleep, the byte is delivered at once. A pending interrupt wakes WFI
/// even while PRIMASK masks it (ARMv7-M), so nothing is taken.
pub fn uart_read() -> u8 {
    // SAFETY: as in `uart_init`; reading DATA with RX full takes the byte, and writing
    // INTSTATUS and ICPR only clears the latched receive interrupt.
    unsafe {
        loop {
            if read_volatile(UART_STATE) & STATE_RX_FULL != 0 {
                return read_volatile(UART_DATA) as u8;
            }
            write_volatile(UART_INTSTATUS, INT_RX);
            write_volatile(NVIC_ICPR0, 1 << UART0_RX_IRQ);
            // A byte that came after the first check pends the interrupt again, and then
            // WFI returns at once.
            if read_volatile(UART_STATE) & STATE_RX_FULL == 0 {
                core::arch::asm!("wfi", options(nomem, nostack));
            }
        }
    }
}

/// Sends `bytes`, waiting whenever the transmitter is full.
pub fn uart_write(bytes: &[u8]) {
    for &b in bytes {
        // SAFETY: as in `uart_init`; DATA is written only with TX not full.
        unsafe {
            while read_volatile(UART_STATE) & STATE_TX_FULL != 0 {}
            write_volatile(UART_DATA, u32::from(b));
        }
    }
}

/// Starts SysTick free-running on the processor clock (no interrupt).
pub fn timer_start() {
    // SAFETY: SysTick's architectural registers; nothing else uses SysTick.
    unsafe {
        write_volatile(SYST_CSR, 0);
        write_volatile(SYST_RVR, SYST_MASK);
        write_volatile(SYST_CVR, 0);
        write_volatile(SYST_CSR, SYST_ENABLE | SYST_CLKSOURCE_CPU);
    }
}

/// SysTick's current value (it counts down).
#[inline(always)]
pub fn timer_now() -> u32 {
    // SAFETY: reading SysTick's current value register has no side effect.
    unsafe { read_volatile(SYST_CVR) }
}

/// Ticks from `earlier` to `later` (one wrap at most: 0.67 s at 25 MHz).
#[inline(always)]
pub fn ticks_between(earlier: u32, later: u32) -> u32 {
    earlier.wrapping_sub(later) & SYST_MASK
}

/// Instructions per SysTick tick, measured on a loop of two instructions per iteration.
pub fn instructions_per_tick() -> u32 {
    const ITERATIONS: u32 = 1 << 20;
    let t0 = timer_now();
    // SAFETY: a register-only countdown loop; it touches no memory and clobbers only the
    // register it is given and the flags.
    unsafe {
        core::arch::asm!(
            "2:",
            "subs {n}, {n}, #1",
            "bne 2b",
            n = inout(reg) ITERATIONS => _,
            options(nomem, nostack),
        );
    }
    let ticks = ticks_between(t0, timer_now()).max(1);
    (2 * ITERATIONS + ticks / 2) / ticks
}

fn stack_bounds() -> (*mut u32, *mut u32) {
    // Only the addresses of the linker symbols are taken, never their values.
    (
        core::ptr::addr_of!(__sheap) as *mut u32,
        core::ptr::addr_of!(_stack_start) as *mut u32,
    )
}

/// Fills the unused stack (from the end of .bss to just below the current stack pointer) with
/// [`PAINT`].
#[inline(never)]
pub fn paint_stack() {
    let (bottom, _) = stack_bounds();
    let sp: usize;
    // SAFETY: reads the stack pointer into a register.
    unsafe { core::arch::asm!("mov {}, sp", out(reg) sp, options(nomem, nostack)) };
    let end = (sp & !3) - PAINT_MARGIN_WORDS * 4;
    let mut p = bottom;
    while (p as usize) < end {
        // SAFETY: [bottom, end) is RAM below the live stack frames and above every static,
        // owned by nothing yet.
        unsafe {
            write_volatile(p, PAINT);
            p = p.add(1);
        }
    }
}

/// (deepest stack use since boot, stack size) [bytes]: the first word above the end of .bss
/// that no longer holds [`PAINT`] marks the deepest the stack has been.
pub fn stack_use() -> (u32, u32) {
    let (bottom, top) = stack_bounds();
    let mut p = bottom;
    while p < top {
        // SAFETY: [bottom, top) is the stack region; reading a word of it is harmless.
        if unsafe { read_volatile(p) } != PAINT {
            break;
        }
        // SAFETY: p < top, so p + 1 <= top stays within (or one past) the region.
        p = unsafe { p.add(1) };
    }
    let size = top as usize - bottom as usize;
    ((top as usize - p as usize) as u32, size as u32)
}

/// Sleeps until an interrupt (none is enabled: the core idles, QEMU stops spinning).
pub fn wait_for_interrupt() {
    // SAFETY: WFI has no memory effects.
    unsafe { core::arch::asm!("wfi", options(nomem, nostack)) };
}
