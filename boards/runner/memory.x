/* The STM32F405 and STM32F407 (the boards of this workspace): 1 MB of flash, and the 128 KB of
   SRAM1 and SRAM2 for the statics and the stack. The 64 KB CCM at 0x10000000 is left unused. */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 1024K
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
}
