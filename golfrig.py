"""``import golfrig``: golfrig's Python API (docs/api.md). The names of :mod:`rigs.api`,
re-exported; this module holds no logic of its own."""

from rigs.api import (  # noqa: F401 - the public names
    DEFAULT_FMU_DIR,
    CampaignResult,
    ParameterError,
    campaign,
    limits,
    plan,
    swing,
)

__all__ = ["swing", "plan", "limits", "campaign", "CampaignResult", "ParameterError",
           "DEFAULT_FMU_DIR"]
