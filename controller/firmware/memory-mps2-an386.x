/* QEMU mps2-an386: 4 MiB SSRAM1 at 0x0 (code), 4 MiB SSRAM2/3 at 0x20000000 (data).
   A real board has its own file (memory-stm32f407.x, chosen by build.rs for feature
   stm32f4).                                                                         */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
