//! The mps2-an386 pieces the firmware touches: the board's LAN9220 Ethernet controller (the
//! link to the host), SysTick, the stack.
//!
//! The link: one `msgs::frame` frame per Ethernet frame of EtherType [`ETHERTYPE`], sent to
//! the broadcast address, its payload a big-endian length and the frame's bytes. The board's
//! UART (CMSDK APB UART0) holds one received byte, and QEMU hands it one byte per turn of its
//! main loop, which made a state frame cost milliseconds of wall time; the LAN9220's receive
//! FIFO takes a whole frame at once.
//!
//! Instruction counting: under `qemu -icount shift=0` every instruction advances the virtual
//! clock by 1 ns, and SysTick (processor clock source) counts the board's 25 MHz SYSCLK in that
//! virtual time, so one tick is 40 instructions. [`instructions_per_tick`] measures the factor
//! at boot on a loop of known length instead of assuming it, so the step counts stay right if
//! the clock or the shift changes; the resolution of one measurement is one tick.
use core::ptr::{read_volatile, write_volatile};

/// The LAN9220 (SMSC LAN9118 family) on mps2-an385/an386.
const ETH: usize = 0x4020_0000;
const ETH_RX_DATA: *const u32 = ETH as *const u32;
const ETH_TX_DATA: *mut u32 = (ETH + 0x20) as *mut u32;
const ETH_RX_STATUS: *const u32 = (ETH + 0x40) as *const u32;
const ETH_IRQ_CFG: *mut u32 = (ETH + 0x54) as *mut u32;
const ETH_INT_STS: *mut u32 = (ETH + 0x58) as *mut u32;
const ETH_INT_EN: *mut u32 = (ETH + 0x5C) as *mut u32;
const ETH_RX_CFG: *mut u32 = (ETH + 0x6C) as *mut u32;
const ETH_TX_CFG: *mut u32 = (ETH + 0x70) as *mut u32;
const ETH_RX_FIFO_INF: *const u32 = (ETH + 0x7C) as *const u32;
const ETH_TX_FIFO_INF: *const u32 = (ETH + 0x80) as *const u32;
const ETH_PMT_CTRL: *const u32 = (ETH + 0x84) as *const u32;
const ETH_MAC_CSR_CMD: *mut u32 = (ETH + 0xA4) as *mut u32;
const ETH_MAC_CSR_DATA: *mut u32 = (ETH + 0xA8) as *mut u32;
/// INT_STS / INT_EN: the receive status FIFO holds a frame.
const INT_RSFL: u32 = 1 << 3;
/// IRQ_CFG: enable, active high, push-pull.
const IRQ_EN_HIGH_PUSH_PULL: u32 = (1 << 8) | (1 << 4) | 1;
/// TX_CFG: transmitter on, the status FIFO may overrun (nothing reads it).
const TX_ON_STATUS_OVERRUN: u32 = (1 << 1) | (1 << 2);
/// MAC control register (MAC CSR 1): receiver and transmitter on, all frames received.
const MAC_CR: u32 = 1;
const MAC_CR_RX_TX_PROMISCUOUS: u32 = (1 << 2) | (1 << 3) | (1 << 18);
const CSR_BUSY: u32 = 1 << 31;
/// PMT_CTRL: the device is ready after reset.
const PMT_READY: u32 = 1;
/// RX status: error summary.
const RX_STATUS_ERROR: u32 = 1 << 15;
/// The Ethernet controller's interrupt on mps2-an385/an386.
const ETH_IRQ: u32 = 13;
const NVIC_ISER0: *mut u32 = 0xE000_E100 as *mut u32;
const NVIC_ICPR0: *mut u32 = 0xE000_E280 as *mut u32;

/// The link's EtherType (IEEE 802 local experimental 1).
pub const ETHERTYPE: u16 = 0x88B5;
/// Destination, source, EtherType and the payload's length [bytes].
const HEADER: usize = 6 + 6 + 2 + 2;
/// This board's address on the link (locally administered).
const OWN_MAC: [u8; 6] = [0x02, 0x00, 0x00, 0x00, 0x00, 0x01];
/// Room for one Ethernet frame (1514 bytes) and its CRC, in words.
const FRAME_WORDS: usize = 1520 / 4;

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

/// A received or outgoing Ethernet frame, word-aligned for the data FIFOs.
pub struct Packet {
    words: [u32; FRAME_WORDS],
}

impl Packet {
    pub const fn new() -> Packet {
        Packet {
            words: [0; FRAME_WORDS],
        }
    }

    fn bytes(&self) -> &[u8] {
        // SAFETY: a [u32; N] is 4 N initialised bytes, and u8 has no alignment need.
        unsafe { core::slice::from_raw_parts(self.words.as_ptr().cast::<u8>(), FRAME_WORDS * 4) }
    }

    fn bytes_mut(&mut self) -> &mut [u8] {
        // SAFETY: as in `bytes`; the borrow of `self` keeps the view unique.
        unsafe {
            core::slice::from_raw_parts_mut(self.words.as_mut_ptr().cast::<u8>(), FRAME_WORDS * 4)
        }
    }
}

fn mac_csr_write(register: u32, value: u32) {
    // SAFETY: the LAN9220's MAC CSR window at its documented address on this board; nothing
    // else drives the controller.
    unsafe {
        write_volatile(ETH_MAC_CSR_DATA, value);
        write_volatile(ETH_MAC_CSR_CMD, CSR_BUSY | register);
        while read_volatile(ETH_MAC_CSR_CMD) & CSR_BUSY != 0 {}
    }
}

/// Switches the Ethernet controller's receiver and transmitter on, and its receive interrupt,
/// which is never taken (PRIMASK stays set): it only wakes the core from the WFI in
/// [`link_receive`]. Frames that came before are lost (the host asks again).
pub fn link_init() {
    // SAFETY: the LAN9220's and the NVIC's registers at their documented addresses on this
    // board; nothing else drives them. With PRIMASK set no handler ever runs, so enabling the
    // interrupt in the NVIC cannot enter one.
    unsafe {
        core::arch::asm!("cpsid i", options(nomem, nostack));
        while read_volatile(ETH_PMT_CTRL) & PMT_READY == 0 {}
        write_volatile(ETH_TX_CFG, TX_ON_STATUS_OVERRUN);
        write_volatile(ETH_RX_CFG, 0);
        mac_csr_write(MAC_CR, MAC_CR_RX_TX_PROMISCUOUS);
        write_volatile(ETH_INT_EN, INT_RSFL);
        write_volatile(ETH_IRQ_CFG, IRQ_EN_HIGH_PUSH_PULL);
        write_volatile(NVIC_ISER0, 1 << ETH_IRQ);
    }
}

/// Waits for the next link frame and returns its payload (the bytes of `msgs::frame` frames),
/// asleep (WFI) while none is there. Frames of another EtherType, short ones and those the
/// controller flags as bad are dropped.
///
/// Sleeping rather than spinning matters under QEMU: a spinning core keeps the emulator's CPU
/// thread busy and delays the delivery of each received frame; asleep, it is delivered at
/// once. A pending interrupt wakes WFI even while PRIMASK masks it (ARMv7-M), so nothing is
/// taken.
pub fn link_receive(packet: &mut Packet) -> &[u8] {
    loop {
        // SAFETY: as in `link_init`; reading the status FIFO pops one frame's status, and its
        // data is then read whole from the data FIFO; writing INT_STS and ICPR only clears the
        // latched receive interrupt.
        let (status, len) = unsafe {
            while (read_volatile(ETH_RX_FIFO_INF) >> 16) & 0xFF == 0 {
                write_volatile(ETH_INT_STS, INT_RSFL);
                write_volatile(NVIC_ICPR0, 1 << ETH_IRQ);
                // A frame that came after the first check pends the interrupt again, and then
                // WFI returns at once.
                if (read_volatile(ETH_RX_FIFO_INF) >> 16) & 0xFF == 0 {
                    core::arch::asm!("wfi", options(nomem, nostack));
                }
            }
            let status = read_volatile(ETH_RX_STATUS);
            let len = ((status >> 16) & 0x3FFF) as usize;
            let words = len.div_ceil(4);
            for i in 0..words {
                let w = read_volatile(ETH_RX_DATA);
                if let Some(slot) = packet.words.get_mut(i) {
                    *slot = w;
                }
            }
            (status, len.min(FRAME_WORDS * 4))
        };
        let b = packet.bytes();
        if status & RX_STATUS_ERROR != 0 || len < HEADER || b[12..14] != ETHERTYPE.to_be_bytes() {
            continue;
        }
        let n = usize::from(u16::from_be_bytes([b[14], b[15]]));
        if HEADER + n > len {
            continue;
        }
        return &packet.bytes()[HEADER..HEADER + n];
    }
}

/// Sends `payload` (whole `msgs::frame` frames) as one link frame to the host.
pub fn link_send(packet: &mut Packet, payload: &[u8]) {
    let len = (HEADER + payload.len()).min(FRAME_WORDS * 4);
    let b = packet.bytes_mut();
    b[0..6].copy_from_slice(&[0xFF; 6]);
    b[6..12].copy_from_slice(&OWN_MAC);
    b[12..14].copy_from_slice(&ETHERTYPE.to_be_bytes());
    b[14..16].copy_from_slice(&(payload.len() as u16).to_be_bytes());
    b[HEADER..len].copy_from_slice(&payload[..len - HEADER]);
    // TX command A: first and last segment, buffer length; B: frame length.
    let command_a = (1 << 13) | (1 << 12) | len as u32;
    let command_b = len as u32;
    // SAFETY: as in `link_init`; once the data FIFO has room for the frame it takes the two
    // commands and then the frame's words.
    unsafe {
        while ((read_volatile(ETH_TX_FIFO_INF) & 0xFFFF) as usize) < len + 8 {}
        write_volatile(ETH_TX_DATA, command_a);
        write_volatile(ETH_TX_DATA, command_b);
        for &w in &packet.words[..len.div_ceil(4)] {
            write_volatile(ETH_TX_DATA, w);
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
