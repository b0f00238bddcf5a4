"""Metrics of a closed-loop run, exactly as DESIGN defines them.

RMSE over every 1 ms sample of (reference - true pressure); SS RMSE over the last 50 % of every
constant-reference segment (step signals) or after ss_from_s (continuous ones); switches = valve
opening events (0 -> 1) summed over both valves.
"""

import numpy as np


def rmse(ref, p):
    e = np.asarray(ref, float) - np.asarray(p, float)
    return float(np.sqrt(np.mean(e * e)))


def steady_mask(t, signal):
    t = np.asarray(t, float)
    if signal.is_step:
        mask = np.zeros(len(t), bool)
        for a, b, _ in signal.steps:
            mask |= (t >= a + 0.5 * (b - a)) & (t < b)
        return mask
    return t > signal.ss_from_s


def ss_rmse(t, ref, p, signal, after_s=0.0):
    m = steady_mask(t, signal) & (np.asarray(t, float) > after_s)
    return rmse(np.asarray(ref)[m], np.asarray(p)[m]) if m.any() else float("nan")


def switches(*valves):
    n = 0
    for v in valves:
        v = np.asarray(v, int)
        n += int(np.sum((v[1:] == 1) & (v[:-1] == 0)) + (v[0] == 1 if len(v) else 0))
    return n


def step_responses(t, p, signal):
    """Per step: (rise 10-90 % in s or None, overshoot in kPa past the new reference)."""
    t, p = np.asarray(t, float), np.asarray(p, float)
    out = []
    prev = signal.p0_kpa
    for a, b, ref in signal.steps:
        d = ref - prev
        m = (t >= a) & (t < b)
        if abs(d) > 1e-9 and m.any():
            seg_t, seg_p = t[m], (p[m] - prev) / d  # 0 -> 1 along the step
            i10, i90 = np.argmax(seg_p >= 0.1), np.argmax(seg_p >= 0.9)
            rise = float(seg_t[i90] - seg_t[i10]) if seg_p[i90] >= 0.9 and seg_p[i10] >= 0.1 else None
            over = float(max(0.0, (seg_p.max() - 1.0) * abs(d)))
            out.append((rise, over))
        prev = ref
    return out


def opening_times(t, *valves):
    """Sorted times of the valve opening events (0 -> 1), over both valves."""
    out = []
    for v in valves:
        v = np.asarray(v, int)
        on = np.flatnonzero(np.diff(np.concatenate(([0], v))) == 1)
        out.extend(np.asarray(t, float)[on])
    return sorted(out)


def summary(run, signal, ss_after_pulses=0):
    """Metrics of a run; with ss_after_pulses=N the SS RMSE only counts samples after the Nth opening."""
    t, ref, p = run["t"], run["ref"], run["p"]
    after = 0.0
    if ss_after_pulses:
        opens = opening_times(t, run["charge"], run["discharge"])
        after = opens[ss_after_pulses - 1] if len(opens) >= ss_after_pulses else float("inf")
    res = {"rmse_kpa": rmse(ref, p), "ss_rmse_kpa": ss_rmse(t, ref, p, signal, after),
           "switches": switches(run["charge"], run["discharge"])}
    if signal.is_step:
        steps = step_responses(t, p, signal)
        rises = [r for r, _ in steps if r is not None]
        res["rise_10_90_s"] = float(np.median(rises)) if rises else None
        res["overshoot_kpa"] = max((o for _, o in steps), default=0.0)
        res["steps_reached"] = f"{len(rises)}/{len(steps)}"
    else:
        res["rise_10_90_s"] = None
        e = np.asarray(p) - np.asarray(ref)
        res["overshoot_kpa"] = float(np.max(np.abs(e[steady_mask(t, signal)]))) if len(e) else 0.0
    return res
