"""firmware/tick.py and shared/window.py, viper code on a board, fold only their own constants:
those they share with the rest of the code must agree (checked here, on CPython, where they are
attributes)."""

from firmware import channel, tick
from shared import inverse_plus, valves, window


def test_the_tick_drives_the_valve_bits_of_shared_valves():
    assert (tick._CLOSED, tick._CHARGE, tick._DISCHARGE) == (valves.CLOSED, valves.CHARGE, valves.DISCHARGE)


def test_the_tick_halts_on_the_faults_the_channel_acts_on():
    # over pressure vents to the limit, _CLOSE holds, _VENT vents: every latched fault but nolut
    assert tick._HALT == channel.F_OVER | channel._CLOSE | channel._VENT
    assert tick._HALT | channel.F_NOLUT == sum(bit for _, bit in channel.FAULT_NAMES)


def test_the_window_keeps_rows_by_inverse_plus_rules():
    # shared/window.py is viper code on a board too: the row rules it tests are inverse-plus's
    assert (window._ROW_MS, window._SLOPE_MAX) == (inverse_plus._ROW_MS, inverse_plus._SLOPE_MAX)
    assert (window._ROWS, window._SIZE) == (inverse_plus.R_ROWS, len(window.window()))
