/* The part this firmware is sized for: 1 MB of flash and 192 KB of SRAM, placed where QEMU's
   mps2-an386 has memory (ZBT SSRAM1 at 0x0000_0000 for code, SSRAM2/3 at 0x2000_0000 for data;
   each is 4 MB there, so the linker, not QEMU, enforces the part's limits). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 1M
  RAM   : ORIGIN = 0x20000000, LENGTH = 192K
}
