# Atomic files on the board's flash: a table or config is written to NAME.new, read back and
# verified, then renamed over NAME (the old one kept as NAME.old until the swap is done).
# At boot load() takes the newest valid one of NAME.new, NAME, NAME.old: a write cut short by
# a power loss leaves either the old file or the new one, never a corrupt one in use.

import os


def _exists(path):
    try:
        os.stat(path)
        return True
    except OSError:
        return False


def _remove(path):
    try:
        os.remove(path)
    except OSError:
        pass


def _read(path):
    f = open(path, "rb")
    try:
        return f.read()
    finally:
        f.close()


class Store:
    def __init__(self, root=""):
        self.root = root

    def path(self, name):
        return self.root + "/" + name if self.root else name

    def exists(self, name):
        return _exists(self.path(name))

    def remove(self, name):
        _remove(self.path(name))

    def touch(self, name):
        f = open(self.path(name), "w")
        f.close()

    def write(self, name, data, check=None):
        # check(data) must accept what was written (it raises otherwise).
        final = self.path(name)
        new, old = final + ".new", final + ".old"
        f = open(new, "wb")
        try:
            f.write(data)
            if hasattr(f, "flush"):
                f.flush()
        finally:
            f.close()
        back = _read(new)
        if back != data:
            _remove(new)
            raise OSError("verify failed writing " + name)
        if check is not None:
            check(back)
        if _exists(final):
            _remove(old)
            os.rename(final, old)
        os.rename(new, final)
        _remove(old)

    def load(self, name, check):
        # (data, value, None) for the newest valid copy, or (None, None, reason).
        final = self.path(name)
        reason = "no file " + name
        for path in (final + ".new", final, final + ".old"):
            if not _exists(path):
                continue
            try:
                data = _read(path)
                value = check(data)
            except Exception as e:  # any unreadable or invalid copy: try the next one
                reason = "%s: %s" % (path, e)
                continue
            if path != final:
                self._promote(path, final)
            return data, value, None
        return None, None, reason

    def _promote(self, path, final):
        # Finish an interrupted swap so the valid copy is the one under the plain name.
        try:
            _remove(final)
            os.rename(path, final)
        except OSError:
            pass
