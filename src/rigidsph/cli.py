"""Command line ``rigidsph``.

::

    rigidsph run CASE [--out DIR] [--overwrite | --resume-if-exists] [--set KEY=VALUE ...]
                 [--threads N] [--quiet]
    rigidsph resume DIR [--set time.end=...] [--threads N] [--quiet]
    rigidsph plot DIR
    rigidsph cases
    rigidsph new CASE [FILE] [--force]
    rigidsph info CASE [--set KEY=VALUE ...] [--threads N]
    rigidsph schema [PATH] [--markdown]

CASE is a path to a TOML case file or the name of a bundled case (``rigidsph cases`` lists them).
Exit status: 0 success, 2 bad input (case file, override or argument), 1 the run failed
(``SimulationError``), 130 interrupted.

The solver and plotting modules are imported inside the commands that need them, so ``--help``,
``cases`` and ``info`` start quickly.
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import sys
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from importlib import resources
from pathlib import Path
from typing import Any

from rigidsph.estimates import (  # noqa: F401  (also the names tests read as cli.X)
    BYTES_PER_PARTICLE,
    THROUGHPUT_BY_SIZE,
    THROUGHPUT_SOURCE,
    assumed_throughput,
    available_threads,
    case_info,
)
from rigidsph.io.errors import CaseError, CaseWarning, SimulationError
from rigidsph.io.runfolder import RunFolderError
from rigidsph.parallel import is_root
from rigidsph.solver.threadpool import POLICIES as WAIT_POLICIES

EXIT_OK = 0
EXIT_RUNTIME = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


class UsageError(Exception):
    """Bad command-line argument (exit status 2)."""


# --------------------------------------------------------------------------------------------------
# bundled cases
# --------------------------------------------------------------------------------------------------
def _cases_dir():
    return resources.files("rigidsph") / "cases"


def bundled_cases() -> list[str]:
    """Names of the bundled cases (``src/rigidsph/cases/*.toml``), sorted."""
    try:
        entries = list(_cases_dir().iterdir())
    except (FileNotFoundError, NotADirectoryError):
        return []
    return sorted(e.name[:-5] for e in entries if e.name.endswith(".toml") and e.is_file())


@contextmanager
def case_path(spec: str) -> Iterator[Path]:
    """Path of CASE: an existing file, else a bundled case of that name (``.toml`` optional)."""
    p = Path(spec)
    if p.is_file():
        yield p
        return
    if p.is_dir():
        raise UsageError(f"{spec} is a folder, not a case file")
    name = p.name[:-5] if p.name.endswith(".toml") else p.name
    names = bundled_cases()
    if name in names and (len(p.parts) == 1):
        with resources.as_file(_cases_dir() / f"{name}.toml") as path:
            yield Path(path)
        return
    near = difflib.get_close_matches(name, names, n=1)
    hint = f"; did you mean {near[0]!r}?" if near else ""
    listing = f" (bundled cases: {', '.join(names)})" if names else ""
    raise UsageError(f"no such case file or bundled case: {spec!r}{hint}{listing}")


# --------------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------------
def _parse_sets(items: Sequence[str] | None) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise UsageError(f"--set expects KEY=VALUE (e.g. resolution.dx=2.5e-4), got {item!r}")
        out[key] = value.strip()
    return out


def _seconds(text: str) -> float:
    """``--progress-every``: a number of seconds > 0 (argparse type)."""
    from rigidsph.solver.progress import progress_every

    try:
        return progress_every(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a number of seconds > 0, got {text!r}"
        ) from None


def _check_threads(n: int | None, wait: str | None = None) -> int | None:
    """Validate ``--threads`` and set the threads' wait policy (``--wait``, solver.threadpool)
    before Numba starts them."""
    from rigidsph.solver import threadpool

    threadpool.start(wait, threads=n, set_threads=False)
    if n is None:
        return None
    import numba

    top = int(numba.config.NUMBA_NUM_THREADS)
    if not 1 <= n <= top:
        raise UsageError(f"--threads must be between 1 and {top} (NUMBA_NUM_THREADS), got {n}")
    numba.set_num_threads(n)
    return n


def _load_case(spec: str, sets: dict[str, str]):
    from rigidsph.io.case import Case

    with case_path(spec) as path:
        return Case.from_toml(path, overrides=sets)


def _print_warnings(case: Any) -> None:
    for w in getattr(case, "warnings", []) or []:
        print(f"warning: {w}", file=sys.stderr)


def _fmt_count(n: float) -> str:
    return f"{int(round(n)):,}"


def _fmt_bytes(n: float) -> str:
    for unit, size in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{int(n)} B"


def _fmt_rate(r: float) -> str:
    return f"{r:.3g}".replace("e+0", "e").replace("e+", "e")


def _fmt_duration(s: float) -> str:
    if s < 120:
        return f"{s:.3g} s"
    if s < 7200:
        return f"{s / 60:.3g} min"
    if s < 172800:
        return f"{s / 3600:.3g} h"
    return f"{s / 86400:.3g} days"


# --------------------------------------------------------------------------------------------------
# commands
# --------------------------------------------------------------------------------------------------
def _interrupt_types(module: Any) -> tuple[type[BaseException], ...]:
    """KeyboardInterrupt plus the solver's own ``Interrupted`` (raised after it checkpoints)."""
    extra = getattr(module, "Interrupted", None)
    if isinstance(extra, type) and issubclass(extra, BaseException):
        return (KeyboardInterrupt, extra)
    return (KeyboardInterrupt,)


def _interrupted(out_dir: Path) -> int:
    msg = "interrupted"
    if (out_dir / "checkpoint.h5").exists():
        msg += f"; continue with: rigidsph resume {out_dir}"
    if is_root():  # over several MPI ranks, once
        print(msg, file=sys.stderr)
    return EXIT_INTERRUPTED


def cmd_run(args: argparse.Namespace) -> int:
    sets = _parse_sets(args.set)
    case = _load_case(args.case, sets)
    _print_warnings(case)
    threads = _check_threads(args.threads, args.wait)
    out_dir = Path(args.out) if args.out else Path("runs") / case.name
    runs = importlib.import_module("rigidsph.solver.runs")  # via sys.modules

    if not args.quiet and is_root():  # over several MPI ranks: rank 0 says it
        print(f"running case {case.name!r} -> {out_dir}")
    try:
        runs.run_case(
            case,
            out_dir,
            threads=threads,
            quiet=args.quiet,
            progress_every=args.progress_every,
            overwrite=args.overwrite,
            resume_if_exists=args.resume_if_exists,
        )
    except _interrupt_types(runs):
        return _interrupted(out_dir)
    if not args.quiet and is_root():
        print(f"results in {out_dir}")
    return EXIT_OK


def cmd_resume(args: argparse.Namespace) -> int:
    out_dir = Path(args.dir)
    if not out_dir.is_dir():
        raise UsageError(f"no such run folder: {args.dir}")
    sets = _parse_sets(args.set)
    threads = _check_threads(args.threads, args.wait)
    runs = importlib.import_module("rigidsph.solver.runs")  # via sys.modules

    if not args.quiet and is_root():
        print(f"resuming run in {out_dir}")
    try:
        runs.resume_run(
            out_dir,
            threads=threads,
            quiet=args.quiet,
            overrides=sets,
            progress_every=args.progress_every,
        )
    except _interrupt_types(runs):
        return _interrupted(out_dir)
    if not args.quiet and is_root():
        print(f"results in {out_dir}")
    return EXIT_OK


def cmd_plot(args: argparse.Namespace) -> int:
    out_dir = Path(args.dir)
    if not out_dir.is_dir():
        raise UsageError(f"no such run folder: {args.dir}")
    from rigidsph.io.plots import plot_run

    try:
        figures = plot_run(out_dir)  # written to out_dir/plots/
    except FileNotFoundError as exc:
        raise UsageError(str(exc)) from None
    for name in figures:
        print(out_dir / "plots" / name)
    return EXIT_OK


def cmd_cases(args: argparse.Namespace) -> int:
    import tomllib

    names = bundled_cases()
    if not names:
        print("no bundled cases")
        return EXIT_OK
    width = max(len(n) for n in names)
    for name in names:
        try:
            data = tomllib.loads((_cases_dir() / f"{name}.toml").read_text(encoding="utf-8"))
            sec = data.get("case", {})
            desc = sec.get("description", "") if isinstance(sec, dict) else ""
            desc = " ".join(str(desc).split())
        except (tomllib.TOMLDecodeError, UnicodeDecodeError, OSError) as exc:
            desc = f"(unreadable: {exc})"
        print(f"{name:<{width}}  {desc}".rstrip())
    return EXIT_OK


def _named(text: str, old: str, new: str) -> str:
    """``text`` (a case file) with ``name = "old"`` of its ``[case]`` section set to ``new``,
    the rest (comments included) as it was; unchanged where there is no such line."""
    import re

    m = re.search(r"(?ms)^\[case\][^\n]*\n(.*?)(?=^\[)", text + "\n[")
    if m is None:
        return text
    body = m.group(1)
    line = re.compile(rf"(?m)^(name\s*=\s*)([\"']){re.escape(old)}\2")
    if not line.search(body):
        return text
    body = line.sub(lambda g: f'{g.group(1)}"{new}"', body, count=1)
    return text[: m.start(1)] + body + text[m.end(1) :]


def cmd_new(args: argparse.Namespace) -> int:
    """Copy a bundled case (or a case file) to FILE as it is, comments included; the copy's
    ``case.name`` becomes FILE's stem, so that it runs into runs/<stem>."""
    import re

    from rigidsph.io.schema.model import CASE_NAME_PATTERN

    with case_path(args.case) as src:
        text = src.read_text(encoding="utf-8")
        bundled = not Path(args.case).is_file()
    name = src.stem
    dest = Path(args.file) if args.file else Path(f"{name}.toml")
    if dest.is_dir():
        dest = dest / f"{name}.toml"
    if dest.exists() and not args.force:
        raise UsageError(f"{dest} exists: --force overwrites it, or choose another file name")
    if not dest.parent.is_dir():
        raise UsageError(f"no such folder: {dest.parent}")
    renamed = dest.stem != name and re.fullmatch(CASE_NAME_PATTERN, dest.stem) is not None
    if renamed:
        text = _named(text, name, dest.stem)
    dest.write_text(text, encoding="utf-8")
    what = f"bundled case {name!r}" if bundled else str(src)
    print(
        f"wrote {dest}: a copy of {what}"
        + (f", named {dest.stem!r} (runs into runs/{dest.stem})" if renamed else "")
    )
    print(f"edit it, then: rigidsph run {dest}")
    return EXIT_OK


def cmd_info(args: argparse.Namespace) -> int:
    case = _load_case(args.case, _parse_sets(args.set))
    _print_warnings(case)
    r = case.resolved
    info = case_info(case, args.threads)
    dom = r["domain"]
    ext = [u - lo for lo, u in zip(dom["lower"], dom["upper"], strict=True)]
    dx = r["resolution"]["dx"]
    per = [a for a, p in zip("xyz", dom["periodic"], strict=False) if p]
    lines = [
        (
            "case",
            f"{case.name}" + (f" - {r['case']['description']}" if r["case"]["description"] else ""),
        ),
        ("source", str(case.source) if case.source else "-"),
        (
            "domain",
            " x ".join(f"{e:g}" for e in ext)
            + f" m; walls: {' '.join(dom['walls']) or 'none'}; periodic: {' '.join(per) or 'none'}",
        ),
    ]
    from rigidsph.io.case import shape_properties

    for k, c in enumerate(r.get("curves") or []):
        lines.append((f"curve {k}", f"{c['type']}, fluid {c['fluid_side']}"))
    for k, sf in enumerate(r.get("surfaces") or []):
        size = f", radius {sf['radius']:g} m = {sf['radius'] / dx:.3g} dx" if "radius" in sf else ""
        where = f" along {sf['axis']}" if "axis" in sf else ""
        lines.append((f"surface {k}", f"{sf['type']}{where}, fluid {sf['fluid_side']}{size}"))
    for b in r["bodies"]:
        w = shape_properties(b)["min_width"]
        lines.append(
            (f"body {b['name']}", f"{b['shape']}, {b['motion']}, {w:g} m wide = {w / dx:.3g} dx")
        )
    pc = info["particles"]
    from rigidsph.solver.boundary import BOUNDARIES

    bnd = BOUNDARIES[r["numerics"]["boundary"]].particle_label
    lines += [
        (
            "particles",
            f"fluid ~ {_fmt_count(pc['fluid'])}, {bnd} ~ {_fmt_count(pc['boundary'])}, "
            f"total ~ {_fmt_count(pc['total'])}",
        ),
        ("dx, h", f"{dx:g} m, {info['h']:.4g} m ({r['resolution']['h_factor']:g} dx)"),
        (
            "flow speed",
            f"U ~ {info['flow_speed']:.3g} m/s ({info['flow_speed_origin']}); "
            + (
                f"c/U = {r['fluid']['sound_speed'] / info['flow_speed']:.3g}"
                if info["flow_speed"] > 0
                else "c/U = inf"
            ),
        ),
        (
            "time step",
            f"{info['dt']:.4g} s"
            + (
                " (fixed)"
                if r["time"]["dt"] > 0
                else f" (automatic, cfl {r['time']['cfl']:g}, {info['dt_limit']} limit)"
            ),
        ),
        ("steps", f"{_fmt_count(info['steps'])} to t = {r['time']['end']:g} s"),
        (
            "memory",
            f"~ {_fmt_bytes(info['memory_bytes'])} "
            f"({round(info['bytes_per_particle'] / 1024, 1):g} KB/particle)",
        ),
        (
            "wall time",
            f"~ {_fmt_duration(info['wall_time_s'])} on {info['threads']} thread(s)",
        ),
        (
            "throughput",
            f"assumes {_fmt_rate(info['rate_per_thread'])} particle-steps/s per thread at this "
            f"size ({info['rate_source']})",
        ),
    ]
    width = max(len(k) for k, _ in lines)
    for k, v in lines:
        print(f"{k:<{width}}  {v}")
    return EXIT_OK


def cmd_schema(args: argparse.Namespace) -> int:
    """The JSON Schema of case files, or (--markdown) the key tables of docs/cases.md."""
    from rigidsph.io.schema import export as schema_export

    try:
        return schema_export.run(args)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


# --------------------------------------------------------------------------------------------------
# parser and entry point
# --------------------------------------------------------------------------------------------------
class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse prints usage and exits 2; keep that, no traceback
        self.print_usage(sys.stderr)
        print(f"error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="rigidsph",
        description="Rigid bodies settling in viscous fluid by consistent weakly compressible SPH "
        "(Hashemi, Fatehi & Manzari 2012).",
        epilog="exit status: 0 ok, 1 run failed, 2 bad input, 130 interrupted",
    )
    try:
        from importlib.metadata import version

        ver = version("rigidsph")
    except Exception:  # noqa: BLE001 - metadata missing in odd installs
        ver = "unknown"
    p.add_argument("--version", action="version", version=f"rigidsph {ver}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    def add_set(sp):
        sp.add_argument(
            "--set",
            action="append",
            metavar="KEY=VALUE",
            default=[],
            help="override a case key, e.g. --set resolution.dx=2.5e-4 --set bodies.disk.density=1100 "
            "(values parsed as TOML; repeatable)",
        )

    def add_threads(sp, what="number of Numba threads"):
        sp.add_argument("--threads", type=int, metavar="N", help=what)

    def add_progress(sp):
        sp.add_argument(
            "--progress-every",
            type=_seconds,
            metavar="SECONDS",
            help="when stderr is not a terminal (a batch job's log), print a plain progress "
            "line every SECONDS (default 30; env RIGIDSPH_PROGRESS_EVERY) instead of a bar",
        )

    def add_wait(sp):
        sp.add_argument(
            "--wait",
            choices=WAIT_POLICIES,
            help="how idle threads wait between parallel loops: spin (fastest on free cores), "
            "sleep (kind to other programs) or auto (default: spin while the cores are free; "
            "env RIGIDSPH_WAIT)",
        )

    sp = sub.add_parser("run", help="run a case", description="Run a case file or bundled case.")
    sp.add_argument("case", metavar="CASE", help="case file (TOML) or bundled case name")
    sp.add_argument("--out", metavar="DIR", help="output folder (default runs/<case name>)")
    folder = sp.add_mutually_exclusive_group()
    folder.add_argument(
        "--overwrite",
        action="store_true",
        help="clear the output folder first if it holds an earlier run (a run refuses a "
        "folder that is not empty without this or --resume-if-exists)",
    )
    folder.add_argument(
        "--resume-if-exists",
        action="store_true",
        help="continue the run in the output folder from its checkpoint if it has one, else "
        "start (for batch jobs that are requeued with the same command)",
    )
    add_set(sp)
    add_threads(sp)
    add_wait(sp)
    add_progress(sp)
    sp.add_argument("--quiet", action="store_true", help="no progress output")
    sp.set_defaults(func=cmd_run)

    sp = sub.add_parser("resume", help="continue a run from its last checkpoint")
    sp.add_argument("dir", metavar="DIR", help="run folder")
    add_set(sp)
    add_threads(sp)
    add_wait(sp)
    add_progress(sp)
    sp.add_argument("--quiet", action="store_true", help="no progress output")
    sp.set_defaults(func=cmd_resume)

    sp = sub.add_parser("plot", help="(re)draw the plots of a run folder")
    sp.add_argument("dir", metavar="DIR", help="run folder")
    sp.set_defaults(func=cmd_plot)

    sp = sub.add_parser("cases", help="list the bundled cases")
    sp.set_defaults(func=cmd_cases)

    sp = sub.add_parser(
        "new",
        help="copy a bundled case to a file of your own, to start a case from",
        description="Copy a bundled case (rigidsph cases lists them) or a case file to FILE, "
        "comments included; the copy's case.name becomes FILE's stem.",
    )
    sp.add_argument("case", metavar="CASE", help="bundled case name (or a case file)")
    sp.add_argument("file", metavar="FILE", nargs="?", help="where to write it (default CASE.toml)")
    sp.add_argument("--force", action="store_true", help="overwrite FILE if it exists")
    sp.set_defaults(func=cmd_new)

    sp = sub.add_parser("info", help="validate a case and print size/time estimates")
    sp.add_argument("case", metavar="CASE", help="case file (TOML) or bundled case name")
    add_set(sp)
    add_threads(sp, "threads assumed for the wall-time estimate (default: available cores)")
    sp.set_defaults(func=cmd_info)

    from rigidsph.io.schema.export import add_arguments as add_schema_arguments

    sp = sub.add_parser(
        "schema",
        help="write the JSON Schema of case files (for editors), or the key tables of the docs",
        description="Write the JSON Schema of case files (rigidsph/data/case.schema.json is "
        "this), or with --markdown the key tables of docs/cases.md; both come from "
        "rigidsph/io/schema/.",
    )
    add_schema_arguments(sp)
    sp.set_defaults(func=cmd_schema)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help / --version (0) or a usage error (2)
        code = exc.code
        return code if isinstance(code, int) else (EXIT_OK if code is None else EXIT_BAD_INPUT)
    try:
        with warnings.catch_warnings():
            # a case's warnings are printed once by the commands (_print_warnings), not
            # again by the warnings module when the run emits them (CaseWarning)
            warnings.simplefilter("ignore", CaseWarning)
            return int(args.func(args))
    except (CaseError, UsageError, RunFolderError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SimulationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_RUNTIME
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_RUNTIME


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
