"""The host side of the serial protocol (shared/protocol.py): a client and the serial rig.

``Link`` opens a port with pyserial (``serial_for_url``, exclusively), checks ``HELLO``, and
sends one request at a time, waiting for its one reply.  ``SerialRig`` runs calibration
experiments on a board through it, so host/calibrate.py works the same on a real board, a
virtual one, or in-process.  host/board.py is the user's API on top of it.

A reply names its request (``OK <kind>``, the kind being the command), so a late reply to an
earlier request (a HELLO repeated while a slow board booted) is skipped, never taken for the
answer to the next one.  Telemetry that arrives while a request waits is kept for telemetry().
"""

import errno
import time
from binascii import crc32, hexlify
from collections import deque

import serial

from host.rig import Rig, Sample
from shared import protocol as P
from shared.valves import CHARGE

KNOWN_PROTOCOLS = (1,)


class LinkError(Exception):
    """The link failed (port, timeout, protocol); str() is the one-line message."""


class BoardError(LinkError):
    """The board answered ``ERR <code> <message>``; str() is that line.  Subclasses name the code."""

    code = None

    def __init__(self, code, message):
        super().__init__(P.err(code, message))
        self.code = code
        self.message = message


class BadCommand(BoardError):
    """ERR BADCMD: the board does not know the command."""


class BadArgument(BoardError):
    """ERR BADARG: wrong number or form of arguments (the message gives the usage)."""


class NoSuchChannel(BoardError):
    """ERR BADCH: the board has no such channel."""


class Busy(BoardError):
    """ERR BUSY: an experiment is running."""


class NoLut(BoardError):
    """ERR NOLUT: the channel has no valid table for inverse or inverse-plus."""


class BoardFault(BoardError):
    """ERR FAULT: a latched fault refuses the command; clear it first."""


class BadUpload(BoardError):
    """ERR CRC: an uploaded table failed its CRC or is no valid blob; the old table stays."""


class LineRefused(BoardError):
    """ERR TOOLONG or ERR BINARY: the line itself was refused; nothing changed."""


ERRORS = {P.BADCMD: BadCommand, P.BADARG: BadArgument, P.BADCH: NoSuchChannel, P.BUSY: Busy, P.NOLUT: NoLut,
          P.FAULT: BoardFault, P.CRC: BadUpload, P.TOOLONG: LineRefused, P.BINARY: LineRefused}


def board_error(code, message):
    """The exception for one ERR reply: its class says the code."""
    return ERRORS.get(code, BoardError)(code, message)


class Link:
    def __init__(self, port, timeout_s=3.0):
        self.port = port
        try:
            self.ser = serial.serial_for_url(port, baudrate=115200, timeout=0.05, exclusive=True)
        except serial.SerialException as e:
            no = getattr(e, "errno", None)
            text = str(e)
            if no in (errno.EBUSY, errno.EAGAIN, errno.EWOULDBLOCK) or "exclusively lock" in text:
                raise LinkError(f"port {port} is busy: another program has it open") from None
            if no == errno.ENOENT or "No such file" in text or "could not open port" in text:
                raise LinkError(f"cannot open {port}: no such port") from None
            raise LinkError(f"cannot open {port}: {text}") from None
        self.buf = b""
        self.telemetry_lines = deque(maxlen=4096)  # telemetry seen while a request waited
        self.hello = self._hello(timeout_s)
        proto = int(self.hello.get("proto", "0"))
        if proto not in KNOWN_PROTOCOLS:
            self.close()
            raise LinkError(f"the board on {port} speaks protocol {proto} (firmware {self.hello.get('fw')}); "
                            f"this host knows {', '.join(map(str, KNOWN_PROTOCOLS))}: update one of them")

    def _hello(self, timeout_s):
        # A board that is still booting misses the first HELLO: ask again until timeout_s.
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                return self.request("HELLO", timeout_s=min(0.7, max(0.05, deadline - time.monotonic())))
            except BoardError:
                raise
            except LinkError:
                if time.monotonic() >= deadline:
                    raise LinkError(f"no answer from a board on {self.port} within {timeout_s:g} s "
                                    "(is our firmware flashed? try make flash)") from None

    def _line(self, deadline):
        while b"\n" not in self.buf:
            if time.monotonic() > deadline:
                return None
            try:
                chunk = self.ser.read(512)
            except (serial.SerialException, OSError) as e:
                raise LinkError(f"lost the board on {self.port}: {e}") from None
            self.buf += chunk
        line, self.buf = self.buf.split(b"\n", 1)
        return line.decode(errors="replace").strip()

    def request(self, line, timeout_s=3.0):
        """Send one request line; return the reply's fields (BoardError on ERR)."""
        try:
            self.ser.write(line.encode() + b"\n")
        except (serial.SerialException, OSError) as e:
            raise LinkError(f"lost the board on {self.port}: {e}") from None
        cmd = line.split()[0]
        deadline = time.monotonic() + timeout_s
        while True:
            reply = self._line(deadline)
            if reply is None:
                raise LinkError(f"the board on {self.port} did not answer {cmd} within {timeout_s:g} s")
            if reply.startswith(P.TELEMETRY):
                self.telemetry_lines.append(reply)
                continue
            if not reply or reply.startswith("#") or reply.startswith(">"):
                continue  # boot notes, or REPL echo: not a reply
            try:
                ok, kind, fields = P.parse_reply(reply)
            except P.ProtocolError:
                continue
            if not ok:
                raise board_error(kind, fields)
            if kind != cmd.lower():
                continue  # a late reply to an earlier request
            return fields

    def telemetry(self, timeout_s=1.0):
        """The next telemetry line's fields (None on timeout)."""
        deadline = time.monotonic() + timeout_s
        while True:
            line = self.telemetry_lines.popleft() if self.telemetry_lines else self._line(deadline)
            if line is None:
                return None
            if line.startswith(P.TELEMETRY):
                return dict(w.split("=", 1) for w in line[len(P.TELEMETRY):].split() if "=" in w)

    def discard_telemetry(self):
        """Forget the telemetry kept while requests waited (samples from before now)."""
        self.telemetry_lines.clear()

    def upload_lut(self, channel, blob):
        """Send a LUT blob in CRC-checked chunks; the board verifies and stores it atomically."""
        self.request(P.request("LUT", channel, "BEGIN", len(blob), crc32(blob) & 0xFFFFFFFF))
        for off in range(0, len(blob), P.LUT_CHUNK):
            self.request(P.request("LUT", channel, "DATA", off, hexlify(blob[off:off + P.LUT_CHUNK]).decode()))
        return self.request(P.request("LUT", channel, "END"), timeout_s=10.0)

    def close(self):
        try:
            self.ser.close()
        except Exception:
            pass


class SerialRig(Rig):
    """Calibration experiments run by the board (EXP); the host only asks and waits."""

    def __init__(self, port, channel=0, timeout_s=120.0):
        self.link = Link(port)
        self.channel = channel
        self.timeout_s = timeout_s
        n = int(self.link.hello.get("channels", "0"))
        if not 0 <= channel < n:
            self.link.close()
            raise LinkError(f"the board on {port} has {n} channel(s); --channel {channel} does not exist")
        self.link.request(P.request("CTRL", channel, "off"))

    def info(self):
        h = self.link.hello
        st = self.link.request("STATUS")
        supply = f"{int(st['supply_pa']) / 1000:.1f}" if "supply_pa" in st else ""
        return {"rig": f"serial:{self.link.port}", "plant": f"board:{h.get('board')}", "plant_args": "",
                "orifice_mm": "", "supply_kpa": supply, "firmware": h.get("fw", "")}

    def experiment(self, valve, on_us, target_pa=None):
        name = "charge" if valve == CHARGE else "discharge"
        args = [self.channel, name, on_us] + ([target_pa] if target_pa is not None else [])
        f = self.link.request(P.request("EXP", *args), timeout_s=self.timeout_s)
        return Sample(valve, on_us, target_pa, int(f["before"]), int(f["after"]), int(f["peak"]),
                      int(f["settle_ms"]), int(f["status"]), int(f["rig_ms"]))

    def install(self, blob):
        """Upload the table to this channel; the board checks it and stores it atomically."""
        f = self.link.upload_lut(self.channel, blob)
        self.link.request(P.request("CTRL", self.channel, "inverse"))
        return f"channel {self.channel}: {f.get('installed')} bytes"

    def close(self):
        self.link.close()
