/* Memory budget of an STM32F405RG (1 MiB flash, 128 KiB SRAM), placed at the addresses of QEMU's
   MPS2 AN386 board, where the image runs: the linker refuses an image that would not fit the
   real part. (On the STM32 itself flash starts at 0x08000000: build with MCU_MEMORY=stm32f405,
   memory-stm32f405.x.) */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 1024K
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
}
