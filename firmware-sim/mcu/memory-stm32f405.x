/* STM32F405RG (e.g. on a Netduino Plus 2 or an STM32F4 discovery-class board): 1 MiB flash at
   0x08000000, 128 KiB SRAM at 0x20000000 (the 64 KiB CCM RAM is left unused). Selected with
   MCU_MEMORY=stm32f405; QEMU's netduinoplus2 machine models this memory map. */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 1024K
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
}
