"""Rigs: where calibration experiments run.  The calibration code cannot tell them apart.

``Rig.experiment(valve, on_us, target_pa=None)`` runs one settled pulse (``shared.experiment``)
and returns a ``Sample``.  ``SimRig`` runs it in-process against any plant plug-in;
``SerialRig`` (host/link.py) asks a board running our firmware to run it and waits for the reply.
"""

from dataclasses import dataclass

from shared.experiment import DONE, Experiment
from shared.valves import CHARGE, DISCHARGE
from sim.loop import to_pa
from sim.plugin import make_plant, nominal_orifice, plant_name
from sim.timed import TimedValves

TICK_US = 1000


@dataclass
class Sample:
    valve: int  # CHARGE or DISCHARGE
    on_us: int
    target_pa: int | None  # the seek target, None for a chained experiment
    p_before_pa: int
    p_after_pa: int
    p_peak_pa: int
    settle_ms: int
    status: int  # shared.experiment CLIPPED | TIMEOUT | SEEK_MISS bits
    rig_ms: int  # rig time the experiment took

    @property
    def dp_pa(self):
        return self.p_after_pa - self.p_before_pa


class Rig:
    """What calibration needs from a rig."""

    def info(self):
        """Metadata: rig or plant id, supply pressure, orifice, firmware version."""
        raise NotImplementedError

    def experiment(self, valve, on_us, target_pa=None):
        raise NotImplementedError

    def resume_from(self, sample):
        """A resumed sweep continues after this recorded sample (a rig restores what it can)."""

    def close(self):
        pass


class SimRig(Rig):
    """The experiment primitive in-process, over a plant plug-in, on a virtual 1 ms clock whose
    pulses end on the microsecond (sim/timed.py).

    Each experiment starts from a fresh plant settled at the previous experiment's end (or
    0 kPa): the plant is only ever driven through ``reset``/``step``, and a run is a pure
    function of the plan, which is what makes ``--resume`` reproduce an uninterrupted run.
    """

    def __init__(self, orifice_mm=None, plant_spec=None, plant_args=None, **experiment_args):
        self.spec = (orifice_mm, plant_spec, plant_args)
        self.plant = make_plant(*self.spec)
        self.experiment_args = experiment_args
        self.start_kpa = 0.0
        self.settled_pa = None  # the last experiment's settled end, which a chain starts from

    def info(self):
        orifice, spec, args = self.spec
        supply = getattr(self.plant, "sensed_supply_kpa", None)
        d = nominal_orifice(orifice, spec)
        return {"rig": "sim", "plant": plant_name(orifice, spec),
                "plant_args": args or "", "orifice_mm": "" if d is None else f"{d:g}",
                "supply_kpa": "" if supply is None else f"{supply:.1f}", "firmware": "in-process"}

    def resume_from(self, sample):
        """Continue a chain after the given (recorded) sample."""
        self.start_kpa = sample.p_after_pa / 1000.0
        self.settled_pa = sample.p_after_pa

    def experiment(self, valve, on_us, target_pa=None):
        if valve not in (CHARGE, DISCHARGE):
            raise ValueError(f"valve must be {CHARGE} or {DISCHARGE}")
        plant = make_plant(*self.spec)
        plant.reset(self.start_kpa)
        exp = Experiment(**self.experiment_args)
        valves = TimedValves()  # the pulse ends on its microsecond, as a board's timer ends it
        exp.hw = valves.hw
        now = 0
        sensed = self.start_kpa
        exp.start(now, valve, on_us, target_pa, self.settled_pa)
        while exp.phase != DONE:
            bits = exp.update(now, to_pa(sensed))
            sensed = valves.step(plant, TICK_US, bits)
            now += TICK_US
        self.start_kpa = exp.p_after / 1000.0
        self.settled_pa = exp.p_after
        return Sample(valve, on_us, target_pa, exp.p_before, exp.p_after, exp.p_peak,
                      exp.settle_us // 1000, exp.status, exp.elapsed_us // 1000)
