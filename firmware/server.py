# The serial command server (protocol: shared/protocol.py, docs/protocol.md).
# Bytes go in through feed(); reply and telemetry lines go out through the injected write(str).
# Every request line gets exactly one reply.  A malformed or binary line gets ERR and changes
# nothing; no input reaches a valve except through a well-formed command.

from binascii import crc32, unhexlify

from shared import protocol as P
from shared.compat import ticks_add, ticks_diff
from shared.lut import Lut

FW_VERSION = "0.1.0"
MAX_BLOB = 16384


class Server:
    def __init__(self, channels, write, board_name, store=None, on_stop=None):
        self.channels = channels
        self.write = write  # write(line) sends one line (no newline)
        self.board_name = board_name
        self.store = store  # firmware.store.Store, for uploaded tables
        self.on_stop = on_stop
        self.buf = bytearray(P.MAX_LINE + 1)  # the line being received (overwritten)
        self.n = 0
        self.overflow = False
        self.exp_channel = -1  # channel whose EXP reply is owed
        self.stream_us = 0
        self.next_stream = 0
        self.upload = None  # (channel, bytearray, crc) during a LUT upload
        self.problems = []  # boot problems (config, tables), reported by STATUS
        self.supply = None  # the receiver sensor, when the board has one
        self.boot = "clean"  # "unclean": the last run ended without a clean stop (latched until CLEAR)
        self.now = 0

    # -- input -----------------------------------------------------------------------------
    def feed(self, byte):
        if byte == 10:  # \n ends a line
            if self.overflow:
                self.write(P.err(P.TOOLONG, "line longer than %d bytes" % P.MAX_LINE))
            else:
                self.handle(bytes(self.buf[: self.n]))
            self.n = 0
            self.overflow = False
        elif byte == 13 and self.n == 0:
            pass
        elif self.n < P.MAX_LINE:
            self.buf[self.n] = byte
            self.n += 1
        else:
            self.overflow = True

    def handle(self, raw):
        try:
            cmd, args = P.parse_request(raw.rstrip(b"\r"))
            reply = getattr(self, "cmd_" + cmd.lower())(args)
        except P.ProtocolError as e:
            reply = P.err(e.code, e.message)
        if reply is not None:
            self.write(reply)

    def _channel(self, text):
        return self.channels[P.int_arg(text, 0, len(self.channels) - 1, "ch")]

    # -- commands --------------------------------------------------------------------------
    def cmd_hello(self, args):
        return P.ok("hello", (("proto", P.PROTO), ("fw", FW_VERSION), ("board", self.board_name),
                              ("channels", len(self.channels))))

    def _read_pairs(self, ch):
        s = ch.sensor
        return (("ch", ch.index), ("p_pa", ch.p_pa), ("ref_pa", ch.ref_pa), ("valves", ch.out),
                ("counts", s.counts), ("fault", ch.fault_text()))

    def cmd_read(self, args):
        if args:
            return P.ok("read", self._read_pairs(self._channel(args[0])))
        return P.ok("read", [("p%d" % c.index, c.p_pa) for c in self.channels])

    def cmd_set(self, args):
        ch = self._channel(args[0])
        ref = P.int_arg(args[1], -10000, 200000, "ref_pa")
        if ch.faults & ~8:
            raise P.ProtocolError(P.FAULT, "channel %d fault %s: CLEAR it first" % (ch.index, ch.fault_text()))
        if not hasattr(ch.reference, "ref_pa"):
            raise P.ProtocolError(P.BADARG, "channel %d takes its reference from %s, not serial" % (ch.index, ch.ref_source))
        ch.reference.ref_pa = ref
        return P.ok("set", (("ch", ch.index), ("ref_pa", ref), ("t_ms", self.now // 1000)))

    def cmd_ctrl(self, args):
        ch = self._channel(args[0])
        name = args[1].lower()
        if name not in P.CONTROLLERS:
            raise P.ProtocolError(P.BADARG, "controller must be one of " + "|".join(P.CONTROLLERS))
        if self.exp_channel == ch.index:
            raise P.ProtocolError(P.BUSY, "channel %d is running an experiment" % ch.index)
        problem = ch.set_controller(name)
        if problem:
            raise P.ProtocolError(P.NOLUT, problem)
        return P.ok("ctrl", (("ch", ch.index), ("name", name)))

    def _valve(self, text):
        v = P.VALVES.get(text.lower())
        if v is None:
            raise P.ProtocolError(P.BADARG, "valve must be charge or discharge")
        return v

    def _idle_check(self, ch):
        if ch.faults & ~8:
            raise P.ProtocolError(P.FAULT, "channel %d fault %s: CLEAR it first" % (ch.index, ch.fault_text()))
        if self.exp_channel >= 0:
            raise P.ProtocolError(P.BUSY, "an experiment is running on channel %d" % self.exp_channel)

    def cmd_pulse(self, args):
        ch = self._channel(args[0])
        valve = self._valve(args[1])
        on_us = P.int_arg(args[2], 1, ch.cfg["max_on_us"], "on_us")
        self._idle_check(ch)
        ch.start_pulse(self.now, valve, on_us)
        return P.ok("pulse", (("ch", ch.index), ("valve", args[1].lower()), ("on_us", on_us)))

    def cmd_exp(self, args):
        ch = self._channel(args[0])
        valve = self._valve(args[1])
        on_us = P.int_arg(args[2], 1, ch.cfg["max_on_us"], "on_us")
        target = None
        if len(args) == 4 and args[3] != "-":
            target = P.int_arg(args[3], 0, ch.cfg["max_pa"], "target_pa")
        self._idle_check(ch)
        ch.start_experiment(self.now, valve, on_us, target)
        self.exp_channel = ch.index
        return None  # the reply comes when the experiment is done (poll)

    def cmd_stream(self, args):
        hz = P.int_arg(args[0], 0, 500, "hz")
        self.stream_us = 1000000 // hz if hz else 0
        self.next_stream = self.now
        return P.ok("stream", (("hz", hz),))

    def cmd_status(self, args):
        pairs = [("channels", len(self.channels)), ("problems", len(self.problems)), ("boot", self.boot)]
        if self.supply is not None:
            pairs.append(("supply_pa", self.supply.read()))
        for k, text in enumerate(self.problems):
            pairs.append(("problem%d" % k, text.replace(" ", "_")))
        for c in self.channels:
            lut = "ok" if c.lut is not None else "none"
            pairs.append(("ch%d" % c.index, "ctrl:%s,mode:%d,ref:%d,p:%d,fault:%s,lut:%s" % (
                c.controller_name, c.mode, c.ref_pa, c.p_pa, c.fault_text(), lut)))
        return P.ok("status", pairs)

    def cmd_clear(self, args):
        chans = [self._channel(args[0])] if args else self.channels
        for c in chans:
            c.clear()
        if not args:
            self.boot = "clean"
        return P.ok("clear", (("faults", ",".join(c.fault_text() for c in chans)),))

    def cmd_stop(self, args):
        for c in self.channels:
            c.stop()
        self.exp_channel = -1
        self.upload = None
        if self.on_stop:
            self.on_stop()
        return P.ok("stop", (("valves", "closed"),))

    def cmd_lut(self, args):
        ch = self._channel(args[0])
        op = args[1].upper()
        if op == "BEGIN" and len(args) == 4:
            size = P.int_arg(args[2], 36, MAX_BLOB, "size")
            crc = P.int_arg(args[3], 0, 0xFFFFFFFF, "crc32")
            self.upload = (ch.index, bytearray(size), crc)
            return P.ok("lut", (("ch", ch.index), ("begin", size)))
        if self.upload is None or self.upload[0] != ch.index:
            raise P.ProtocolError(P.BADARG, "no upload in progress on channel %d (LUT ch BEGIN size crc32)" % ch.index)
        data = self.upload[1]
        if op == "DATA" and len(args) == 4:
            off = P.int_arg(args[2], 0, len(data) - 1, "offset")
            try:
                chunk = unhexlify(args[3])
            except ValueError:
                raise P.ProtocolError(P.BADARG, "DATA must be hex")
            if off + len(chunk) > len(data):
                raise P.ProtocolError(P.BADARG, "DATA runs past the announced size")
            data[off: off + len(chunk)] = chunk
            return P.ok("lut", (("ch", ch.index), ("at", off + len(chunk))))
        if op == "END" and len(args) == 2:
            crc = self.upload[2]
            self.upload = None
            if crc32(data) & 0xFFFFFFFF != crc:
                raise P.ProtocolError(P.CRC, "upload CRC mismatch; table not changed")
            try:
                lut = Lut(bytearray(data))
            except ValueError as e:
                raise P.ProtocolError(P.CRC, "upload is not a valid LUT (%s); table not changed" % e)
            if self.store is not None:
                self.store.write(ch.lut_name, bytes(data), Lut)
            ch.set_lut(lut)
            tag = "channel %d:" % ch.index
            self.problems[:] = [p for p in self.problems if not p.startswith(tag)]
            return P.ok("lut", (("ch", ch.index), ("installed", len(data)), ("settle_ms", lut.header["settle_ms"])))
        raise P.ProtocolError(P.BADARG, "usage: " + P.COMMANDS["LUT"][2])

    # -- output ----------------------------------------------------------------------------
    def poll(self, now_us):
        # Called from the loop while an EXP reply is owed or telemetry streams.  Kept small, with
        # the replies built apart: a MicroPython function whose frame (locals and value stack)
        # exceeds 11 words takes it from the heap on every call, and this one runs every tick.
        self.now = now_us
        if self.exp_channel >= 0:
            self._exp_poll()
        if self.stream_us and ticks_diff(now_us, self.next_stream) >= 0:
            self.next_stream = ticks_add(now_us, self.stream_us)
            self._telemetry(now_us)

    def _exp_poll(self):
        ch = self.channels[self.exp_channel]
        if ch.exp_done:
            ch.exp_done = False
            self.exp_channel = -1
            e = ch.experiment
            self.write(P.ok("exp", (("ch", ch.index), ("before", e.p_before), ("after", e.p_after),
                                    ("peak", e.p_peak), ("settle_ms", e.settle_us // 1000),
                                    ("status", e.status), ("rig_ms", e.elapsed_us // 1000))))
        elif ch.faults & ~8:
            self.exp_channel = -1
            self.write(P.err(P.FAULT, "experiment aborted: channel %d fault %s" % (ch.index, ch.fault_text())))

    def _telemetry(self, now_us):
        parts = ["t_ms=%d" % (now_us // 1000)]
        for c in self.channels:
            parts.append("p%d=%d r%d=%d v%d=%d f%d=%d" % (c.index, c.p_pa, c.index, c.ref_pa, c.index, c.out,
                                                          c.index, c.faults))
        self.write(P.TELEMETRY + " ".join(parts))
