"""firmware/tick.py, viper code on a board, folds only its own constants: those it shares with
the rest of the firmware must agree (checked here, on CPython, where they are attributes)."""

from firmware import channel, tick
from shared import valves


def test_the_tick_drives_the_valve_bits_of_shared_valves():
    assert (tick._CLOSED, tick._CHARGE, tick._DISCHARGE) == (valves.CLOSED, valves.CHARGE, valves.DISCHARGE)


def test_the_tick_halts_on_the_faults_the_channel_acts_on():
    # over pressure vents to the limit, _CLOSE holds, _VENT vents: every latched fault but nolut
    assert tick._HALT == channel.F_OVER | channel._CLOSE | channel._VENT
    assert tick._HALT | channel.F_NOLUT == sum(bit for _, bit in channel.FAULT_NAMES)
