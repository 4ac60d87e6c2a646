"""Spot check of a finished campaign against `golfrig swing`, one case at a time.

For ``--cases`` cases of the campaign (evenly spread over its case list, failures
included when there are any), runs the same swing with the ``golfrig swing`` command
(a subprocess: the real CLI, its own planner run, its own FMU load) and compares every
requirement's verdict, value, limit and margin in its ``metrics.json`` with the
campaign's ``results.csv`` row, as the exact strings the table holds (floats as
``repr``: identical numbers, not close ones). Prints one line per case and a summary;
exit 0 when every compared number is identical.

Only cases ``golfrig swing`` can express are checked: the golfrig plant with the energy
controller, axes among mode, v_x, theta_f, variant, h, t_end, gains.*, plant.*, model.*
and family members (their plant parameters as --param); a campaign with
``[requirements]`` overrides or funnels compares the requirements `golfrig swing` judges
with its defaults only where the thresholds are the defaults (values are compared always).

    python scripts/campaign_spot_check.py campaigns/speed_omega_model.toml out/som
    python scripts/campaign_spot_check.py FILE OUT --cases 10 --fmu-dir build/fmus
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rigs.campaign import runner as campaign  # noqa: E402
from rigs.campaign.report import num  # noqa: E402
from rigs.plan.scenarios import swing_spec  # noqa: E402


def swing_argv(case) -> list:
    """``golfrig swing`` options for one case (raises ValueError if it has none)."""
    if case.run["controller"] != "energy" or case.run["plant"] != "golfrig":
        raise ValueError(f"{case.key}: {case.run['controller']} on {case.run['plant']} is "
                         "not a `golfrig swing` run")
    if case.run["mismatch"]:
        raise ValueError(f"{case.key}: a mismatch has no `golfrig swing` option")
    sc = case.scenario
    argv = ["--mode", sc.mode, "--v-x", repr(sc.pc.v_x), "--theta-f", repr(sc.pc.theta_f),
            "--variant", case.run["variant"], "--h", repr(sc.h), "--t-end", repr(sc.t_end),
            "--coupling", case.run.get("coupling", "gauss-seidel")]
    from fmu_src.model.params import plant_params

    for name in sc.given:  # the gains the case set (the planner keeps them)
        if name not in ("mode", "v_x", "theta_f"):
            argv += ["--gain", f"{name}={getattr(sc.pc, name)!r}"]
    ref = plant_params(variant=case.run["variant"])
    for k, v in sc.pm._asdict().items():
        if getattr(ref, k) != v:
            argv += ["--param", f"{k}={v!r}"]
    for k, v in sc.model._asdict().items():
        if getattr(sc.pm, k) != v:
            argv += ["--model-param", f"{k}={v!r}"]
    return argv


def pick(cases, rows, n):
    """``n`` cases spread over the list, with the first failed and errored ones in."""
    step = max(1, len(cases) // n)
    idx = list(range(0, len(cases), step))[:n]
    for verdict in ("FAIL", "ERROR"):
        k = next((i for i, c in enumerate(cases) if rows[c.key]["verdict"] == verdict), None)
        if k is not None and k not in idx:
            idx[-1 if verdict == "FAIL" else -2] = k
    return sorted(set(idx))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("file", help="the campaign file")
    ap.add_argument("out", help="the campaign's --out folder (its results.csv)")
    ap.add_argument("--cases", type=int, default=10)
    ap.add_argument("--fmu-dir", default=str(ROOT / "build" / "fmus"))
    a = ap.parse_args(argv)
    camp = campaign.load_campaign(a.file)
    cols = campaign.columns(camp.axes, camp.requirements)
    rows = {r["case"]: r for r in campaign.read_results(Path(a.out) / campaign.RESULTS, cols)}
    missing = [c.key for c in camp.cases if c.key not in rows]
    if missing:
        print(f"the campaign is not finished: {len(missing)} cases have no row", file=sys.stderr)
        return 2
    checked = mismatches = 0
    for i in pick(camp.cases, rows, a.cases):
        case, row = camp.cases[i], rows[camp.cases[i].key]
        default_spec = dataclasses.replace(case.spec, funnels=()) == swing_spec(case.scenario)
        with tempfile.TemporaryDirectory() as tmp:
            cmd = [sys.executable, "-m", "rigs.cli.main", "swing", *swing_argv(case),
                   "--out", tmp, "--fmu-dir", a.fmu_dir, "--no-plots", "--quiet"]
            p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
            meta_path = Path(tmp) / "metrics.json"
            meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
        verdicts = meta.get("requirements") or []
        bad = []
        if row["verdict"] == "ERROR" or not verdicts:
            same = (row["verdict"] == "ERROR") == (not verdicts)
            bad += [] if same else [f"campaign {row['verdict']}, swing exit {p.returncode}"]
        for v in verdicts:
            n = v["name"]
            want = {True: "PASS", False: "FAIL"}.get(v["passed"], "N/A")
            pairs = [("value", num(v["value"])), ("limit", num(v["limit"])),
                     ("margin", num(v["margin"])), ("verdict", want)]
            for what, got in pairs:
                if what != "value" and not default_spec:
                    continue  # other thresholds in the campaign: only the values compare
                checked += 1
                if row.get(f"{n}.{what}") != got:
                    bad.append(f"{n}.{what}: campaign {row.get(f'{n}.{what}')} swing {got}")
        mismatches += len(bad)
        speed = row.get("speed.value", "")
        print(f"case {i:4d} {case.key}: campaign {row['verdict']:5s} swing exit "
              f"{p.returncode} ({len(verdicts)} verdicts; speed error {speed} %): "
              + ("identical" if not bad else "DIFFERENT: " + "; ".join(bad)), flush=True)
    print(f"spot check: {checked} numbers/verdicts compared over the cases above, "
          f"{mismatches} different")
    return 0 if mismatches == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
