"""`quadsitl mission NAME|FILE --connect URL | --spawn`: fly a mission and judge it."""

from __future__ import annotations

import argparse
import json
import math
import socket
import subprocess
import sys
from pathlib import Path

from quadsitl.scripted import builtin, evaluate, record, spec, transport
from quadsitl.scripted.engine import MissionClient, MissionError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("mission", help=f"a mission TOML file, or a built-in: {', '.join(builtin.BUILT_IN)}")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--connect", default=None, metavar="URL",
                       help="the simulator's link: udpin:HOST:PORT to listen where it sends "
                            "(default udpin:127.0.0.1:14540, the API link) or udpout:HOST:PORT")
    where.add_argument("--spawn", action="store_true",
                       help="start a simulator on free loopback ports for this mission, then stop it")
    where.add_argument("--deterministic", action="store_true",
                       help="simulator and mission in this process on a virtual clock, through the "
                            "same MAVLink bytes")
    p.add_argument("--speed", default="max", help="with --spawn: the simulator's --speed (default max)")
    p.add_argument("--out", type=Path, default=None, help="folder for telemetry.csv and recording.rrd")
    p.add_argument("--first-contact", type=float, default=10.0,
                   help="seconds (wall clock) to wait for the vehicle before failing (default 10)")
    from quadsitl.viz.rerun_log import add_rerun_option

    add_rerun_option(p)


def resolve(name: str) -> spec.Mission:
    if name in builtin.BUILT_IN:
        return builtin.BUILT_IN[name]()
    return spec.load(name)


def spawn_command(mission: spec.Mission, port: int, speed: str) -> list[str]:
    cmd = [sys.executable, "-m", "quadsitl", "sim", "--mavlink", f"udpout:127.0.0.1:{port}",
           "--speed", str(speed), "--personality", mission.personality, "--lockstep", "--quiet"]
    if mission.start_altitude:
        cmd += ["--start-altitude", str(mission.start_altitude)]
    return cmd


def fly_udp(mission: spec.Mission, connect: str | None, spawn: bool, speed: str = "max",
            first_contact_s: float = 10.0) -> MissionClient:
    client = MissionClient(mission)
    proc = None
    if spawn:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        peer = None
        proc = subprocess.Popen(spawn_command(mission, sock.getsockname()[1], speed),
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        first_contact_s = max(first_contact_s, 60.0)  # the first start compiles the kernel
    else:
        sock, peer = transport.open_socket(connect or "udpin:127.0.0.1:14540")
    try:
        transport.fly(client, sock, peer, first_contact_s=first_contact_s,
                      wall_timeout_s=mission.timeout_s * 20 + 60)
    finally:
        sock.close()
        if proc is not None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
    return client


def paper_report(client: MissionClient, mission: spec.Mission) -> tuple[str, dict]:
    """Table 4 from the received telemetry, beside the offline run and the paper."""
    from quadsitl.scenario import definition, runner
    from quadsitl.scenario.metrics import channel_metrics
    from quadsitl.scenario.paper_values import PAPER_TABLE4

    t0 = client.stream_starts[-1] if client.stream_starts else mission.record_from_s
    offline = runner.run(definition.paper()).metrics["channels"]
    flown = {}
    for name, series, command in (("roll", "roll_deg", -10.0), ("pitch", "pitch_deg", 10.0),
                                  ("yaw", "yaw_deg", 10.0), ("zdot", "vz_m_s", 1.0)):
        s = client.series[series]
        pts = [(t - t0, v) for t, v in zip(s.t, s.v) if 0.0 <= t - t0 <= 2.0 + 1e-9]
        if len(pts) < 2:
            continue
        ts, vs = zip(*pts)
        flown[name] = channel_metrics(ts, vs, command, "deg" if series.endswith("deg") else "m/s")
    rows = [("channel", "peak flown", "offline", "paper", "t_peak flown", "offline", "final flown",
             "offline")]
    for name, m in flown.items():
        o, p = offline[name], PAPER_TABLE4[name]
        rows.append((name, f"{m['peak']:.3f}", f"{o['peak']:.3f}",
                     "none" if p.get("peak") is None else f"{p['peak']:g}",
                     f"{m['t_peak_s']:.2f}", f"{o['t_peak_s']:.2f}", f"{m['final']:.3f}",
                     f"{o['final']:.3f}"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    text = "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows)
    return text, {"flown": flown, "offline": offline, "paper_table4": PAPER_TABLE4, "t_step_s": t0}


def figure_result(client: MissionClient, mission: spec.Mission):
    """What the Figure-1 PNG shows: for `paper`, the 2 s from the step with its commands (and the
    paper's marks); otherwise the whole flight."""
    if mission.paper_metrics and client.stream_starts:
        t0 = client.stream_starts[-1]
        return record.to_result(client, "paper", t_from=t0, t_to=t0 + 2.0,
                                commands=(math.radians(-10), math.radians(10), math.radians(10), 1.0))
    return record.to_result(client, mission.name)


def run(args: argparse.Namespace) -> int:
    mission = resolve(args.mission)
    try:
        if args.deterministic:
            from quadsitl.scripted.deterministic import fly_deterministic

            client = fly_deterministic(mission).client
        else:
            client = fly_udp(mission, args.connect, args.spawn, args.speed, args.first_contact)
    except MissionError as exc:
        print(f"quadsitl mission {mission.name}: {exc}", file=sys.stderr)
        return 2
    verdicts = evaluate.judge_all(client)
    print(f"mission {mission.name}: {client.rx_messages} messages received, "
          f"{client.setpoints_sent} setpoints sent, {client.mission_time:.2f} s of simulated time\n")
    for t, text in client.events:
        print(f"  t = {t:7.2f} s  {text}")
    print()
    if verdicts:
        print(evaluate.table(verdicts))
    doc = {"mission": mission.name, "error": client.error,
           "expectations": [{"what": v.expectation.describe(), "line": v.expectation.line,
                             "location": v.expectation.location,
                             "passed": v.passed, "detail": v.detail} for v in verdicts]}
    if mission.paper_metrics and client.error is None:
        text, metrics = paper_report(client, mission)
        print("\nTable 4 from the telemetry received, beside the offline run:\n" + text)
        doc["table4"] = metrics
    out = args.out
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        record.write_csv(client, out / "telemetry.csv")
        (out / "result.json").write_text(json.dumps(doc, indent=2, default=str) + "\n")
        from quadsitl.viz.figure import write_figure
        from quadsitl.viz.rerun_log import write_recording

        write_recording(record.to_result(client, mission.name), out / "recording.rrd",
                        events=client.events)
        write_figure(figure_result(client, mission), out / "figure.png")
        print(f"\nwrote {out / 'telemetry.csv'}, {out / 'result.json'}, {out / 'recording.rrd'}, "
              f"{out / 'figure.png'}")
    if args.rerun:
        from quadsitl.viz.rerun_log import log_result, parse_rerun_option

        mode, target = parse_rerun_option(args.rerun)
        try:
            print(f"rerun: {log_result(record.to_result(client, mission.name), mode, target, events=client.events)}")
        except Exception as exc:  # noqa: BLE001 - a missing viewer must not lose the verdict
            print(f"quadsitl: rerun: {exc}", file=sys.stderr)
    if client.error:
        print(f"\nFAILED: {client.error}", file=sys.stderr)
        return 1
    failed = [v for v in verdicts if not v.passed]
    if failed:
        print(f"\nFAILED: {len(failed)} of {len(verdicts)} expectations", file=sys.stderr)
        return 1
    print(f"\npassed: {len(verdicts)} expectations")
    return 0
