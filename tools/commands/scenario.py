"""`swarm scenario ...`: generate, build, import, show, plot, schema."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tools.commands.options import Choices

if TYPE_CHECKING:  # (each command imports what it uses: building the parser imports none)
    from scenarios.importer import ImportResult


def _floats(n: int | tuple[int, ...], what: str) -> Any:
    counts = (n,) if isinstance(n, int) else n

    def parse(text: str) -> tuple[float, ...]:
        try:
            vals = tuple(float(v) for v in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what}: expected numbers separated by commas, "
                                             f"got {text!r}") from None
        if len(vals) not in counts:
            raise argparse.ArgumentTypeError(f"{what}: expected {' or '.join(map(str, counts))} "
                                             f"values, got {text!r}")
        return vals
    return parse


def _agents(text: str) -> tuple[int, int, int]:
    try:
        w, u, v = (int(p) for p in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--agents: expected WORKERS,UAVS,VEHICLES (three integers), got {text!r}") from None
    return w, u, v


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    s = sub.add_parser("scenario", help="generate, build, import, show, plot or describe scenarios")
    ss = s.add_subparsers(dest="scmd", required=True)
    g = ss.add_parser("generate", help="write a generated scenario (Table 1)")
    g.add_argument("name", choices=Choices("scenarios.generate", "GENERATOR_NAMES"), metavar="NAME",
                   help="random_1 ... random_27")
    g.add_argument("--seed", type=int, default=0, help="instance seed")
    g.add_argument("--scale", type=float, default=1.0, metavar="K",
                   help="K times the agents, tasks and charge points on an area K times "
                        "larger (same density; K may be fractional; default 1)")
    g.add_argument("--out", type=Path, default=None,
                   help="file (default NAME-sSEED.json, NAME-xK-sSEED.json when scaled)")
    g.set_defaults(func=_generate)

    b = ss.add_parser("build", help="build a real-world scenario from the shared public data")
    b.add_argument("name", choices=Choices("scenarios.builders", "BUILDER_NAMES"), metavar="NAME",
                   help="%(choices)s")
    b.add_argument("--seed", type=int, default=0, help="agents' draws (default 0)")
    b.add_argument("--data-dir", type=Path, default=None,
                   help="folder of the public data (default: $SWARM_DATA_DIR, else the data shipped "
                        "in the package)")
    b.add_argument("--out", type=Path, default=None, help="file (default NAME-sSEED.json)")
    b.set_defaults(func=_build)

    i = ss.add_parser("import", help="make a scenario from your own data (CSV, GeoJSON, trips)",
                      description="Make a scenario from your own demand data: a CSV of events "
                                  "(with or without a header row), GeoJSON points or polygons, "
                                  "or trajectories (a column of coordinate lists). Columns are "
                                  "named or numbered (1 = first), or detected.")
    i.add_argument("points", type=Path, metavar="FILE",
                   help="demand events: CSV rows, GeoJSON features or trips")
    i.add_argument("--format", choices=Choices("scenarios.importer", "FORMATS"), default="auto",
                   metavar="{auto,csv,geojson,trajectories}",
                   help="auto: GeoJSON by name (.geojson/.json) or content, trajectories when "
                        "--trajectory-column is given, else CSV")
    i.add_argument("--no-header", action="store_true",
                   help="the CSV has no header row (default: detected: a first row of numbers)")
    i.add_argument("--lat", default=None, help="latitude column, name or number (default: detected)")
    i.add_argument("--lon", default=None, help="longitude column, name or number (default: detected)")
    i.add_argument("--time", default=None, help="time column (default: detected, if unambiguous)")
    i.add_argument("--no-time", action="store_true", help="ignore any time column")
    i.add_argument("--weight", default=None,
                   help="weight column or GeoJSON property (positive numbers; default: none, "
                        "every event counts 1)")
    i.add_argument("--trajectory-column", default=None, metavar="COLUMN",
                   help="trajectory files: the column of coordinate lists (default: detected, "
                        "e.g. POLYLINE, with --format trajectories)")
    i.add_argument("--demand", choices=Choices("scenarios.importer", "DEMANDS"), default="ends",
                   metavar="{pickup,dropoff,ends,every}",
                   help="trajectories: which points of a trip are demand")
    i.add_argument("--coords", choices=("lonlat", "latlon"), default="lonlat",
                   help="trajectories: order of each coordinate pair")
    i.add_argument("--sample-s", type=float, default=None,
                   help="trajectories: seconds between points, for their times (default: every "
                        "point at the trip's start time)")
    i.add_argument("--weight-agg", choices=("sum", "max", "mean"), default="sum",
                   help="a cell's demand from its events' weights (default sum)")
    i.add_argument("--charges", type=Path, default=None, metavar="CHARGES.csv",
                   help="stations/depots for the charge points (default: k-means of the demand)")
    i.add_argument("--charges-lat", default=None, help="latitude column of CHARGES (default: detected)")
    i.add_argument("--charges-lon", default=None, help="longitude column of CHARGES (default: detected)")
    i.add_argument("--charges-id", default=None,
                   help="id column of CHARGES (default: detected, or row order)")
    i.add_argument("--cell-km", type=float, default=1.0, help="cell size, km (default 1)")
    i.add_argument("--tasks", type=int, default=80, help="task points K (default 80)")
    i.add_argument("--charges-k", type=int, default=20, help="charge points K (default 20)")
    i.add_argument("--agents", type=_agents, default=(50, 30, 20), metavar="W,U,V",
                   help="workers, UAVs, vehicles (default 50,30,20)")
    i.add_argument("--online", type=_floats((1, 2), "--online"), default=(60.0,), metavar="MIN[,MAX]",
                   help="online minutes per agent, or a range (default 60)")
    i.add_argument("--bbox", "--box", dest="box", type=_floats(4, "--bbox"), default=None,
                   metavar="LAT_MIN,LON_MIN,LAT_MAX,LON_MAX",
                   help="crop to this box; LON_MIN > LON_MAX crosses the antimeridian "
                        "(default: no crop)")
    i.add_argument("--window", type=_floats(2, "--window"), default=None, metavar="W,H",
                   help="crop to a W x H km window (the densest one, or around --centre; default: "
                        "the data's extent)")
    i.add_argument("--centre", type=_floats(2, "--centre"), default=None, metavar="LAT,LON",
                   help="centre of the --window (and of the projection; default: the data's "
                        "middle)")
    i.add_argument("--crs", default=None,
                   help="projected CRS to use (default: a local transverse Mercator)")
    i.add_argument("--name", default=None, help="scenario name (default: the file's stem)")
    i.add_argument("--seed", type=int, default=0, help="agents' draws (default 0)")
    i.add_argument("--out", type=Path, required=True, help="scenario file to write")
    i.set_defaults(func=_import)

    sh = ss.add_parser("show", help="print a scenario's summary")
    sh.add_argument("file", type=Path, help="a scenario file")
    sh.set_defaults(func=_show)

    pl = ss.add_parser("plot", help="draw a scenario's task and charge points (PNG)")
    pl.add_argument("file", type=Path, help="a scenario file")
    pl.add_argument("--out", type=Path, default=None, help="PNG file (default FILE with .png)")
    pl.add_argument("--no-agents", action="store_true", help="leave out agents' start positions")
    pl.set_defaults(func=_plot)

    sc = ss.add_parser("schema", help="print (or write) the scenario JSON Schema")
    sc.add_argument("--out", type=Path, default=None, help="file (default: print)")
    sc.set_defaults(func=_schema)


def _generate(a: argparse.Namespace) -> int:
    from scenarios.generate import generate
    from scenarios.model import ScenarioError, save_scenario

    try:
        sc = generate(a.name, a.seed, a.scale)
    except ValueError as err:
        raise ScenarioError(str(err)) from None
    out = a.out or Path(f"{sc.name}.json")
    save_scenario(sc, out)
    print(f"wrote {out}")
    return 0


def _report(res: ImportResult) -> None:
    for r in res.summary["reads"]:
        bad = f", {r['bad']} bad row(s)" if r["bad"] else ""
        print(f"{r['source']}: {r['used']} of {r['rows']} rows used{bad}", file=sys.stderr)
        for line in r["bad_rows"]:
            print(f"  bad {line}", file=sys.stderr)
        if r["bad"] > len(r["bad_rows"]):
            print(f"  ... and {r['bad'] - len(r['bad_rows'])} more", file=sys.stderr)
        for line in r["recovered"]:
            print(f"  recovered {line}", file=sys.stderr)
        for line in r["notes"]:
            print(f"  note: {line}", file=sys.stderr)
    s = res.summary
    print(f"{s['events_in_area']} of {s['events']} events in the area, {s['occupied_cells']} "
          f"occupied cells of {s['cell_km']:g} km; tasks {s['tasks']['built']} (asked "
          f"{s['tasks']['requested']}), charges {s['charges']['used']} (asked "
          f"{s['charges']['requested']})", file=sys.stderr)
    for w in s.get("warnings", []):
        print(f"warning: {w}", file=sys.stderr)


def _build(a: argparse.Namespace) -> int:
    from scenarios.builders import build
    from scenarios.model import save_scenario

    res = build(a.name, a.seed, a.data_dir)
    _report(res)
    out = a.out or Path(f"{a.name}-s{a.seed}.json")
    save_scenario(res.scenario, out)
    print(f"wrote {out}")
    return 0


def _import(a: argparse.Namespace) -> int:
    from scenarios.importer import ImportSpec, import_file
    from scenarios.model import save_scenario

    online = tuple(a.online)
    spec = ImportSpec(
        name=a.name or a.points.stem, cell_km=a.cell_km, tasks=a.tasks, charges=a.charges_k,
        agents=a.agents, online_min=online[0], online_max=online[-1],
        box=tuple(a.box) if a.box else None, window_km=tuple(a.window) if a.window else None,
        centre=tuple(a.centre) if a.centre else None, crs=a.crs, weight_agg=a.weight_agg,
        meta={"imported_from": str(a.points)}
        | ({"charges_from": str(a.charges)} if a.charges else {}))
    res = import_file(a.points, fmt=a.format, lat=a.lat, lon=a.lon,
                      time=None if a.no_time else a.time, weight=a.weight,
                      detect_time=not a.no_time, header_row=False if a.no_header else None,
                      trajectory_column=a.trajectory_column, demand=a.demand, order=a.coords,
                      sample_s=a.sample_s, charges=a.charges, charges_lat=a.charges_lat,
                      charges_lon=a.charges_lon, charges_id=a.charges_id, seed=a.seed, spec=spec)
    _report(res)
    save_scenario(res.scenario, a.out)
    print(f"wrote {a.out}")
    return 0


def _short(value: Any, limit: int = 160) -> str:
    """A ``meta`` value (free-form: anything the file's author wrote) as one printable
    line: a string with a control character quoted as JSON, which escapes it."""
    text = _plain(value) if isinstance(value, str) else json.dumps(value, default=str)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _plain(text: str) -> str:
    from scenarios.model import control_character

    return json.dumps(text) if control_character(text) else text


def _show(a: argparse.Namespace) -> int:
    from scenarios.model import load_scenario

    sc = load_scenario(a.file)
    summary = sc.summary()
    meta = summary.pop("meta")
    for k, v in summary.items():
        print(f"{k:34s} {v}")
    paper = meta.get("table_1")
    if isinstance(paper, dict) and "agents" in paper:
        def of(x: Any) -> str:  # (free-form too)
            return _plain(str(x))

        print(f"{'paper Table 1 (' + of(meta.get('stands_in_for', '?')) + ')':34s} "
              f"area {of(paper.get('area'))}, tasks {of(paper.get('tasks'))}, charges "
              f"{of(paper.get('charges'))}, agents {of(tuple(paper.get('agents', ())))}, "
              f"online > {of(paper.get('online_min'))} min")
    for k, v in meta.items():
        if k == "import" and isinstance(v, dict):
            for ik, iv in v.items():
                if ik != "reads":
                    print(f"{'meta.import.' + _plain(ik):34s} {_short(iv)}")
            for r in v.get("reads", []):
                print(f"{'meta.import.read':34s} {_short(r, 400)}")
        else:
            print(f"{'meta.' + _plain(k):34s} {_short(v, 400 if k == 'choices' else 160)}")
    return 0


def _plot(a: argparse.Namespace) -> int:
    from scenarios.model import ScenarioError, load_scenario
    from tools.outputs.scenario_figures import plot_scenario

    sc = load_scenario(a.file)
    out = a.out or a.file.with_suffix(".png")
    if out.suffix.lower() != ".png":
        raise ScenarioError(f"--out {out}: the picture is a PNG, name it *.png")
    plot_scenario(sc, out, agents=not a.no_agents)
    print(f"wrote {out}")
    return 0


def _schema(a: argparse.Namespace) -> int:
    from scenarios.model import json_schema
    from tools.runs.single import emit_text

    emit_text(json.dumps(json_schema(), indent=1) + "\n", a.out)
    return 0
