"""Raw calibration samples on disk: CSV with a metadata header, checkpointed row by row.

    # pneu-samples/1
    # plan=fast
    # ...
    valve,on_us,target_pa,p_before_pa,p_after_pa,p_peak_pa,settle_ms,status,rig_ms
    1,20000,,0,10671,11581,640,0,1210

Every finished experiment is appended and flushed to disk before the next one starts, so an
interrupted sweep loses nothing; ``--resume`` reads the file back and carries on.
"""

import os
from pathlib import Path

from host.rig import Sample

FORMAT = "pneu-samples/1"
COLUMNS = ("valve", "on_us", "target_pa", "p_before_pa", "p_after_pa", "p_peak_pa", "settle_ms", "status", "rig_ms")
# Metadata that must agree before a file may be resumed.
RESUME_KEYS = ("plan", "rig", "plant", "plant_args", "orifice_mm", "channel", "t_max_us")


class SamplesError(ValueError):
    """A raw file that cannot be used; str() is the one-line message."""


def _row(sample):
    target = "" if sample.target_pa is None else str(sample.target_pa)
    return ",".join([str(sample.valve), str(sample.on_us), target, str(sample.p_before_pa), str(sample.p_after_pa),
                     str(sample.p_peak_pa), str(sample.settle_ms), str(sample.status), str(sample.rig_ms)])


def _parse_row(line, where):
    parts = line.split(",")
    if len(parts) != len(COLUMNS):
        raise SamplesError(f"{where}: expected {len(COLUMNS)} columns, got {len(parts)}")
    try:
        vals = [None if (i == 2 and p == "") else int(p) for i, p in enumerate(parts)]
    except ValueError:
        raise SamplesError(f"{where}: not an integer row: {line[:60]!r}") from None
    if vals[0] not in (1, 2) or vals[1] <= 0:
        raise SamplesError(f"{where}: bad valve or on-time: {line[:60]!r}")
    return Sample(*vals)


def read(path):
    """(metadata dict, samples) of a raw file.  A last line cut short by a crash is dropped."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise SamplesError(f"{path}: cannot read ({e.strerror})") from None
    except UnicodeDecodeError:
        raise SamplesError(f"{path}: corrupt raw file (not text)") from None
    lines = text.split("\n")
    complete = lines[:-1] if lines else []  # the part after the last newline is unfinished
    if not complete or complete[0] != f"# {FORMAT}":
        raise SamplesError(f"{path}: corrupt raw file (no '# {FORMAT}' header)")
    meta, samples, seen_columns = {}, [], False
    for n, line in enumerate(complete[1:], 2):
        where = f"{path}:{n}"
        if line.startswith("# "):
            key, sep, value = line[2:].partition("=")
            if not sep:
                raise SamplesError(f"{where}: corrupt raw file (metadata line without '=')")
            meta[key] = value
        elif line == ",".join(COLUMNS):
            seen_columns = True
        elif line:
            if not seen_columns:
                raise SamplesError(f"{where}: corrupt raw file (data before the column line)")
            samples.append(_parse_row(line, where))
    if not seen_columns:
        raise SamplesError(f"{path}: corrupt raw file (no column line)")
    return meta, samples


class SampleLog:
    """Append-only raw file; each sample is on disk (flushed and fsynced) when ``add`` returns."""

    def __init__(self, path, meta, resume=False):
        self.path = Path(path)
        self.samples = []
        if resume and self.path.exists():
            old_meta, self.samples = read(self.path)
            for key in RESUME_KEYS:
                if str(old_meta.get(key, "")) != str(meta.get(key, "")):
                    raise SamplesError(f"{self.path}: cannot resume: {key} was {old_meta.get(key, '')!r}, "
                                       f"now {meta.get(key, '')!r}")
            self._rewrite(old_meta)  # drops a line cut short by the interruption
            self.meta = old_meta
        else:
            if self.path.exists() and not resume:
                raise SamplesError(f"{self.path}: exists; pass --resume to continue it or choose another --raw")
            self.meta = dict(meta)
            self._rewrite(self.meta)
        self.f = open(self.path, "a")

    def _rewrite(self, meta):
        tmp = self.path.with_suffix(self.path.suffix + ".tmp")
        with open(tmp, "w") as f:
            f.write(f"# {FORMAT}\n")
            for k, v in meta.items():
                f.write(f"# {k}={v}\n")
            f.write(",".join(COLUMNS) + "\n")
            for s in self.samples:
                f.write(_row(s) + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)

    def add(self, sample):
        self.f.write(_row(sample) + "\n")
        self.f.flush()
        os.fsync(self.f.fileno())
        self.samples.append(sample)

    def close(self):
        self.f.close()
