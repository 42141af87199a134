/* QEMU mps2-an386: 4 MiB SSRAM1 at 0x0 (code), 4 MiB SSRAM2/3 at 0x20000000 (data).
   For a real board, put its flash and RAM here, e.g. STM32F407:
     FLASH : ORIGIN = 0x08000000, LENGTH = 1024K
     RAM   : ORIGIN = 0x20000000, LENGTH = 128K                                     */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
