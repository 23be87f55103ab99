"""Markdown tables from a compare directory (``runs.csv``), for docs/results.md.

Each algorithm's completion is also given as a ratio to the sound upper bound of
its run's setting (``upper_bound`` column, docs/bounds.md; mean of per-seed
ratios), and each table ends with the gap between the best row and the bound.
``oracle`` is the myopic centralized planner (global knowledge, per epoch): a
row like the others, not a ceiling.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tools.outputs.runfolder import need_folder
from tools.runs.compare import ci95, read_table

COLUMNS = (
    ("completion_rate", "completion", 100.0, "{:.1f} ± {:.1f} %"),
    ("weighted_completion_rate", "weighted", 100.0, "{:.1f} %"),
    ("epoch_wall_s_mean", "epoch wall", 1e3, "{:.1f} ms"),
    ("agent_wall_s_p99", "agent p99", 1e3, "{:.1f} ms"),
    ("critical_s_p50", "critical p50", 1e3, "{:.1f} ms"),
    ("critical_s_p99", "critical p99", 1e3, "{:.1f} ms"),
    ("cpu_s_total", "agents' CPU", 1.0, "{:.2f} s"),
    ("rounds_mean", "rounds", 1.0, "{:.1f}"),
    ("frames_sent", "frames sent", 1.0, "{:.0f}"),
    ("frames_wire", "wire frames", 1.0, "{:.0f}"),
    ("agent_calls", "agent calls", 1.0, "{:.0f}"),
    ("mean_moving_distance_km", "moved km/agent", 1.0, "{:.2f}"),
    ("charging_events", "charges", 1.0, "{:.1f}"),
)

#: what a row name means where it is not obvious
DESCRIPTIONS = {"oracle": "myopic centralized planner (global knowledge, per epoch)",
                "hindsight": "offline whole-run plan (global knowledge of the future), achieved"}
#: the reference row whose completion is achieved with everything known (docs/bounds.md)
HINDSIGHT = "hindsight"


def _bound(r: dict[str, str]) -> float | None:
    v = r.get("upper_bound", "")
    return float(v) if v not in ("", None) else None


#: the commands that wrote a compare folder, one a line (``swarm compare`` adds its own)
COMMANDS_FILE = "commands.txt"


def record_command(run_dir: Path, command: str) -> Path:
    """Add ``command`` to ``run_dir``'s :data:`COMMANDS_FILE` (once), atomically."""
    from swarm.infra.atomic_files import atomic_write_text

    path = Path(run_dir) / COMMANDS_FILE
    have = path.read_text(encoding="utf-8").splitlines() if path.is_file() else []
    if command not in have:
        have.append(command)
    return atomic_write_text(path, "\n".join(have) + "\n")


def _seed_text(seeds: Sequence[int]) -> str:
    s = sorted(set(seeds))
    if len(s) > 1 and s == list(range(s[0], s[-1] + 1)):
        return f"{s[0]}-{s[-1]}"
    return ",".join(map(str, s))


def made_by(run_dir: Path, rows: Sequence[dict[str, str]]) -> list[str]:
    """The commands that made the folder's rows: those ``swarm compare`` recorded, or
    (a folder from the API, or an older one) one ``swarm compare`` per setting that makes
    the same rows."""
    path = Path(run_dir) / COMMANDS_FILE
    if path.is_file():
        cmds = [c for c in path.read_text(encoding="utf-8").splitlines() if c.strip()]
        if cmds:
            return cmds
    by: dict[str, list[dict[str, str]]] = defaultdict(list)
    for r in rows:
        by[r["setting"]].append(r)
    out = []
    for setting, g in by.items():
        algos = ",".join(dict.fromkeys(r["algorithm"] for r in g))
        scen = ",".join(dict.fromkeys(r["scenario"] for r in g))
        opts = "".join(f" --{k.replace('_', '-')} {v}" for k, _, v in
                       (kv.partition("=") for kv in setting.split(",")) if setting != "default"
                       and k in ("limit_time", "interval", "radius"))
        out.append(f"swarm compare --algos {algos} --scenarios {scen} --seeds "
                   f"{_seed_text([int(r['seed']) for r in g])}{opts} --out {run_dir}")
    return out


def markdown(run_dir: Path, command: str | None = None, order: Sequence[str] = ()) -> str:
    """The folder's tables; the header names ``command`` (default: the commands that
    made the folder, :func:`made_by`)."""
    rows = read_table(need_folder(run_dir) / "runs.csv", ("algorithm", "scenario", "setting", "seed",
                                             "completion_rate"))
    for n, r in enumerate(rows, start=2):
        for key, *_ in COLUMNS:
            try:
                float(r.get(key) or 0.0)
            except ValueError:
                raise ValueError(f"{run_dir / 'runs.csv'}: line {n}: {key} {r[key]!r} is not "
                                 f"a number") from None
    if not rows:
        raise ValueError(f"{run_dir / 'runs.csv'} has no runs")
    by: dict[tuple[str, str, str], list[dict[str, str]]] = defaultdict(list)
    for r in rows:
        by[(r["scenario"], r["setting"], r["algorithm"])].append(r)
    cmds = [command] if command else made_by(run_dir, rows)
    out = [f"Produced by {', then '.join(f'`{c}`' for c in cmds)} (then `swarm report {run_dir}`). "
           "\"bound\" is the sound upper bound of `swarm bound` (docs/bounds.md) for each "
           "run's scenario and setting; \"ratio to bound\" the mean of per-seed "
           "completion / bound.", ""]
    scenarios = sorted({(k[0], k[1]) for k in by})
    for scen, setting in scenarios:
        algos = sorted({k[2] for k in by if k[:2] == (scen, setting)},
                       key=lambda a: (order.index(a) if a in order else len(order), a))
        seeds = len(by[(scen, setting, algos[0])])
        out.append(f"### {scen} ({setting}, {seeds} seeds)")
        out.append("")
        # per seed, the hindsight row's completion: each row's ratio to it, when it ran
        hs = {r["seed"]: float(r["completion_rate"]) for r in by.get((scen, setting, HINDSIGHT), [])}
        head = ["algorithm", *[c[1] for c in COLUMNS], "bound", "ratio to bound",
                *(["ratio to hindsight"] if hs else [])]
        out.append("| " + " | ".join(head) + " |")
        out.append("|" + "---|" * len(head))
        best: tuple[float, str] = (-1.0, "")
        bounds: list[float] = []
        for a in algos:
            g = by[(scen, setting, a)]
            name = f"{a} ({DESCRIPTIONS[a]})" if a in DESCRIPTIONS else a
            cells = [name]
            for key, _, scale, fmt in COLUMNS:
                if any(r.get(key) in (None, "") for r in g):  # run before the column existed
                    cells.append("-")
                    continue
                m, h = ci95([float(r[key]) * scale for r in g])
                if len(g) == 1 and fmt.count("{") == 2:  # one seed has no interval
                    cells.append(fmt.replace(" ± {:.1f}", "").format(m) + " (n = 1)")
                    continue
                cells.append(fmt.format(m, h) if fmt.count("{") == 2 else fmt.format(m))
            bs = [b for b in (_bound(r) for r in g) if b is not None]
            ratios = [float(r["completion_rate"]) / b for r in g
                      if (b := _bound(r)) is not None and b > 0]
            cells.append(f"{100 * sum(bs) / len(bs):.1f} %" if bs else "-")
            cells.append(f"{sum(ratios) / len(ratios):.3f}" if ratios else "-")
            if hs:
                hr = [float(r["completion_rate"]) / hs[r["seed"]] for r in g
                      if hs.get(r["seed"], 0) > 0]
                cells.append(f"{sum(hr) / len(hr):.3f}" if hr else "-")
            out.append("| " + " | ".join(cells) + " |")
            comp = sum(float(r["completion_rate"]) for r in g) / len(g)
            if a != HINDSIGHT:
                best = max(best, (comp, a))
            bounds = bounds or bs
        if bounds:
            bmean = sum(bounds) / len(bounds)
            out.append("")
            out.append(f"Best row: {best[1]}, {100 * best[0]:.1f} %; bound {100 * bmean:.1f} %; "
                       f"gap {100 * (bmean - best[0]):.1f} points.")
            if hs:
                hmean = sum(hs.values()) / len(hs)
                out.append(f"The optimum lies in [hindsight, bound] = [{100 * hmean:.1f} %, "
                           f"{100 * bmean:.1f} %] (gap {100 * (bmean - hmean):.1f} points); the "
                           f"best online row is {100 * (hmean - best[0]):.1f} points below "
                           "hindsight.")
        out.append("")
        out += _llm_table([(a, by[(scen, setting, a)]) for a in algos])
    return "\n".join(out)


def _llm_table(groups: Sequence[tuple[str, Sequence[dict[str, str]]]]) -> list[str]:
    """The model requests of the llm rows (docs/llm.md): per run means, invalid answers
    summed over the seeds by kind."""
    rows = [(a, g) for a, g in groups if all(r.get("llm_requests") not in (None, "") for r in g)]
    if not rows:
        return []
    out = ["| llm row | requests/run | invalid/run | invalid by kind (all seeds) | "
           "answer p50 | answer p99 | tokens/run |", "|---|---|---|---|---|---|---|"]
    for a, g in rows:
        kinds: dict[str, int] = defaultdict(int)
        for r in g:
            for part in (r.get("llm_invalid_kinds") or "").split():
                k, _, n = part.partition("=")
                kinds[k] += int(n or 0)

        def m(key: str, scale: float = 1.0, g: Sequence[dict[str, str]] = g) -> float:
            return sum(float(r[key]) for r in g) / len(g) * scale

        out.append(f"| {a} | {m('llm_requests'):.1f} | {m('llm_invalid'):.1f} | "
                   f"{', '.join(f'{k} {n}' for k, n in sorted(kinds.items())) or 'none'} | "
                   f"{m('llm_answer_s_p50', 1e3):.1f} ms | {m('llm_answer_s_p99', 1e3):.1f} ms | "
                   f"{m('llm_tokens'):.0f} |")
    return [*out, ""]


def _cell(vals: Sequence[float], scale: float = 100.0, unit: str = " %", digits: int = 1) -> str:
    if not vals:
        return "-"
    m, h = ci95([v * scale for v in vals])
    if len(vals) == 1:  # one seed has no interval: say so rather than "± 0.0"
        return f"{m:.{digits}f}{unit} (n = 1)"
    return f"{m:.{digits}f} ± {h:.{digits}f}{unit}"


def _present(by: dict[tuple[str, str, str], list[dict[str, str]]], a: str, p: Any,
             key: str) -> list[float]:
    """The ``key`` values of a setting's runs, leaving out rows from before the column."""
    return [float(r[key]) for r in by.get((a, p.scenario, p.setting), [])
            if r.get(key) not in (None, "")]


def group_markdown(rows: Sequence[dict[str, str]], group: Any) -> str:
    """Tables of one experiment group (``runs.csv`` rows) for docs/experiments.md.

    Line groups: per panel, one row per algorithm and one column per setting
    (completion, mean ± 95 % CI over seeds), then the bound row. Coupling: per
    dataset, one row per radius (coupling strength, completion and decision time of
    each algorithm, bound). Bars: per dataset, one row per algorithm. Radios: per radio,
    one row per algorithm (completion, critical path p50 and p99, deadline cuts, the
    collision share, the busiest neighbourhood's air per phase, minutes lost to
    negotiation per agent).
    """
    by: dict[tuple[str, str, str], list[dict[str, str]]] = defaultdict(list)
    for r in rows:
        by[(r["algorithm"], r["scenario"], r["setting"])].append(r)
    algos = [a for a in group.algorithms if any(k[0] == a for k in by)]

    def vals(a: str, p: Any, key: str) -> list[float]:
        return [float(r[key]) for r in by.get((a, p.scenario, p.setting), [])]

    def bound(p: Any) -> str:
        seen = {r["seed"]: b for (_, s, st), g in by.items() if (s, st) == (p.scenario, p.setting)
                for r in g if (b := _bound(r)) is not None}
        return _cell(list(seen.values())) if seen else "-"

    def best_gap(p: Any) -> str:
        # the best online row: the hindsight reference row is not one
        means = [sum(v) / len(v) for a in algos
                 if a != HINDSIGHT and (v := vals(a, p, "completion_rate"))]
        bs = {r["seed"]: b for (_, s, st), g in by.items() if (s, st) == (p.scenario, p.setting)
              for r in g if (b := _bound(r)) is not None}
        if not means or not bs:
            return "-"
        return f"{100 * (sum(bs.values()) / len(bs) - max(means)):.1f}"

    out: list[str] = []
    for panel in group.panels:
        if not any((k[1], k[2]) == (p.scenario, p.setting) for p in panel.points for k in by):
            continue  # a panel this folder has no runs of (a data set not run)
        if group.kind == "lines":
            out += [f"**{panel.title}** ({panel.xlabel}): completion", "",
                    "| algorithm | " + " | ".join(p.x for p in panel.points) + " |",
                    "|---|" + "---|" * len(panel.points)]
            for a in algos:
                name = f"{a} (myopic planner)" if a == "oracle" else a
                out.append(f"| {name} | " + " | ".join(
                    _cell(vals(a, p, "completion_rate")) for p in panel.points) + " |")
            out.append("| **upper bound** | " + " | ".join(bound(p) for p in panel.points)
                       + " |")
            out.append("| gap, best row to bound (points) | " + " | ".join(
                best_gap(p) for p in panel.points) + " |")
        elif group.kind == "coupling":
            head = ["radius", "coupling strength"]
            for a in algos:
                head += [f"{a} completion", f"{a} critical p50 ms", f"{a} epoch wall ms"]
            out += [f"**{panel.title}**", "", "| " + " | ".join([*head, "upper bound"]) + " |",
                    "|" + "---|" * (len(head) + 1)]
            for p in panel.points:
                cs = vals(algos[0], p, "coupling_strength") if algos else []
                cells = [p.x, f"{sum(cs) / len(cs):.3f}" if cs else "-"]
                for a in algos:
                    cells += [_cell(vals(a, p, "completion_rate")),
                              _cell(_present(by, a, p, "critical_s_p50"), 1e3, ""),
                              _cell(vals(a, p, "epoch_wall_s_mean"), 1e3, "")]
                out.append("| " + " | ".join([*cells, bound(p)]) + " |")
        elif group.kind == "radios":
            p = panel.points[0]
            out += [f"**{panel.title}**", "",
                    "| algorithm | completion | critical p50 ms | critical p99 ms | "
                    "deadline cuts | collisions | busiest air ms/phase | "
                    "negotiation min/agent |", "|---|---|---|---|---|---|---|---|"]
            for a in algos:
                cuts = _present(by, a, p, "deadline_cuts")
                out.append(f"| {a} | {_cell(vals(a, p, 'completion_rate'))} | "
                           f"{_cell(_present(by, a, p, 'critical_s_p50'), 1e3, '')} | "
                           f"{_cell(_present(by, a, p, 'critical_s_p99'), 1e3, '')} | "
                           f"{_cell(cuts, 1.0, '')} | "
                           f"{_cell(_present(by, a, p, 'collision_share'))} | "
                           f"{_cell(_present(by, a, p, 'airtime_busiest_s'), 1e3, '')} | "
                           f"{_cell(_present(by, a, p, 'negotiation_min_per_agent'), 1.0, '', 2)} |")
        else:
            p = panel.points[0]
            out += [f"**{panel.title}**", "",
                    "| algorithm | completion | critical p50 ms | agent critical p50 ms | "
                    "agents' CPU s | agent decision wall ms | epoch wall ms | moved km/agent |",
                    "|---|---|---|---|---|---|---|---|"]
            for a in algos:
                out.append(f"| {a} | {_cell(vals(a, p, 'completion_rate'))} | "
                           f"{_cell(_present(by, a, p, 'critical_s_p50'), 1e3, '')} | "
                           f"{_cell(_present(by, a, p, 'agent_critical_s_p50'), 1e3, '')} | "
                           f"{_cell(_present(by, a, p, 'cpu_s_total'), 1.0, '')} | "
                           f"{_cell(vals(a, p, 'agent_wall_s_mean'), 1e3, '')} | "
                           f"{_cell(vals(a, p, 'epoch_wall_s_mean'), 1e3, '')} | "
                           f"{_cell(vals(a, p, 'mean_moving_distance_km'), 1.0, '')} |")
            out.append(f"| **upper bound** | {bound(p)} | | | | | | |")
        out.append("")
    return "\n".join(out)
