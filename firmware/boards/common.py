# Peripheral constructors shared by the board profiles; a profile overrides what differs.


def make(adc_pins, i2c_buses):
    def pin_out(machine, n):
        return machine.Pin(n, machine.Pin.OUT, value=0)

    def pin_in(machine, n):
        return machine.Pin(n, machine.Pin.IN, machine.Pin.PULL_UP)

    def adc(machine, k):
        return machine.ADC(machine.Pin(adc_pins[k]))

    def i2c(machine, bus):
        sda, scl = i2c_buses[bus]
        return machine.I2C(bus, sda=machine.Pin(sda), scl=machine.Pin(scl), freq=400000)

    return pin_out, pin_in, adc, i2c
