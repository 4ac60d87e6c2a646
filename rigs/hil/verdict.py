"""PASS/FAIL of a HIL run's link, from the stub's recorded health (``CosimResult.plant_extra``).

:func:`link_verdict` applies the stub's own latency rule (:mod:`rigs.hil.link`) to the rows
the master recorded: a step's loop latency is ``rtt + sample_age`` (the stub's ``latency``
output, when recorded, is the same number), and the link FAILS when

* the latency exceeded ``max_rtt`` on more than ``max_late_steps`` consecutive recorded
  steps (the stub's own rule: it tolerates ``max_late_steps`` and trips on the next), or
* the stub reported a trip (``latency_trips`` > 0, when recorded), or
* the run's error is the stub's latency trip (``error`` text naming ``max_rtt``), or any
  other failure of the link (a ``LinkError``: sample older than ``max_sample_age``, robot
  in its safe state, ``max_misses``).

Before the first command is echoed, ``rtt + sample_age`` also counts the time from the arm
to the first step; the stub's ``latency`` does not (it counts from the first command), so
a recorded ``latency`` column is preferred.

Row 0 (the arm acknowledgement, before the first command) is not a step and is skipped.
"""

from __future__ import annotations

import math

from rigs.hil.link import DEFAULT_MAX_LATE_STEPS, DEFAULT_MAX_RTT


def _latencies(extra) -> list[float]:
    names = extra.dtype.names
    if "latency" in names:
        return [float(v) for v in extra["latency"][1:]]
    if "rtt" not in names:
        raise ValueError("plant_extra has neither a 'latency' nor an 'rtt' column: not the "
                         "health of a HIL stub")
    age = extra["sample_age"][1:] if "sample_age" in names else [0.0] * (len(extra) - 1)
    return [float(r) + float(a) for r, a in zip(extra["rtt"][1:], age)]


def link_verdict(plant_extra, limits=None, error=None) -> tuple[bool, list[str]]:
    """``(passed, lines)`` for the HIL link of one run.

    Parameters
    ----------
    plant_extra : numpy structured array
        ``CosimResult.plant_extra``: ``time`` and the stub's health outputs per row.
    limits : dict, optional
        ``max_rtt`` [s] and ``max_late_steps`` [steps] the stub ran with (default: the
        stub's defaults, :data:`rigs.hil.link.DEFAULT_MAX_RTT` and
        :data:`~rigs.hil.link.DEFAULT_MAX_LATE_STEPS`).
    error : str, optional
        ``CosimResult.error`` of the run.

    Returns
    -------
    passed : bool
    lines : list of str
        Human-readable lines, the first one ``"HIL link verdict: PASS|FAIL ..."``.
    """
    limits = dict(limits or {})
    max_rtt = float(limits.get("max_rtt", DEFAULT_MAX_RTT))
    max_late = int(limits.get("max_late_steps", DEFAULT_MAX_LATE_STEPS))
    if not (math.isfinite(max_rtt) and max_rtt > 0.0):
        raise ValueError(f"max_rtt = {max_rtt!r} s must be a finite positive limit")
    if max_late < 0:
        raise ValueError(f"max_late_steps = {max_late!r} must be >= 0")
    lat = _latencies(plant_extra) if plant_extra is not None and len(plant_extra) else []
    run = longest = over = 0
    t_first = None
    times = plant_extra["time"][1:] if lat else []
    for t, v in zip(times, lat):
        if v > max_rtt:
            over += 1
            run += 1
            if run > longest:
                longest = run
            if run > max_late and t_first is None:
                t_first = float(t)
        else:
            run = 0
    names = plant_extra.dtype.names if plant_extra is not None else ()
    trips = int(plant_extra["latency_trips"][-1]) if lat and "latency_trips" in names else 0
    tripped = bool(error) and "max_rtt" in str(error)
    link_error = bool(error) and not tripped and "LinkError" in str(error)
    failed = (tripped or link_error or trips > 0
              or (bool(lat) and longest > max_late))
    lines = []
    if lat:
        srt = sorted(lat)
        lines.append(f"loop latency (rtt + sample_age) median / p99 / max = "
                     f"{1e3 * srt[len(srt) // 2]:.2f} / {1e3 * srt[int(0.99 * (len(srt) - 1))]:.2f}"
                     f" / {1e3 * srt[-1]:.2f} ms over {len(srt)} steps; limit max_rtt = "
                     f"{1e3 * max_rtt:g} ms on at most {max_late} consecutive steps")
        lines.append(f"steps over the limit: {over} ({100.0 * over / len(srt):.1f} %), longest "
                     f"run {longest}")
    if tripped:
        lines.append(f"the stub tripped the latency limit and disarmed the robot: {error}")
    elif link_error:
        lines.append(f"the link failed: {error}")
    elif failed:
        at = f" from t = {t_first:.3f} s" if t_first is not None else ""
        lines.append(f"the link was degraded beyond the limit{at}")
    why = ("the link failed" if link_error and not (trips or longest >= max(1, max_late))
           else "loop latency beyond the limit derived from the sampled loop's delay margin")
    head = "HIL link verdict: " + (f"FAIL ({why})" if failed else "PASS")
    return (not failed), [head, *lines]
