# Raspberry Pi Pico (RP2040): the default board.
#
# Wiring (the default config.json; any free GPIO works, the config names them):
# | function                       | GPIO      | pin | notes                                   |
# |--------------------------------|-----------|-----|-----------------------------------------|
# | ch0 charge valve MOSFET gate   | GP2       | 4   | logic-level N-MOSFET, flyback diode     |
# | ch0 discharge valve MOSFET gate| GP3       | 5   |                                         |
# | ch1 charge / discharge         | GP6 / GP7 | 9/10|                                         |
# | ch0 SSC analog output          | GP26 ADC0 | 31  | 5 V sensor: divide Vout by 2/3 (10k:20k) |
# | ch1 SSC analog output          | GP27 ADC1 | 32  |                                         |
# | supply (receiver) sensor       | GP28 ADC2 | 34  | optional                                |
# | I2C0 SDA / SCL (SSC I2C, x4)   | GP4 / GP5 | 6/7 | 4.7k pull-ups to 3.3 V                  |
# | I2C1 SDA / SCL                 | GP14/GP15 |19/20|                                         |
# | pump MOSFET gate               | GP16      | 21  | optional                                |
# | grip / release buttons         | GP20/GP21 |26/27| to GND, internal pull-ups               |
# The RP2040 has 3 ADC inputs; for 4 channels use I2C sensors (SSC/HSC I2C, 0x28 on each bus or
# an I2C multiplexer).

from firmware.boards.common import make

NAME = "pico"
PINS = tuple(range(29))
ADC_PINS = {0: 26, 1: 27, 2: 28}
I2C_BUSES = {0: (4, 5), 1: (14, 15)}

pin_out, pin_in, adc, i2c, one_shot = make(ADC_PINS, I2C_BUSES)

WATCHDOG_CTRL = 0x40058000  # RP2040 datasheet 4.7.6: WATCHDOG CTRL, bit 30 ENABLE
WATCHDOG_ENABLE = 1 << 30


def stop_watchdog(machine):
    # MicroPython cannot disarm machine.WDT, and a soft reset leaves the silicon's watchdog
    # running: clear its ENABLE bit, so a board handed to the REPL (Ctrl-C, mpremote, make
    # flash) is not reset a second later.  True when it is stopped.
    mem = getattr(machine, "mem32", None)
    if mem is None:
        return False
    mem[WATCHDOG_CTRL] = mem[WATCHDOG_CTRL] & ~WATCHDOG_ENABLE
    return True
