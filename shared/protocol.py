# The serial protocol, version 1: the one definition that the board's server and the host's
# client share.  Documented in docs/protocol.md.
#
# Line-based request and response over USB CDC: every request line gets exactly one reply
# line, "OK <kind> key=value ..." or "ERR <code> <message>".  Telemetry, when streaming, comes on
# lines that start with "T " and are never replies.

from shared.valves import CHARGE, DISCHARGE

PROTO = 1
MAX_LINE = 240
TELEMETRY = "T "

# name: (fewest args, most args, usage)
COMMANDS = {
    "HELLO": (0, 0, "HELLO"),
    "READ": (0, 1, "READ [ch]"),
    "SET": (2, 2, "SET ch ref_pa"),
    "CTRL": (2, 2, "CTRL ch inverse|hysteresis|off"),
    "PULSE": (3, 3, "PULSE ch charge|discharge on_us"),
    "EXP": (3, 4, "EXP ch charge|discharge on_us [target_pa]"),
    "STREAM": (1, 1, "STREAM hz (0 stops)"),
    "STATUS": (0, 0, "STATUS"),
    "CLEAR": (0, 1, "CLEAR [ch]"),
    "STOP": (0, 0, "STOP"),
    "LUT": (2, 4, "LUT ch BEGIN size crc32 | LUT ch DATA offset hex | LUT ch END"),
}

# error codes
BADCMD = "BADCMD"  # unknown command
BADARG = "BADARG"  # wrong number or form of arguments
BADCH = "BADCH"  # no such channel
BUSY = "BUSY"  # the channel is running something that this would disturb
NOLUT = "NOLUT"  # the channel has no valid table
FAULT = "FAULT"  # a latched fault refuses the command (CLEAR it first)
CRC = "CRC"  # an upload did not check out
TOOLONG = "TOOLONG"  # the line is longer than MAX_LINE
BINARY = "BINARY"  # the line holds bytes that are not printable ASCII

VALVES = {"charge": CHARGE, "discharge": DISCHARGE}
CONTROLLERS = ("inverse", "inverse-plus", "hysteresis", "off")
LUT_CHUNK = 64  # bytes of blob per DATA line (128 hex digits)


class ProtocolError(Exception):
    def __init__(self, code, message):
        super().__init__(message)
        self.code = code
        self.message = message


def parse_request(raw):
    # bytes of one line (without the newline) -> (COMMAND, [args]); ProtocolError otherwise.
    if len(raw) > MAX_LINE:
        raise ProtocolError(TOOLONG, "line longer than %d bytes" % MAX_LINE)
    for b in raw:
        if b < 32 or b > 126:
            if b != 9 and b != 13:
                raise ProtocolError(BINARY, "non-printable byte 0x%02x" % b)
    words = raw.decode().split()
    if not words:
        raise ProtocolError(BADCMD, "empty line")
    cmd = words[0].upper()
    spec = COMMANDS.get(cmd)
    if spec is None:
        raise ProtocolError(BADCMD, "unknown command %s" % words[0][:20])
    args = words[1:]
    if not spec[0] <= len(args) <= spec[1]:
        raise ProtocolError(BADARG, "usage: " + spec[2])
    return cmd, args


def int_arg(text, lo, hi, name):
    try:
        v = int(text)
    except ValueError:
        raise ProtocolError(BADARG, "%s must be an integer, got %s" % (name, text[:20]))
    if not lo <= v <= hi:
        raise ProtocolError(BADARG, "%s must lie in %d..%d, got %d" % (name, lo, hi, v))
    return v


def ok(kind, pairs=()):
    # pairs: sequence of (key, value)
    return "OK " + kind + "".join(" %s=%s" % (k, v) for k, v in pairs)


def err(code, message):
    return "ERR %s %s" % (code, message)


def request(cmd, *args):
    return " ".join([cmd] + [str(a) for a in args])


def parse_reply(line):
    # -> (True, kind, {key: value}) or (False, code, message)
    words = line.split()
    if len(words) >= 2 and words[0] == "OK":
        fields = {}
        for w in words[2:]:
            if "=" in w:
                k, v = w.split("=", 1)
                fields[k] = v
        return True, words[1], fields
    if len(words) >= 2 and words[0] == "ERR":
        return False, words[1], " ".join(words[2:])
    raise ProtocolError(BADARG, "not a reply line: %s" % line[:60])
