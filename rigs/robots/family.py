"""The documented family of plausible two-link golf robots (issue 10, docs/model.md).

Every member is drawn around one of the two named robots of :mod:`fmu_src.model.params` (the
light club, the table's defaults, and ``HEAVY_CLUB``):

* masses ``m1``, ``m2`` and inertias ``I1``, ``I2``: each times a factor uniform in
  [0.7, 1.3] (±30 %);
* centre-of-mass positions ``lc1``, ``lc2``: each times a factor uniform in [0.7, 1.3],
  kept inside its link;
* viscous friction ``d1``, ``d2``: each times a factor log-uniform in [0.5, 2];
* the length split: l1 + l2 = 1.05 m (the finish constraint of (17), model R1) with
  l2/l1 uniform in [0.75, 1.4]; the club's centre of mass scales with its length and its
  inertia with the length squared (a longer shaft of the same design).

Stops, motor limits, slew limits, joint range and g stay the named robot's. The draw uses
its own ``random.Random(seed)``: no global state, the same seed gives the same robots.
"""

from __future__ import annotations

import math
import random

from fmu_src.model.params import BY_NAME, HEAVY_CLUB

L_TOTAL = 1.05          #: m, l1 + l2 (model R1)
SPLIT = (0.75, 1.4)     #: l2 / l1 range
SCALE = (0.7, 1.3)      #: factor range of masses, inertias and centre-of-mass positions
FRICTION = (0.5, 2.0)   #: factor range of the viscous friction (log-uniform)
BASES = ("light", "heavy")


def base_params(variant: str) -> dict:
    """The named robot's plant parameters that the family varies, by name."""
    names = ("l1", "l2", "m1", "lc1", "I1", "m2", "lc2", "I2", "d1", "d2", "sigma")
    p = {n: BY_NAME[n].default for n in names}
    if variant == "heavy":
        p.update(HEAVY_CLUB)
    elif variant != "light":
        raise ValueError(f"variant = {variant!r}; choose one of {BASES}")
    return p


def draw_member(rng: random.Random, variant: str) -> dict:
    """One robot around ``variant``: a dict of plant parameter overrides (SI units)."""
    p = base_params(variant)
    u = rng.uniform
    for n in ("m1", "m2", "I1", "I2"):
        p[n] *= u(*SCALE)
    for n in ("d1", "d2"):
        p[n] *= math.exp(u(math.log(FRICTION[0]), math.log(FRICTION[1])))
    ratio = u(*SPLIT)
    l1 = L_TOTAL / (1.0 + ratio)
    l2 = L_TOTAL - l1
    k2 = l2 / p["l2"]
    p["lc1"] = min(p["lc1"] * u(*SCALE) * l1 / p["l1"], 0.95 * l1)
    p["lc2"] = min(p["lc2"] * u(*SCALE) * k2, 0.95 * l2)
    p["I2"] *= k2 * k2
    p["l1"], p["l2"] = l1, l2
    p["variant"] = variant
    return p


def draw_family(n: int, seed: int = 2026) -> list[dict]:
    """``n`` robots of the family, alternating light- and heavy-club bases.

    Each entry is a dict of plant parameters plus ``"variant"`` (its base), ready for
    ``fmu_src.model.params.plant_params(**member)``.
    """
    if not (isinstance(n, int) and n >= 1):
        raise ValueError(f"n = {n!r}: the number of robots must be an integer >= 1")
    rng = random.Random(seed)
    return [draw_member(rng, BASES[k % 2]) for k in range(n)]
