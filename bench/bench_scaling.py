"""How the embedded run's cost grows with the cell (issue 11, item 4): 6, 12 and 24 joints.

One bus, 10 ms SYNC, every joint in CSP (24 drives' RPDO2 and TPDO1 fit 1 Mbit/s there). The
bigger cells are the Stanford arm side by side, 2 or 4 times: generated here into a temporary
directory from configs/stanford_arm.xml (each copy's bodies, joints and motors renamed
``<name>_a<k>``, its pedestal 1.5 m along y from the last), configs/stanford_arm.yaml (the rack)
and configs/robot.yaml (the host), node ids 1..N in order; the first arm keeps its names, so
the 6-joint case is the bundled one. The program is the bundled example
(configs/programs/via_then.al) with every joint tuple repeated once per arm: each arm makes
the same multi-via move, THEN code at each via.

Each case runs as ``bench/bench_embedded.py`` runs one (a fresh process; see there for what
the figures mean): the program's real-time factor and wall time per SYNC from ``--repeat``
clean runs (median), and the per-SYNC split into host, rack, wire and log from a run of its
own. Prints JSON.

Run:  python bench/bench_scaling.py [--arms 1 2 4] [--repeat 2] [--tree DIR]
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import re
import statistics
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench.bench_embedded import spawn

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
PER_ARM = 6
SPACING_M = 1.5


def _suffix(k: int) -> str:
    return "" if k == 0 else f"_a{k}"


def cell_model(arms: int) -> str:
    """The MJCF of ``arms`` Stanford arms side by side (renamed copies of the one)."""
    tree = ET.parse(CONFIGS / "stanford_arm.xml")
    root = tree.getroot()
    world, actuators = root.find("worldbody"), root.find("actuator")
    assert world is not None and actuators is not None
    pedestal = world.find("body[@name='pedestal']")
    motors = list(actuators)
    assert pedestal is not None
    for k in range(1, arms):
        body = copy.deepcopy(pedestal)
        for el in body.iter():
            if "name" in el.attrib:
                el.attrib["name"] += _suffix(k)
        body.attrib["pos"] = f"0 {SPACING_M * k:g} 0"
        world.append(body)
        for m in motors:
            c = copy.deepcopy(m)
            c.attrib["name"] += _suffix(k)
            c.attrib["joint"] += _suffix(k)
            actuators.append(c)
    return ET.tostring(root, encoding="unicode")


def _joints(joints: list[dict], arms: int) -> list[dict]:
    out = []
    for k in range(arms):
        for i, j in enumerate(joints):
            c = dict(j)
            c["name"] = j["name"] + _suffix(k)
            c["node_id"] = k * PER_ARM + i + 1
            out.append(c)
    return out


def cell_program(arms: int) -> str:
    """via_then.al with every 6-value joint tuple repeated once per arm."""
    text = (CONFIGS / "programs" / "via_then.al").read_text()

    def widen(m: re.Match[str]) -> str:
        return "(" + ", ".join([m.group(1)] * arms) + ")"

    return re.sub(r"\(((?:[^(),]+,){5}[^(),]+)\)", widen, text)


def write_cell(arms: int, where: Path) -> dict[str, str]:
    """The rack, host config, model and program of a cell of ``arms`` arms, in ``where``."""
    model = where / "cell.xml"
    model.write_text(cell_model(arms))
    rack = yaml.safe_load((CONFIGS / "stanford_arm.yaml").read_text())
    rack["model"] = str(model)
    rack["joints"] = _joints(rack["joints"], arms)
    host = yaml.safe_load((CONFIGS / "robot.yaml").read_text())
    host["model"] = str(model)
    host.pop("drive_profiles", None)  # (anchors only; already expanded into the joints)
    host["joints"] = [{**j, "eds": str(CONFIGS / j["eds"])}
                      for j in _joints(host["joints"], arms)]
    paths = {"rack": where / "rack.yaml", "robot": where / "robot.yaml",
             "program": where / "program.al"}
    paths["rack"].write_text(yaml.safe_dump(rack, sort_keys=False))
    paths["robot"].write_text(yaml.safe_dump(host, sort_keys=False))
    paths["program"].write_text(cell_program(arms))
    return {k: str(v) for k, v in paths.items()}


def run_cell(arms: int, repeat: int) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="bench-scaling-") as tmp:
        case: dict[str, Any] = write_cell(arms, Path(tmp))
        clean = [spawn(case) for _ in range(repeat)]
        split = spawn({**case, "split": True})
    prog = [r["program"] for r in clean]
    return {
        "joints": clean[0]["joints"],
        "exit_status": sorted({r["exit_status"] for r in clean}),
        "program_virtual_s": prog[0]["virtual_s"],
        "program_real_time_factor": round(statistics.median(p["real_time_factor"]
                                                            for p in prog), 2),
        "program_real_time_factor_best": max(p["real_time_factor"] for p in prog),
        "program_wall_per_sync_us": round(statistics.median(p["wall_per_sync_us"]
                                                            for p in prog), 1),
        "program_cpu_per_sync_us": round(statistics.median(p["cpu_per_sync_us"]
                                                           for p in prog), 1),
        "boot_wall_s": round(statistics.median(r["boot"]["wall_s"] for r in clean), 3),
        "max_rss_mib": max(r["max_rss_mib"] for r in clean),
        "candump_frames": clean[0]["candump_frames"],
        "split_run": {"program_wall_per_sync_us": split["program"]["wall_per_sync_us"],
                      "per_sync_us": split["per_sync_us"]},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arms", type=int, nargs="+", default=[1, 2, 4])
    ap.add_argument("--repeat", type=int, default=2, help="clean runs per case")
    ap.add_argument("--tree", type=Path, metavar="DIR",
                    help="measure DIR's packages instead of this checkout's")
    args = ap.parse_args()
    if args.tree is not None:
        os.environ["HAL_HIL_TREE"] = str(args.tree.resolve())
    cases = [run_cell(n, args.repeat) for n in args.arms]
    base = cases[0]
    for c in cases:
        for k in ("program_wall_per_sync_us", "program_cpu_per_sync_us"):
            c[k.replace("program_", "") + "_over_first"] = round(c[k] / base[k], 2)
    print(json.dumps({"sync_period_ms": 10.0, "cases": cases}, indent=2))


if __name__ == "__main__":
    main()
