/* QEMU's mps2-an386 (Cortex-M4F): code in the 4 MiB SSRAM at 0 (QEMU loads the ELF there, as
   flash), data in the SSRAM at 0x2000_0000. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 256K
}
