# Supply compensation: scale a charge on-time by how much less (or more) air the valve passes
# at the present receiver pressure than at the calibration one.  Mass flow through an orifice
# follows ISO 6358: proportional to the upstream pressure times
#     phi(r) = 1                                   r <= b   (choked)
#     phi(r) = sqrt(1 - ((r - b) / (1 - b))**2)    r >  b   (subsonic)
# with r = downstream / upstream (absolute) and b = 0.5, the generic critical ratio.
# Integer math; every intermediate stays below 2**30.

from shared.compat import const

ATM_PA = const(101325)  # the gauge sensors' zero, as an absolute pressure
SCALE_ONE = const(256)  # on-time scale factors are in 1/256
_SCALE_MAX = const(1024)  # never stretch a pulse more than 4x (near equal pressures phi -> 0)
_SCALE_MIN = const(64)


def isqrt(n, x=0):
    # Largest x with x*x <= n, for 0 <= n < 2**30 (Newton from above; no allocation), from x
    # if given (any x with x*x >= n: each step lands between the root and the last), else n.
    if n <= 0:
        return 0
    if x <= 0:
        x = n
    y = (x + n // x) >> 1
    while y < x:
        x = y
        y = (x + n // x) >> 1
    return x


def flow(up_gauge_pa, down_gauge_pa):
    # Relative mass flow from up to down: upstream kPa (absolute) x phi in 1/1000.
    up = up_gauge_pa + ATM_PA
    down = down_gauge_pa + ATM_PA
    if up <= down or up <= 0:
        return 0
    if up > 1 << 20:
        up = 1 << 20  # 10 bar absolute: far beyond any soft actuator's supply
    r = down * 1000 // up
    if r <= 500:
        phi = 1000
    else:
        q = (r - 500) * 2
        phi = isqrt(1000000 - q * q, 1000)  # from 1000: 1-5 steps for r up to 0.99, not 11-13
    return (up // 1000) * phi


def scale(cal_supply_pa, supply_pa, p_pa):
    # On-time factor (1/256) that passes at supply_pa the air a pulse passed at cal_supply_pa,
    # for an actuator at p_pa.  SCALE_ONE when either flow is unknown or zero.
    now = flow(supply_pa, p_pa)
    cal = flow(cal_supply_pa, p_pa)
    if now <= 0 or cal <= 0:
        return SCALE_ONE if now > 0 or cal <= 0 else _SCALE_MAX
    s = (cal << 8) // now
    if s > _SCALE_MAX:
        return _SCALE_MAX
    if s < _SCALE_MIN:
        return _SCALE_MIN
    return s
