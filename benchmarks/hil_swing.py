"""Closed-loop HIL swing on loopback: the controller FMU drives the robot emulator through
the HIL stub FMU in real time (1 kHz), compared with the simulated swing.

Usage::

    python benchmarks/hil_swing.py                 # every case below, 6 s swings
    python benchmarks/hil_swing.py --t-end 3 --cases nominal,loss5

Cases (each one a fresh emulator process, plus a fault proxy when there is loss):

* ``sim``: :func:`rigs.plan.reference.simulate_sampled` (no transport delay) and the same loop
  with the command one period late (the HIL link's nominal delay, docs/model.md plant);
* ``nominal``: the HIL loop on loopback, no faults;
* ``loss1``, ``loss5``, ``loss20``: 1 %, 5 %, 20 % packet loss in both directions, stub
  ``on_timeout = 0`` (hold the last sample);
* ``stop``: commands stop mid-downswing; the time from the last command to the emulator's
  safe state, and how fast the brakes slow the arm (viscous brakes do not hold it against
  gravity: it then creeps down at about G1/D1);
* ``master``: the nominal case once more, through the lead's ``rigs.cosim.master.cosimulate``
  with ``realtime=True``;
* ``delay10``, ``delay60``, ``jitter20``: the ``master`` path (what ``golfrig swing --plant
  hil`` runs) through a fault proxy adding 10 ms or 60 ms each way, or U(0, 20 ms) each way;
  each prints the impact speed against ``master``'s, whether and when the stub's latency
  limit (``max_rtt``, :mod:`rigs.hil.latency`) tripped, and the link verdict
  (:func:`rigs.hil.verdict.link_verdict`). ``--max-rtt 10`` (a large value) shows the
  swing without the limit.

The swing is planned for the HIL link's timing (one period of command delay,
:mod:`rigs.plan.timing`), as ``golfrig swing --plant hil`` plans it; ``--plan-for
gauss-seidel`` plans it for the undelayed master instead (the plans of before issue 21
item 4). Each case prints v_x at impact, the finish error and tau1's total variation
(the ``tau1_smoothness`` requirement's value) with the requirements that fail.

The HIL loop is this script's own minimal real-time master: :class:`rigs.cosim.realtime.Pacer` at
1 kHz, Gauss-Seidel order (stub outputs y_k -> controller -> torques -> stub.doStep ->
controller.doStep), fmpy ``FMU2Slave`` for both FMUs, the stub's health read every step.
Impact speed: |v| of the club head at the first upward crossing of theta = 0
(:func:`rigs.verify.metrics.swing_metrics`); finish error: |theta(t_end) - theta_f|. Numbers are
printed, never asserted (the machine is shared: timing varies run to run).
"""

from __future__ import annotations

import argparse
import atexit
import json
import math
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from fmu_src.model.signals import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS  # noqa: E402
from fmu_src.model.stops import stop_energy  # noqa: E402
from rigs.cosim.results import to_array  # noqa: E402
from rigs.hil import wire  # noqa: E402
from rigs.hil.emulator import read_log, spawn_emulator  # noqa: E402
from rigs.hil.faults import spawn_proxy  # noqa: E402
from rigs.hil.latency import LINK_PERIODS, simulate_with_delay  # noqa: E402
from rigs.hil.procs import stop_process  # noqa: E402
from rigs.hil.verdict import link_verdict  # noqa: E402
from rigs.plan.reference import simulate_sampled  # noqa: E402
from rigs.plan.scenarios import fmu_parameters, paper_scenario, plan, swing_spec  # noqa: E402
from rigs.plan.timing import run_timing  # noqa: E402
from rigs.verify.metrics import swing_metrics  # noqa: E402
from rigs.verify.requirements import evaluate, failures  # noqa: E402

CASES = ("sim", "nominal", "loss1", "loss5", "loss20", "stop", "master", "delay10", "delay60",
         "jitter20")
#: Fault-proxy arguments of the latency cases.
LATENCY_CASES = {"delay10": ("--delay", 0.01), "delay60": ("--delay", 0.06),
                 "jitter20": ("--jitter", 0.02)}
STATE = [s.name for s in CONTROLLER_INPUTS]
EXTRA = ["tau_st", "v_head", "v_head_x", "tau1_applied", "tau2_applied", "sample_age", "rtt"]
HEALTH_INT = ["seq", "frames_lost", "deadline_overruns", "frames_rejected"]
CTRL = [s.name for s in CONTROLLER_OUTPUTS if s.type == "Real"]


def simulate_delayed(sc, t_end):
    """The sampled reference with the HIL link's nominal timing: the command computed from
    x_{k-1} acts over [t_k, t_k + h) (u_0 from x_0), so rows match a HIL loop that keeps up."""
    return simulate_with_delay(sc.pc, sc.pm, sc.setup, sc.h, t_end, LINK_PERIODS)


class Fmu:
    """An fmpy FMU2Slave with name-based access (errors collected in ``log``)."""

    def __init__(self, path, name, log):
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.dir = extract(str(path))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.dir,
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate(loggingOn=False)
        self.log = log

    def set(self, params):
        for name, v in params.items():
            t = self.types[name]
            if t == "Real":
                self.fmu.setReal([self.vr[name]], [float(v)])
            elif t == "Integer":
                self.fmu.setInteger([self.vr[name]], [int(v)])
            else:
                self.fmu.setString([self.vr[name]], [str(v)])

    def init(self):
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def reals(self, names):
        return self.fmu.getReal([self.vr[n] for n in names])

    def ints(self, names):
        return self.fmu.getInteger([self.vr[n] for n in names])


def hil_run(sc, stub_path, ctrl_path, t_end, *, loss=0.0, stop_at=None, policy=0, seed=1,
            log_path=None):
    """One real-time HIL swing; returns a dict of results (rows, health, summaries)."""
    pe, ps, pl, pu = wire.free_udp_ports(4)
    procs = {}
    h = sc.h
    n = int(round(t_end / h))
    out = dict(failed=None)
    try:
        emu_args = ["--log", log_path] if log_path else []  # default plant = sc.pm (light)
        if loss > 0.0:
            procs["emulator"] = spawn_emulator(pe, pu, *emu_args, duration=t_end + 20)
            procs["proxy"] = spawn_proxy(pl, ps, pu, pe, "--loss", loss, "--seed", seed,
                                         duration=t_end + 20)
            endpoint = pl
        else:
            procs["emulator"] = spawn_emulator(pe, ps, *emu_args, duration=t_end + 20)
            endpoint = pe
        log = []
        ctrl = Fmu(ctrl_path, "controller", log)
        ctrl.set(fmu_parameters(sc)[1])
        ctrl.init()
        stub = Fmu(stub_path, "hil_stub", log)
        stub.set(dict(endpoint_port=endpoint, local_port=ps, on_timeout=policy))
        stub.init()
        rows, health, t_ret = [], [], []
        t_last_send = None
        y_names = STATE + EXTRA
        for k in range(n + 1):  # no Pacer here: the stub's doStep waits for the robot's tick
            t = k * h
            y = stub.reals(y_names)
            hi = stub.ints(HEALTH_INT)
            ctrl.fmu.setReal([ctrl.vr[s] for s in STATE], y[:4])
            u = dict(zip(CTRL, ctrl.reals(CTRL)))
            u["phase"] = ctrl.ints(["phase"])[0]
            u["comp_active"] = float(ctrl.fmu.getBoolean([ctrl.vr["comp_active"]])[0])
            if rows:  # the torques applied over the last step, read with y_k
                rows[-1][7], rows[-1][8] = y[7], y[8]
            th2 = y[1]
            rows.append([t, *y[:4], u["tau1"], u["tau2"], u["tau1"], u["tau2"], y[4],
                         u["theta"], u["dtheta"], u["E"], u["E_star"], stop_energy(th2, sc.pm),
                         u["phase"], u["comp_active"], u["tau2_over"], y[5], y[6]])
            health.append((t, y[9], y[10], *hi))
            if k == n:
                break
            if stop_at is not None and t >= stop_at:
                out["t_last_send_ns"] = t_last_send
                time.sleep(1.5)  # the controller is gone: the watchdog and brakes act
                break
            stub.fmu.setReal([stub.vr["tau1"], stub.vr["tau2"]], [u["tau1"], u["tau2"]])
            try:
                t_last_send = time.monotonic_ns()
                stub.fmu.doStep(t, h)
                t_ret.append(time.monotonic_ns())
            except FMICallException as exc:
                out["failed"] = (t, str(exc))
                break
            ctrl.fmu.doStep(t, h)
        out["step_ns"] = [b - a for a, b in zip(t_ret, t_ret[1:])]
        for f in (stub, ctrl):
            try:
                f.fmu.terminate()
                f.fmu.freeInstance()
            except FMICallException:
                pass
    finally:
        out["summaries"] = {k: stop_process(p) for k, p in reversed(list(procs.items()))}
    out["data"] = to_array([tuple(r) for r in rows])
    out["health"] = health
    return out


def master_run(sc, stub_path, ctrl_path, t_end, proxy_args=(), max_rtt=None):
    """One swing through ``rigs.cosim.master.cosimulate`` (``realtime=True``, as ``golfrig swing
    --plant hil``), via a fault proxy with ``proxy_args`` when given."""
    from rigs.cosim.master import cosimulate

    pe, ps, pl, pu = wire.free_udp_ports(4)
    procs = {}
    try:
        if proxy_args:
            procs["emulator"] = spawn_emulator(pe, pu, duration=t_end + 20)
            procs["proxy"] = spawn_proxy(pl, ps, pu, pe, *proxy_args, duration=t_end + 20)
        else:
            procs["emulator"] = spawn_emulator(pe, ps, duration=t_end + 20)
        params = dict(endpoint_port=pl if proxy_args else pe, local_port=ps)
        if max_rtt is not None:
            params["max_rtt"] = max_rtt
        res = cosimulate(stub_path, ctrl_path, t_end=t_end, h=sc.h, realtime=True,
                         plant_params=params, controller_params=fmu_parameters(sc)[1])
    finally:
        summaries = {k: stop_process(p) for k, p in reversed(list(procs.items()))}
    return dict(result=res, summaries=summaries)


def metrics(data, sc):
    m = swing_metrics(data, sc.pc.theta_f, sc.pm.tau1_max, sc.pm.tau2_max)
    v = evaluate(data, sc.pc, sc.pm, swing_spec(sc))
    tv = next(x.value for x in v if x.name == "tau1_smoothness")
    return dict(v_impact=m.v_impact, vx_impact=m.vx_impact, t_impact=m.t_impact,
                finish_err=abs(m.theta_err), tau1_tv=tv, failed=failures(v))


def fmt_ms(s):
    return f"{1e3 * s:.3f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--t-end", type=float, default=6.0, help="swing length [s]")
    ap.add_argument("--cases", default=",".join(CASES), help=f"subset of {CASES}")
    ap.add_argument("--json", default=None, help="also write the numbers as JSON here")
    ap.add_argument("--variant", choices=("light", "heavy"), default="light",
                    help="the robot (default light)")
    ap.add_argument("--plan-for", choices=("hil", "gauss-seidel"), default="hil",
                    help="the timing the swing is planned for: the HIL link's one period "
                    "(default, as golfrig swing --plant hil) or the undelayed master's")
    ap.add_argument("--max-rtt", type=float, default=None,
                    help="the stub's max_rtt [s] in the master and latency cases (default: "
                         "the stub's own default, rigs.hil.link.DEFAULT_MAX_RTT)")
    args = ap.parse_args(argv)
    cases = args.cases.split(",")
    sc = paper_scenario("planned", t_end=args.t_end, variant=args.variant)
    sc.timing = run_timing("gauss-seidel", hil=args.plan_for == "hil")
    sc = plan(sc, log=lambda s: print(s))
    T = args.t_end
    results = {}

    ref = simulate_sampled(sc.pc, sc.pm, sc.setup, h=sc.h, t_end=T)
    dly = simulate_delayed(sc, T)
    results["sim"] = dict(sampled=metrics(ref, sc), delayed_1_period=metrics(dly, sc))
    print("simulated:", json.dumps(results["sim"]))

    import build_fmus

    work = Path(tempfile.mkdtemp(prefix="golfrig_hil_bench_"))
    atexit.register(shutil.rmtree, work, True)  # the logs go with the run, also on failure
    ctrl_path = build_fmus.build()["controller"]
    stub_path = build_fmus.build_stub(work)

    def late_ticks(log_path):
        """Ticks whose command in force is not the one sent right after the previous tick.

        The stub's sequence numbers are 1 for the arm, then 2, 3, ... for its commands, and
        on time the command of doStep j (seq j + 2) acts from robot step j + 1.
        """
        c = read_log(log_path)
        steps, seqs = c["step"], c["cmd_seq"]
        run = [i for i, st in enumerate(c["status"]) if not int(st) & wire.ST_SAFE]
        late = [int(steps[i]) for i in run if steps[i] >= 1 and seqs[i] < steps[i] + 1]
        return len(run), late

    def report(name, r, log_path):
        d = r["data"]
        m = metrics(d, sc) if len(d) > 1 else {}
        last = r["health"][-1] if r["health"] else None
        emu = r["summaries"].get("emulator") or {}
        step_ms = sorted(x * 1e-6 for x in r["step_ns"])
        ticks, late = late_ticks(log_path)
        row = dict(m, steps=len(d) - 1, failed=r["failed"],
                   loop_step_ms=dict(median=f"{step_ms[len(step_ms) // 2]:.3f}",
                                     p99=f"{step_ms[int(0.99 * len(step_ms))]:.3f}",
                                     max=f"{step_ms[-1]:.3f}"),
                   robot_ticks=ticks, late_command_ticks=len(late),
                   first_late_tick=late[0] if late else None)
        if isinstance(emu, dict) and "lateness" in emu:
            el = emu["lateness"]
            row["emulator_lateness_ms"] = dict(median=fmt_ms(el["median"]), p99=fmt_ms(el["p99"]),
                                               max=fmt_ms(el["max"]), missed=el["missed"],
                                               ticks=el["steps"])
            row["emulator_commands_lost"] = emu["lost"]
            row["emulator_rejected"] = emu["rejected"]
        if last is not None:
            _, age, rtt, seq, lost, overruns, rejected = last
            rtts = sorted(x[2] for x in r["health"][1:])
            row.update(stub_frames_lost=lost, stub_deadline_overruns=overruns,
                       stub_frames_rejected=rejected,
                       rtt_median_ms=fmt_ms(rtts[len(rtts) // 2]) if rtts else None,
                       rtt_p99_ms=fmt_ms(rtts[int(0.99 * len(rtts))]) if rtts else None,
                       max_sample_age_ms=fmt_ms(max(x[1] for x in r["health"])))
        if "proxy" in r["summaries"] and isinstance(r["summaries"]["proxy"], dict):
            px = r["summaries"]["proxy"]
            row["proxy_dropped"] = dict(to_robot=px["to_server"]["dropped"],
                                        to_stub=px["to_client"]["dropped"])
        if len(d) > 1 and len(d) == len(dly):
            dev = abs(d["theta"] - dly["theta"])
            row["max_dev_from_delayed_sim_rad"] = float(max(dev))
            off = [i for i, v in enumerate(dev) if v > 1e-9]
            row["first_dev_time_s"] = float(d["time"][off[0]]) if off else None
        results[name] = row
        print(f"{name}:", json.dumps(row))

    for name, loss in (("nominal", 0.0), ("loss1", 0.01), ("loss5", 0.05), ("loss20", 0.2)):
        if name in cases:
            log_path = work / f"{name}.csv"
            report(name, hil_run(sc, stub_path, ctrl_path, T, loss=loss, seed=3,
                                 log_path=log_path), log_path)

    if "stop" in cases:
        t_stop = results["sim"]["delayed_1_period"]["t_impact"] - 0.15
        log_path = work / "stop.csv"
        r = hil_run(sc, stub_path, ctrl_path, min(T, t_stop + 1.0), stop_at=t_stop,
                    log_path=log_path)
        emu = r["summaries"]["emulator"]
        trips = [e for e in emu["events"] if e["event"] == "watchdog"]
        row = dict(t_stop=t_stop)
        if trips:
            trip = trips[0]
            row["watchdog_latency_ms"] = fmt_ms(trip["latency_s"])  # emulator's own clock
            if r.get("t_last_send_ns"):  # same monotonic clock on one machine
                row["last_send_to_safe_ms"] = fmt_ms((trip["t_ns"] - r["t_last_send_ns"]) * 1e-9)
            c = read_log(log_path)
            k_trip = next(i for i, s in enumerate(c["status"]) if int(s) & wire.ST_SAFE)
            speed0 = math.hypot(c["dtheta1"][k_trip], c["dtheta2"][k_trip])
            k_rest = next((i for i in range(k_trip, len(c["status"]))
                           if math.hypot(c["dtheta1"][i], c["dtheta2"][i]) < 1.0), None)
            row["joint_speed_at_trip_rad_s"] = speed0
            row["joint_speed_after_trip_rad_s"] = {
                f"{dt:g}s": math.hypot(c["dtheta1"][k_trip + j], c["dtheta2"][k_trip + j])
                for dt in (0.05, 0.1, 0.2, 0.5, 1.0)
                if (j := round(dt / sc.h)) < len(c["status"]) - k_trip}
            # viscous brakes (-D dq) do not hold against gravity: the arm then creeps down
            # at about G1/D1, so "stopped" is read as |dq| < 1 rad/s
            row["brake_time_to_1rad_s_ms"] = (fmt_ms((k_rest - k_trip) * sc.h)
                                              if k_rest is not None else None)
        else:
            row["watchdog"] = "no trip recorded"
        results["stop"] = row
        print("stop:", json.dumps(row))

    base_v = None
    for name in ("master", *LATENCY_CASES):
        if name not in cases:
            continue
        r = master_run(sc, stub_path, ctrl_path, T, LATENCY_CASES.get(name, ()),
                       args.max_rtt)
        res = r["result"]
        m = metrics(res.data, sc) if len(res.data) > 1 else {}
        if name == "master":
            base_v = m.get("v_impact")
        rt = res.realtime or {}
        row = dict(m, error=res.error, steps=len(res.data) - 1,
                   master_lateness_ms=dict(median=fmt_ms(rt.get("median", math.nan)),
                                           p99=fmt_ms(rt.get("p99", math.nan)),
                                           missed=rt.get("missed")),
                   emulator_missed_ticks=r["summaries"]["emulator"]["lateness"]["missed"]
                   if isinstance(r["summaries"].get("emulator"), dict) else None)
        if base_v and m.get("v_impact"):
            row["speed_change_vs_master_pct"] = round(100 * (m["v_impact"] / base_v - 1), 1)
        ex = res.plant_extra
        if ex is not None and len(ex) > 1:
            rtts = sorted(ex["rtt"][1:])
            row.update(rtt_median_ms=fmt_ms(rtts[len(rtts) // 2]), rtt_max_ms=fmt_ms(rtts[-1]),
                       link_ok_pct=round(100 * float(ex["link_ok"].mean()), 1),
                       deadline_overruns=int(ex["deadline_overruns"][-1]))
            passed, lines = link_verdict(ex, dict(max_rtt=args.max_rtt), error=res.error)
            row["verdict"] = "PASS" if passed else "FAIL"
            row["verdict_lines"] = lines
        row["tripped_at_s"] = (float(res.data["time"][-1])
                               if res.error and "latency" in res.error else None)
        results[name] = row
        print(f"{name}:", json.dumps(row))

    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
