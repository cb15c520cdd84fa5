"""``agv-planner``: serve the API, select exits, plan in-process, export the OpenAPI file, run benchmarks.

Every subcommand prints its output on stdout; progress and errors go to stderr. Bad input ends
with exit status 2 and one line on stderr naming the offending object; ``plan`` ends with 1 when
some floor has no trajectory (its result is still printed and written).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, get_args

from pydantic import ValidationError

from planner_core import COLLISION_MODELS, METHODS, InvalidMissionError, PlannerError, Rule, SolverOptions

EXIT_BAD_INPUT = 2
DEFAULT_OPENAPI_PATH = Path("openapi/openapi.json")
RULES: tuple[str, ...] = get_args(Rule)


class CommandError(Exception):
    """A failure the command reports as one line on stderr."""


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``agv-planner`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except CommandError as error:
        print(f"agv-planner: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = argparse.ArgumentParser(prog="agv-planner", description="Multi-floor AGV exit selection and trajectory planning.")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    serve = commands.add_parser("serve", help="run the HTTP API (settings also from AGV_PLANNER_* variables)")
    serve.add_argument("--host", help="bind address (default 127.0.0.1)")
    serve.add_argument("--port", type=int, help="TCP port (default 8000)")
    serve.add_argument(
        "--db",
        help="SQLite database file (default ./var/agv-planner.sqlite3), or a PostgreSQL URL postgresql://user@host/db (several servers)",
    )
    serve.add_argument("--workers", type=int, help="process-pool workers (default: CPU count)")
    serve.add_argument("--dask-scheduler", metavar="ADDRESS", help="send floor solves to this Dask scheduler, e.g. tcp://host:8786")
    serve.add_argument("--log-level", help="logging level (default info)")
    serve.set_defaults(handler=_serve)

    select = commands.add_parser("select-exits", help="list exit plans, the Pareto front and the chosen plan (paper, Table II)")
    select.add_argument("building", type=Path, metavar="BUILDING", help="building or scenario JSON file")
    select.add_argument("--mission", type=Path, metavar="FILE", help="mission JSON file (default: the scenario's mission)")
    select.add_argument("--rule", choices=RULES, default="utopia", help="selection rule (default utopia)")
    select.add_argument("--json", action="store_true", help="print the POST /v1/exit-selections response body")
    select.add_argument(
        "--collision-model", choices=COLLISION_MODELS, default="disc", help="the map the exits are chosen on (default disc, the paper's)"
    )
    select.set_defaults(handler=_select_exits)

    plan = commands.add_parser(
        "plan", help="choose exits and solve every floor in this process (no server); exit status 1 when a floor has no trajectory"
    )
    plan.add_argument("building", type=Path, metavar="BUILDING", help="building or scenario JSON file")
    plan.add_argument("--mission", type=Path, metavar="FILE", help="mission JSON file (default: the scenario's mission)")
    plan.add_argument("--method", choices=METHODS, default="hierarchical", help="solve method (default hierarchical)")
    plan.add_argument(
        "--collision-model",
        choices=COLLISION_MODELS,
        default="disc",
        help="disc (the paper's, default) or rectangle (the real body: doors, docks, parking)",
    )
    plan.add_argument("--out", type=Path, metavar="FILE", help="write the full result JSON here")
    plan.set_defaults(handler=_plan)

    importer = commands.add_parser("import", help="convert an Open-RMF building map or ROS map_server maps to agv-building/1")
    sources = importer.add_subparsers(dest="source", required=True, metavar="FORMAT")
    open_rmf = sources.add_parser("open-rmf", help="an Open-RMF .building.yaml")
    open_rmf.add_argument("file", type=Path, metavar="FILE", help="the .building.yaml file")
    open_rmf.add_argument(
        "--lift-stop", choices=("door", "cabin"), default="door", help="lift stops in front of each door (default) or inside the cabin"
    )
    ros_maps = sources.add_parser("ros-maps", help="a ros-maps/1 manifest naming one ROS map YAML per level")
    ros_maps.add_argument("file", type=Path, metavar="MANIFEST", help="the manifest (YAML or JSON; map paths relative to it)")
    for source in (open_rmf, ros_maps):
        source.add_argument("--out", type=Path, metavar="FILE", help="write the building here (default: stdout)")
        source.set_defaults(handler=_import)

    export_order = commands.add_parser("export", help="hand a planned mission on: a VDA 5050 order")
    formats = export_order.add_subparsers(dest="format", required=True, metavar="FORMAT")
    vda5050 = formats.add_parser("vda5050", help="a VDA 5050 2.1.0 order of a result written by `plan --out`")
    vda5050.add_argument("result", type=Path, metavar="RESULT", help="the result JSON (agv-planner plan --out)")
    vda5050.add_argument("--building", type=Path, metavar="FILE", help="the building it was planned in: its floor names become the mapIds")
    vda5050.add_argument("--order-id", default="order-1", help="the order's orderId (default order-1)")
    vda5050.add_argument("--manufacturer", default="agv-planner", help="the header's manufacturer")
    vda5050.add_argument("--serial-number", default="agv-1", help="the header's serialNumber")
    vda5050.add_argument("--out", type=Path, metavar="FILE", help="write the order here (default: stdout)")
    vda5050.set_defaults(handler=_export_vda5050)

    export = commands.add_parser("export-openapi", help="write the app's OpenAPI document")
    export.add_argument("--out", type=Path, default=DEFAULT_OPENAPI_PATH, help=f"output file (default {DEFAULT_OPENAPI_PATH})")
    export.set_defaults(handler=_export_openapi)

    bench = commands.add_parser("bench", help="run a benchmark and print its rows")
    bench.add_argument(
        "suite",
        choices=("core", "ocp", "buildings", "fastest", "tpcap", "service", "faults", "paper"),
        help="core: GVD and exit selection; ocp: floor solves; buildings: real maps, import to trajectories; "
        "faults: servers crashed, restarted, loaded and sent hostile bodies (needs PostgreSQL's server); "
        "fastest: the time estimate's ranking of exit plans against solved ones; tpcap: the 20 TPCAP parking cases "
        "(a time,x,y,heading CSV per planned case in --out); service: HTTP API; "
        "paper: the paper's tables, Monte Carlo, peer and figures",
    )
    bench.add_argument("--json", action="store_true", help="print the rows as JSON")
    bench.add_argument(
        "--quick",
        action="store_true",
        help="service: a shorter run (fewer jobs, 3 s of load); paper: 20 Monte Carlo samples; buildings: import, GVDs and exit selection without the trajectories",
    )
    bench.add_argument("--out", type=Path, help="paper, tpcap: output directory (default bench-out/paper, bench-out/tpcap)")
    bench.add_argument("--seed", type=int, default=0, help="paper: Monte Carlo and peer seed; ocp: the hard starts' seed (default 0)")
    bench.add_argument("--samples", type=int, help="paper: Monte Carlo samples (default 200, --quick 20)")
    bench.add_argument("--workers", type=int, help="paper, ocp --hard-starts: worker processes (default: CPU count)")
    bench.add_argument(
        "--hard-starts",
        type=int,
        default=0,
        metavar="N",
        help="ocp: also solve N random hard starts per scenario with every method (docs/benchmarks.md; default 0, none)",
    )
    bench.set_defaults(handler=_bench)
    return parser


# serve -----------------------------------------------------------------------------------------


def settings_from_args(args: argparse.Namespace) -> Any:
    """Settings from ``AGV_PLANNER_*`` variables, overridden by the flags given."""
    from service.settings import Settings

    overrides = {
        "host": args.host,
        "port": args.port,
        "db": args.db,
        "workers": args.workers,
        "dask_scheduler": args.dask_scheduler,
        "log_level": args.log_level,
    }
    try:
        return Settings(**{key: value for key, value in overrides.items() if value is not None})
    except ValidationError as error:
        raise CommandError(_validation_line("settings", error)) from error


def _serve(args: argparse.Namespace) -> int:
    import uvicorn

    from service.app import create_app

    settings = settings_from_args(args)
    _check_database_free(settings.db)
    logging.basicConfig(level=settings.log_level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    uvicorn.run(create_app(settings), host=settings.host, port=settings.port, log_level=settings.log_level)
    return 0


def _check_database_free(db: str | Path) -> None:
    """Refuse at once, in one line, when another server owns the (SQLite) database; PostgreSQL is shared.

    The app takes the database's lock in its lifespan (and keeps it); refused there, uvicorn
    printed a traceback. This probe takes and drops it first, so the usual case reads cleanly.
    """
    from service.store import DatabaseInUse, is_postgres_url, owned_database

    if is_postgres_url(db):
        return
    try:
        with owned_database(db):
            pass
    except DatabaseInUse as error:
        raise CommandError(str(error)) from error


# select-exits and plan -------------------------------------------------------------------------


def _load_inputs(building_path: Path, mission_path: Path | None) -> tuple[Any, Any]:
    """The scenario file and its mission (from ``--mission`` or the file)."""
    from planner_core import load_mission, load_scenario

    scenario = _read(building_path, load_scenario)
    mission = _read(mission_path, load_mission) if mission_path is not None else scenario.mission
    if mission is None:
        raise CommandError(f"{building_path}: mission: the file has none; give --mission FILE")
    return scenario, mission


def _read(path: Path, loader: Callable[[Path], Any]) -> Any:
    try:
        return loader(path)
    except OSError as error:
        raise CommandError(f"{path}: cannot read: {error.strerror or error}") from error
    except ValidationError as error:
        raise CommandError(_validation_line(str(path), error)) from error


def _validation_line(source: str, error: ValidationError) -> str:
    """The first validation problem as ``source: location: message``."""
    first = error.errors(include_url=False)[0]
    location = "".join(f"[{part}]" if isinstance(part, int) else f".{part}" for part in first.get("loc", ())).lstrip(".")
    more = f" (and {error.error_count() - 1} more)" if error.error_count() > 1 else ""
    return f"{source}: {location or 'document'}: {first.get('msg', 'invalid')}{more}"


# A refusal with reasons (every exit plan failed) lists at most this many, as the API's problem does all.
CLI_REASONS = 3


def _planner_line(source: Path, error: PlannerError) -> str:
    """``source: subject: message``, then why, for a refusal that carries reasons (each exit plan's)."""
    subject = f"{error.subject}: " if error.subject and error.subject not in str(error) else ""
    reasons = list(getattr(error, "reasons", None) or [])
    shown = "; ".join(reasons[:CLI_REASONS]) + (f"; and {len(reasons) - CLI_REASONS} more" if len(reasons) > CLI_REASONS else "")
    return f"{source}: {subject}{error}" + (f" ({shown})" if shown else "")


@contextmanager
def _planner_errors(building_path: Path, mission_path: Path | None) -> Iterator[None]:
    """Report a planner refusal as a :class:`CommandError` naming the file it came from.

    A refused mission is the ``--mission`` file's when one was given, else the building file's.
    """
    try:
        yield
    except InvalidMissionError as error:
        raise CommandError(_planner_line(mission_path or building_path, error)) from error
    except PlannerError as error:
        raise CommandError(_planner_line(building_path, error)) from error


def _import(args: argparse.Namespace) -> int:
    """Convert a map to agv-building/1: the document on stdout or in ``--out``, warnings on stderr."""
    from planner_core import MapImportError, Scenario, import_open_rmf_file, import_ros_maps_file

    try:
        if args.source == "open-rmf":
            imported = import_open_rmf_file(args.file, lift_stop=args.lift_stop)
        else:
            imported = import_ros_maps_file(args.file)
    except MapImportError as error:
        raise CommandError(str(error)) from error
    try:
        scenario = Scenario.model_validate(imported.document)
    except ValidationError as error:
        raise CommandError(_validation_line(f"{args.file} (imported)", error)) from error
    for warning in imported.warnings:
        print(f"agv-planner: warning: {args.file.name}: {warning}", file=sys.stderr)
    text = scenario.model_dump_json(indent=1, exclude_none=True) + "\n"
    if args.out is None:
        sys.stdout.write(text)
    else:
        args.out.write_text(text)
        floors = ", ".join(f"level {f.level} ({len(f.obstacles)} obstacles)" for f in scenario.floors)
        print(f"wrote {args.out}: {floors}; {len(scenario.connectors)} connectors, {len(scenario.places)} places", file=sys.stderr)
    return 0


def _export_vda5050(args: argparse.Namespace) -> int:
    """A result file as a VDA 5050 order: on stdout, or in ``--out``."""
    from planner_core import MissionResult, load_scenario, vda5050_order

    result = _read(args.result, lambda path: MissionResult.model_validate_json(path.read_text()))
    map_ids = None
    if args.building is not None:
        building = _read(args.building, load_scenario)
        names = {floor.level: floor.name for floor in building.floors}
        map_ids = [names.get(floor.level) or f"level-{floor.level}" for floor in result.floors]
    try:
        order = vda5050_order(
            result, order_id=args.order_id, manufacturer=args.manufacturer, serial_number=args.serial_number, map_ids=map_ids
        )
    except ValueError as error:
        raise CommandError(f"{args.result}: {error}") from error
    text = json.dumps(order, indent=1) + "\n"
    if args.out is None:
        sys.stdout.write(text)
    else:
        args.out.write_text(text)
    return 0


def _select_exits(args: argparse.Namespace) -> int:
    from planner_core import select_exits

    scenario, mission = _load_inputs(args.building, args.mission)
    with _planner_errors(args.building, args.mission):
        selection = select_exits(
            scenario.building(),
            mission,
            vehicle=scenario.vehicle,
            openness=scenario.openness,
            rule=args.rule,
            collision_model=args.collision_model,
        )
    body = selection.model_dump(mode="json", by_alias=True)
    if args.json:
        print(json.dumps(body, indent=2))
        return 0
    with _planner_errors(args.building, args.mission):
        resolved = mission.resolved(scenario)
    start, goal = resolved.start_pose, resolved.goal_pose
    rows = [
        {
            "case": option["case"],
            "start": f"L{start.level} ({start.x:g},{start.y:g})",
            "end": f"L{goal.level} ({goal.x:g},{goal.y:g})",
            "length [m]": f"{option['length_m']:.4f}",
            "openness": f"{option['openness']:.4f}",
            "exits": "(" + ", ".join(option["exits"]) + ")",
            "pareto": "*" if option["pareto_optimal"] else "",
            "chosen": "<=" if option["case"] == body["chosen"] else "",
        }
        for option in body["options"]
    ]
    print(format_table(rows))
    total = body["plans_total"]
    listed = "" if body["search"] == "enumeration" else " (label-setting search: only the Pareto front is listed)"
    print(f"{total:,} plans{listed}, Pareto front {body['pareto_front']}, chosen case {body['chosen']} by rule '{body['rule']}'")
    for plan in body.get("infeasible", []):
        print(f"infeasible ({', '.join(plan['exits'])}): {plan['reason']}")
    return 0


def _plan(args: argparse.Namespace) -> int:
    from planner_core import FloorResult, prepare_mission, solve_mission, undriveable_floors

    scenario, mission = _load_inputs(args.building, args.mission)
    with _planner_errors(args.building, args.mission):
        plan = prepare_mission(
            scenario.building(),
            mission,
            vehicle=scenario.vehicle,
            method=args.method,
            openness=scenario.openness,
            solver=SolverOptions(collision_model=args.collision_model),
        )
    print(f"exits {list(plan.exits)}, method {args.method}, {len(plan.floor_tasks)} floors to solve", file=sys.stderr)

    def report(floor: FloorResult, done: int, total: int) -> None:
        print(
            f"[{done}/{total}] level {floor.level}: {floor.status}, J* {_number(floor.j_star)} s, {floor.wall_time_s:.2f} s wall",
            file=sys.stderr,
        )

    result = solve_mission(plan, on_floor_done=report)
    rows = [
        {
            "level": floor.level,
            "J* [s]": _number(floor.j_star),
            "CPU time [s]": _number(floor.cpu_time_s),
            "iterations": "+".join(str(stage.iterations) for stage in floor.stages) or "-",
            "status": floor.status,
        }
        for floor in result.floors
    ]
    print(format_table(rows))
    print(f"total J* {_number(result.j_star_total)} s, CPU time {_number(result.cpu_time_s_total)} s")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result.model_dump(mode="json", by_alias=True), indent=1))
        print(f"result written to {args.out}", file=sys.stderr)
    reasons = undriveable_floors(result)
    if reasons is not None:
        print(f"agv-planner: the mission cannot be driven: {reasons}", file=sys.stderr)
        return 1
    return 0


def _number(value: Any) -> str:
    if isinstance(value, (int, float)) and math.isfinite(value):
        return f"{value:.2f}"
    return "-"


# export-openapi and bench ----------------------------------------------------------------------


def openapi_document() -> dict[str, Any]:
    """The app's OpenAPI document (no database or workers are started)."""
    from service.app import create_app
    from service.settings import Settings

    return create_app(Settings(workers=1)).openapi()


def openapi_text() -> str:
    """The OpenAPI document as the exported file holds it."""
    return json.dumps(openapi_document(), indent=2, sort_keys=True) + "\n"


def _export_openapi(args: argparse.Namespace) -> int:
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(openapi_text())
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


def _bench(args: argparse.Namespace) -> int:
    if args.suite == "paper":
        from planner_core.bench import run_paper_bench

        out = args.out or Path("bench-out/paper")
        report = run_paper_bench(out, quick=args.quick, seed=args.seed, samples=args.samples, workers=args.workers, progress=sys.stderr)
        print(json.dumps(report, indent=2) if args.json else (out / "paper.md").read_text())
        return 0
    if args.suite == "tpcap":
        from planner_core.bench import run_tpcap_bench, tpcap_table_rows

        rows = run_tpcap_bench(args.out or Path("bench-out/tpcap"))
        print(json.dumps(rows, indent=2) if args.json else format_table(tpcap_table_rows(rows)))
        return 0
    rows = _bench_rows(args.suite, quick=args.quick)
    if args.suite == "ocp":
        from planner_core.bench import benchmark_perturbed, summarise

        perturbed = benchmark_perturbed(OCP_SCENARIOS)
        report = {"floors": rows, "summary": summarise(rows), "perturbed": perturbed, "perturbed_summary": summarise(perturbed)}
        tables = [format_table(report[key]) for key in ("floors", "summary")]
        tables.append("perturbed starts (hierarchical):\n" + format_table(report["perturbed_summary"]))
        if args.hard_starts > 0:
            from planner_core.bench import benchmark_hard_starts

            workers = args.workers or os.cpu_count() or 1
            hard = benchmark_hard_starts(HARD_START_SCENARIOS, starts_per_scenario=args.hard_starts, seed=args.seed, workers=workers)
            report.update({"hard_starts": hard, "hard_starts_summary": summarise(hard)})
            title = f"hard starts ({args.hard_starts} per scenario, seed {args.seed}, {workers} workers):\n"
            tables.append(title + format_table(report["hard_starts_summary"]))
        print(json.dumps(report, indent=2) if args.json else "\n\n".join(tables))
        return 0
    print(json.dumps(rows, indent=2) if args.json else format_table(rows))
    return 0


SCENARIOS_DIR = Path(__file__).resolve().parent.parent / "scenarios"
OCP_SCENARIOS = [SCENARIOS_DIR / "scenario-1.json", SCENARIOS_DIR / "scenario-2.json"]
HARD_START_SCENARIOS = [
    SCENARIOS_DIR / f"{name}.json" for name in ("scenario-1", "scenario-2", "warehouse-one-floor", "hospital-upward", "tower-30")
]


def _bench_rows(suite: str, *, quick: bool) -> list[dict[str, Any]]:
    try:
        if suite == "core":
            from planner_core.bench import run_core_bench

            return run_core_bench()
        if suite == "ocp":
            from planner_core.bench import benchmark_floors

            return benchmark_floors(OCP_SCENARIOS)
        if suite == "buildings":
            from planner_core.bench import run_buildings_bench

            return run_buildings_bench(solve=not quick)
        if suite == "fastest":
            from planner_core.bench import run_fastest_bench

            return run_fastest_bench()
        if suite == "faults":
            from service.bench_faults import run_faults_bench

            return run_faults_bench(quick=quick)
    except ImportError as error:
        raise CommandError(f"bench {suite}: not available in this build ({error})") from error
    from service.bench import run_service_bench

    return run_service_bench(quick=quick)


def format_table(rows: list[dict[str, Any]]) -> str:
    """Rows of equal keys as an aligned text table."""
    if not rows:
        return "(no rows)"
    columns = list(dict.fromkeys(key for row in rows for key in row))
    cells = [[_cell(row.get(column)) for column in columns] for row in rows]
    widths = [max(len(column), *(len(line[i]) for line in cells)) for i, column in enumerate(columns)]
    lines = ["  ".join(column.ljust(width) for column, width in zip(columns, widths))]
    lines.append("  ".join("-" * width for width in widths))
    lines.extend("  ".join(cell.ljust(width) for cell, width in zip(line, widths)) for line in cells)
    return "\n".join(line.rstrip() for line in lines)


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


if __name__ == "__main__":
    sys.exit(main())
