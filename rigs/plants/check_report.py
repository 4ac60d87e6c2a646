"""The findings of the plant checker (:mod:`rigs.plants.check_plant`) and their report.

A :class:`Finding` has a severity ("error", "warning", "info"), the signal concerned, what
was found and the suggested fix; a :class:`Report` collects them (and, with the probe, the
measured ratios) and formats them as ``golfrig check-plant`` prints them.
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass, field

Finding = namedtuple("Finding", "severity signal message fix")
Finding.__doc__ = """One result of the check.

severity : str  "error" (the master cannot use it as is), "warning" or "info"
signal : str    the contract signal, capability or variable concerned ("" if general)
message : str   what was found
fix : str       the suggested change ("" if none)
"""

SEVERITIES = ("error", "warning", "info")


class PlantFileError(RuntimeError):
    """The FMU cannot be read at all (exit status 2)."""


@dataclass
class Report:
    """Findings of :func:`check_plant` and, with the probe, the measured ratios."""

    fmu: str
    mapping: str | None = None
    fmi_version: str = ""
    findings: list = field(default_factory=list)
    probe: dict | None = None   # ratios {(pulse, output): r}, factors, start state

    def add(self, severity, signal, message, fix=""):
        self.findings.append(Finding(severity, signal, message, fix))

    def of(self, severity) -> list:
        return [f for f in self.findings if f.severity == severity]

    @property
    def ok(self) -> bool:
        """No errors."""
        return not self.of("error")

    def exit_status(self, strict: bool = False) -> int:
        """0 clean, 1 errors (or warnings with ``strict``)."""
        return 1 if (self.of("error") or (strict and self.of("warning"))) else 0

    def format(self, show_info: bool = True) -> str:
        head = f"golfrig check-plant {self.fmu}"
        head += f" (FMI {self.fmi_version})" if self.fmi_version else ""
        head += f" with mapping {self.mapping}" if self.mapping else " (no mapping: golfrig names)"
        lines = [head]
        order = {s: i for i, s in enumerate(SEVERITIES)}
        for f in sorted(self.findings, key=lambda f: order[f.severity]):
            if f.severity == "info" and not show_info:
                continue
            tag = f"{f.signal}: " if f.signal else ""
            lines.append(f"{f.severity.upper():8s}{tag}{f.message}")
            if f.fix:
                lines.append(f"{'':8s}fix: {f.fix}")
        n = {s: len(self.of(s)) for s in SEVERITIES}
        lines.append(f"{n['error']} error(s), {n['warning']} warning(s), {n['info']} info")
        return "\n".join(lines)
