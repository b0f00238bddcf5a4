# ESP32 (WROOM/WROVER DevKit): the second board.
#
# Wiring:
# | function                        | GPIO        | notes                                        |
# |---------------------------------|-------------|----------------------------------------------|
# | ch0 charge / discharge MOSFETs  | 25 / 26     | avoid strapping pins 0, 2, 12, 15            |
# | ch1 charge / discharge MOSFETs  | 27 / 14     |                                              |
# | ch2, ch3 charge / discharge     | 16/17, 18/19|                                              |
# | SSC analog outputs              | 36, 39, 34, 35 (ADC1 0, 3, 6, 7) | input-only pins; ADC2 is unusable with Wi-Fi |
# | supply sensor                   | 32 (ADC1 4) | optional                                     |
# | I2C0 SDA / SCL                  | 21 / 22     | 4.7k pull-ups                                |
# | pump MOSFET gate                | 23          | optional                                     |
# | grip / release buttons          | 4 / 5       | to GND, internal pull-ups                    |

from firmware.boards.common import make

NAME = "esp32"
PINS = tuple(p for p in range(40) if p not in (6, 7, 8, 9, 10, 11, 20, 24, 28, 29, 30, 31))
ADC_PINS = {0: 36, 3: 39, 4: 32, 5: 33, 6: 34, 7: 35}
I2C_BUSES = {0: (21, 22), 1: (13, 15)}

pin_out, pin_in, _adc, i2c, _ = make(ADC_PINS, I2C_BUSES)


def one_shot(machine):
    # The ESP32's timers are four hardware ones, not enough for every channel and the guard:
    # its pulses end on the loop's tick.
    return None


def adc(machine, k):
    a = _adc(machine, k)
    if hasattr(a, "atten"):
        a.atten(machine.ADC.ATTN_11DB)  # full 0..3.3 V range
    return a


def stop_watchdog(machine):
    # The ESP32 port's machine.WDT (the task watchdog) cannot be stopped from Python: with
    # watchdog_ms set, the REPL is reset watchdog_ms after the hand-over.  Use 0 to develop.
    return False
