"""The host API for your own programs: a board's channels in kPa and seconds.

    from host.board import Board

    with Board("/dev/ttyACM0") as b:          # or a virtual board's pty (python -m sim.board --pty)
        b[0].controller = "inverse-plus"
        b[0].set_kpa(30)
        print(b.wait_settled(0, tol_kpa=0.5, timeout_s=5).seconds, b[0].kpa)

It speaks the serial protocol (shared/protocol.py, docs/protocol.md) through host.link, so it
works the same on a real board and on the virtual one.  A board's ``ERR`` reply becomes the
exception that names its code (``NoLut``, ``BoardFault``, ...; all are ``BoardError``, and every
failure of the link is a ``LinkError``); its str() is the board's one line.  docs/host-api.md
has the whole API.
"""

from collections import namedtuple
from contextlib import contextmanager
from pathlib import Path

from firmware.channel import FAULT_NAMES
from host.link import (BadArgument, BadCommand, BadUpload, BoardError, BoardFault, Busy, LineRefused,  # noqa: F401
                       Link, LinkError, NoLut, NoSuchChannel)
from shared import protocol as P
from shared.lut import Lut

# One telemetry line: board time (s), then one entry per channel.
Sample = namedtuple("Sample", "t_s kpa ref_kpa valves faults")
# What wait_settled saw: board seconds until the pressure stayed within tolerance, the error
# then (kPa, per channel waited on), and every sample on the way.
Settled = namedtuple("Settled", "seconds error_kpa samples")
SETTLE_HZ = 100  # telemetry rate while waiting: 10 ms resolution on the settle time


class NotSettled(LinkError):
    """wait_settled ran out of time; .samples holds what it saw."""

    def __init__(self, message, samples):
        super().__init__(message)
        self.samples = samples


def fault_names(bits):
    return tuple(name for name, bit in FAULT_NAMES if bits & bit)


def _kpa(pa_text):
    return int(pa_text) / 1000.0


class Channel:
    """One actuator channel of a board (``board[k]``)."""

    def __init__(self, board, index):
        self.board = board
        self.index = index

    def _req(self, cmd, *args, **kw):
        return self.board.link.request(P.request(cmd, self.index, *args), **kw)

    def read(self):
        """The channel in detail: pressure and reference (kPa), valves, sensor counts, fault names."""
        f = self._req("READ")
        return {"kpa": _kpa(f["p_pa"]), "ref_kpa": _kpa(f["ref_pa"]), "valves": int(f["valves"]),
                "counts": int(f["counts"]), "faults": () if f["fault"] == "none" else tuple(f["fault"].split("+"))}

    @property
    def kpa(self):
        """The pressure now (gauge kPa)."""
        return self.read()["kpa"]

    @property
    def ref_kpa(self):
        return self.read()["ref_kpa"]

    @property
    def faults(self):
        """The latched faults' names (empty when there are none), e.g. ("stall",)."""
        return self.read()["faults"]

    def set_kpa(self, kpa):
        """Command a pressure (gauge kPa).  BoardFault while a fault is latched."""
        f = self._req("SET", int(round(kpa * 1000)))
        self.board.set_at[self.index] = int(f["t_ms"]) / 1000.0

    @property
    def controller(self):
        """The controller running: inverse, inverse-plus, hysteresis or off."""
        return self.board._status_field(self.index, "ctrl")

    @controller.setter
    def controller(self, name):
        if name not in P.CONTROLLERS:
            raise ValueError(f"controller must be one of {', '.join(P.CONTROLLERS)}, not {name!r}")
        self._req("CTRL", name)

    def clear(self):
        """Clear the latched faults; returns what is still latched (a fault that lasts latches again)."""
        f = self._req("CLEAR")["faults"]
        return () if f == "none" else tuple(f.split("+"))

    def pulse(self, valve, seconds):
        """One raw timed pulse of the charge or discharge valve."""
        if valve not in P.VALVES:
            raise ValueError(f"valve must be charge or discharge, not {valve!r}")
        on_us = int(round(seconds * 1e6))
        if on_us < 1:
            raise ValueError(f"a pulse must last at least 1 us, not {seconds!r} s")
        self._req("PULSE", valve, on_us)

    def install_lut(self, path):
        """Upload a table (host/calibrate.py's lut.bin); the board checks it, stores it, and uses it.

        The blob is checked here first, so a bad file fails with its reason before anything is sent.
        """
        data = Path(path).read_bytes()
        try:
            Lut(bytearray(data))
        except ValueError as e:
            raise ValueError(f"{path} is not a valid table: {e}") from None
        f = self.board.link.upload_lut(self.index, data)
        return {"bytes": int(f["installed"]), "settle_ms": int(f["settle_ms"])}

    def __repr__(self):
        return f"<channel {self.index} of {self.board.link.port}>"


class Board:
    """A board on a serial port: ``with Board(port) as b:``; ``b[k]`` is channel k.

    Leaving the ``with`` block closes the port and leaves the board running its references (a
    gripper keeps its grip); leaving it on an exception first closes every valve (``stop()``).
    """

    def __init__(self, port, timeout_s=3.0):
        self.link = Link(port, timeout_s=timeout_s)
        h = self.link.hello
        self.info = {"port": port, "firmware": h.get("fw", ""), "board": h.get("board", ""),
                     "channels": int(h.get("channels", "0")), "protocol": int(h.get("proto", "0"))}
        self.channels = [Channel(self, k) for k in range(self.info["channels"])]
        self.set_at = {}  # channel: board time (s) of its last set_kpa
        self.streaming = None  # the telemetry rate while a stream or a recording runs
        self.record = None  # the list a recording keeps every sample in

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        try:
            if kind is not None and (isinstance(exc, BoardError) or not isinstance(exc, LinkError)):
                self.stop()  # unless the link itself is gone
        finally:
            self.close()

    def close(self):
        self.link.close()

    def __getitem__(self, k):
        if not 0 <= k < len(self.channels):
            raise IndexError(f"the board on {self.info['port']} has {len(self.channels)} channel(s), not channel {k}")
        return self.channels[k]

    def __len__(self):
        return len(self.channels)

    def __iter__(self):
        return iter(self.channels)

    def status(self):
        """The board's STATUS reply as a dict of strings (docs/protocol.md)."""
        return self.link.request("STATUS")

    def _status_field(self, k, key):
        parts = dict(w.split(":", 1) for w in self.status()["ch%d" % k].split(","))
        return parts[key]

    def stop(self):
        """Close every valve, controllers off, pump off."""
        self.link.request("STOP")

    def stream(self, hz=50):
        """Samples as the board streams them, until you stop iterating (then the stream stops).
        Inside a recording it reads the recording's stream, at the recording's rate."""
        own = self.streaming is None
        if own:
            self._start_stream(hz)
        try:
            while True:
                f = self.link.telemetry(timeout_s=max(2.0, 5.0 / self.streaming))
                if f is None:
                    raise LinkError(f"the board on {self.info['port']} stopped streaming")
                s = self._sample(f)
                if self.record is not None:
                    self.record.append(s)
                yield s
        finally:
            if own:
                self._stop_stream()

    @contextmanager
    def recording(self, hz=100):
        """``with b.recording() as samples:`` streams for the whole block, and every sample that
        stream, watch, step or wait_settled reads in it is appended to samples, with no gap."""
        if self.streaming is not None:
            raise RuntimeError("a stream or a recording is already running")
        self._start_stream(hz)
        self.record = []
        try:
            yield self.record
        finally:
            self.record = None
            self._stop_stream()

    def _start_stream(self, hz):
        if not 1 <= hz <= 500:
            raise ValueError(f"hz must lie in 1..500, not {hz}")
        self.link.request(P.request("STREAM", hz))
        self.link.discard_telemetry()  # no sample from an earlier stream
        self.streaming = hz

    def _stop_stream(self):
        self.streaming = None
        self.link.request(P.request("STREAM", 0))

    def watch(self, seconds, hz=100):
        """The samples over the next `seconds` of board time."""
        out = []
        for s in self.stream(hz):
            out.append(s)
            if s.t_s - out[0].t_s >= seconds:
                return out

    def _sample(self, f):
        ks = range(len(self.channels))
        return Sample(int(f["t_ms"]) / 1000.0, tuple(_kpa(f["p%d" % k]) for k in ks),
                      tuple(_kpa(f["r%d" % k]) for k in ks), tuple(int(f["v%d" % k]) for k in ks),
                      tuple(fault_names(int(f["f%d" % k])) for k in ks))

    def wait_settled(self, channels, tol_kpa=0.5, timeout_s=10.0, hold_s=0.1):
        """Wait until the pressure of each channel (an index or several) stays within tol_kpa of
        its reference for hold_s with its valves closed.  Times are the board's own seconds,
        counted from the channels' last set_kpa (from now if there was none).

        Returns Settled(seconds, error_kpa, samples); NotSettled after timeout_s; BoardFault if
        a fault latches meanwhile.  Samples from before the call are not seen: for an exact
        settle time, let step() set the references once the samples flow.
        """
        ks = (channels,) if isinstance(channels, int) else tuple(channels)
        return self._settle(ks, {}, tol_kpa, timeout_s, hold_s)

    def step(self, targets, tol_kpa=0.5, timeout_s=10.0, hold_s=0.1):
        """Set references ({channel: kPa}) and wait until they are settled (see wait_settled)."""
        return self._settle(tuple(targets), targets, tol_kpa, timeout_s, hold_s)

    def _settle(self, ks, targets, tol_kpa, timeout_s, hold_s):
        for k in ks:
            self[k]
        samples, t0, since = [], None, None
        for s in self.stream(SETTLE_HZ):
            if t0 is None:
                for k, kpa in targets.items():
                    self[k].set_kpa(kpa)
                known = [self.set_at[k] for k in ks if k in self.set_at]
                t0 = max(known) if known else s.t_s
            if s.t_s < t0:
                continue  # from before the new references
            samples.append(s)
            for k in ks:
                bad = tuple(n for n in s.faults[k] if n != "nolut")
                if bad:
                    raise BoardFault(P.FAULT, f"channel {k} fault {'+'.join(bad)} while waiting to settle")
            inside = all(abs(s.kpa[k] - s.ref_kpa[k]) <= tol_kpa and not s.valves[k] for k in ks)
            if not inside:
                since = None
            elif since is None:
                since = s.t_s
            if since is not None and s.t_s - since >= hold_s:
                return Settled(max(0.0, since - t0), tuple(s.kpa[k] - s.ref_kpa[k] for k in ks), samples)
            if s.t_s - t0 > timeout_s:
                errs = ", ".join(f"ch{k} {s.kpa[k] - s.ref_kpa[k]:+.2f} kPa" for k in ks)
                raise NotSettled(f"not settled within {tol_kpa:g} kPa in {timeout_s:g} s of board time ({errs})",
                                 samples)
