"""The learning rows' figures: MADL and QMIX with the shipped checkpoints against an
untrained network of the same shape on the default scenario, and the generalization
test (trained on Random_1 at (50, 30, 20), evaluated elsewhere without retraining).

    python -m bench.learning_rows [--seeds 0-4] [--jobs 2] [--out runs/learning]
        [--algos madl,qmix,hoas-paln] [--part default|general|all]

Every run is a ``tools.runs.single.run_once`` in memory; its result is kept under ``--out``
(so an interrupted sweep resumes) and the tables are printed as markdown. Needs the
``[learn]`` extra.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from scenarios.generate import TABLE_1, generate_row
from scenarios.model import save_scenario
from swarm.algorithms.learned import CHECKPOINT_DIR
from swarm.infra.processes import Workers
from tools.runs.single import RunSpec, run_once

DEFAULT = "random_1"
#: (label, scenario spec or None for the built (70, 50, 30) row)
GENERAL = (("agents (30, 20, 10)", "random_10"), ("agents (70, 50, 30)", None),
           ("online 40 min", "random_8"), ("online 80 min", "random_9"),
           ("bicycle", "bicycle"), ("taxi", "taxi"), ("ridehail", "ridehail"), ("napa", "napa"))
ROW_70_50_30 = replace(TABLE_1["random_1"], workers=70, uavs=50, vehicles=30)


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def _untrained(out: Path) -> Path:
    """The network ``swarm train X --episodes 0 --seed 0`` writes (same shape, initial weights)."""
    import torch

    from swarm.algorithms import policy_net

    path = out / "untrained.pt"
    if not path.exists():
        torch.manual_seed(0)
        policy_net.save(policy_net.PolicyNet(), path, {"command": "swarm train madl --episodes 0"})
    return path


def _scaled(out: Path, seed: int) -> str:
    path = out / "scenarios" / f"random_1-70-50-30-s{seed}.json"
    if not path.exists():
        sc = generate_row(ROW_70_50_30, seed, "random_1-70-50-30", 1)
        save_scenario(sc.model_copy(update={"name": f"random_1-70-50-30-s{seed}"}), path)
    return str(path)


def _one(key: str, spec: RunSpec, path: Path) -> tuple[str, dict[str, Any]]:
    if path.exists():
        return key, json.loads(path.read_text())
    res = run_once(spec)
    doc = {k: res[k] for k in ("completion_rate", "tasks_completed", "tasks_total",
                               "agent_errors", "phase_timeouts", "schedule_digest")}
    doc["epoch_wall_s_mean"] = res["decision"]["epoch_wall_s_mean"]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc))
    return key, doc


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.learning_rows", description=__doc__)
    p.add_argument("--seeds", default="0-4")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", type=Path, default=Path("runs/learning"))
    p.add_argument("--algos", default="madl,qmix,hoas-paln")
    p.add_argument("--part", default="all", choices=("default", "general", "all"))
    a = p.parse_args(argv)
    seeds = _seeds(a.seeds)
    algos = a.algos.split(",")
    a.out.mkdir(parents=True, exist_ok=True)
    untrained = _untrained(a.out)
    jobs: dict[str, tuple[RunSpec, Path]] = {}
    rows_default: list[tuple[str, str]] = []
    for algo in algos:
        rows_default.append((algo, f"{algo} (shipped)" if algo in ("madl", "qmix") else algo))
        if algo in ("madl", "qmix"):
            rows_default.append((f"{algo}@untrained", f"{algo} (untrained, same shape)"))
    if a.part in ("default", "all"):
        for key, _label in rows_default:
            algo, _, w = key.partition("@")
            params = {"weights": str(untrained)} if w else {}
            for s in seeds:
                jobs[f"default|{key}|{s}"] = (
                    RunSpec(scenario=DEFAULT, algorithm=algo, seed=s, algo_params=params),
                    a.out / "default" / key / f"{s}.json")
    if a.part in ("general", "all"):
        for label, scen in GENERAL:
            for algo in algos:
                for s in seeds:
                    spec = scen if scen is not None else _scaled(a.out, s)
                    jobs[f"general|{label}|{algo}|{s}"] = (
                        RunSpec(scenario=spec, algorithm=algo, seed=s),
                        a.out / "general" / label.replace(" ", "_").replace(",", "") / algo
                        / f"{s}.json")
    got: dict[str, dict[str, Any]] = {}
    with Workers(a.jobs, name="bench-learning") as pool:
        calls = ((k, (k, spec, path)) for k, (spec, path) in jobs.items())
        for n, (k, answer, failed) in enumerate(pool.map(_one, calls), 1):
            if failed is not None:
                raise SystemExit(f"{k}: {failed}")
            got[k] = answer[1]
            print(f"[{n}/{len(jobs)}] {k}: {got[k]['completion_rate']:.1%}", file=sys.stderr,
                  flush=True)

    def cell(keys: list[str]) -> str:
        vals = [got[k]["completion_rate"] for k in keys if k in got]
        if not vals:
            return "-"
        errs = sum(got[k]["agent_errors"] + got[k]["phase_timeouts"] for k in keys if k in got)
        sd = float(np.std(vals, ddof=1)) if len(vals) > 1 else 0.0
        return f"{np.mean(vals):.1%} ± {sd:.1%}" + (f" ({errs} errors)" if errs else "")

    if a.part in ("default", "all"):
        print(f"\n#### {DEFAULT}, seeds {a.seeds}: completion (mean ± sd over seeds)\n")
        print("| row | completion | per seed | epoch wall |")
        print("|---|---|---|---|")
        for key, label in rows_default:
            ks = [f"default|{key}|{s}" for s in seeds]
            per = ", ".join(f"{got[k]['completion_rate']:.1%}" for k in ks if k in got)
            wall = np.mean([got[k]["epoch_wall_s_mean"] for k in ks if k in got]) * 1e3
            print(f"| {label} | {cell(ks)} | {per} | {wall:.1f} ms |")
    if a.part in ("general", "all"):
        print(f"\n#### Generalization, seeds {a.seeds}: completion (mean ± sd over seeds), no "
              f"retraining\n")
        print("| evaluated on | " + " | ".join(algos) + " |")
        print("|---|" + "---|" * len(algos))
        for label, _scen in GENERAL:
            cells = [cell([f"general|{label}|{algo}|{s}" for s in seeds]) for algo in algos]
            print(f"| {label} | " + " | ".join(cells) + " |")
    print(f"\ncheckpoints: {CHECKPOINT_DIR}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
