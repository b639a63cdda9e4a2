"""Benchmark (not a test): CPU of two costs of the test suite (docs/testing.md,
"Cutting the suite's CPU").

    .venv/bin/python benchmarks/bench_suite.py imports [--root OTHER_CHECKOUT | --fork [--modules M1,M2]]
    .venv/bin/python benchmarks/bench_suite.py imports --commands [--root OTHER_CHECKOUT] [--rounds 3]
    .venv/bin/python benchmarks/bench_suite.py agreement [--speed 1.2]
    .venv/bin/python benchmarks/bench_suite.py derivation [--root OTHER_CHECKOUT]
    .venv/bin/python benchmarks/bench_suite.py notebooks [--root OTHER_CHECKOUT] [--only 02_tracking,...]
    .venv/bin/python benchmarks/bench_suite.py durations REPORT

``imports``: every module of the package imported alone in a fresh
interpreter, as tests/test_layers.py does; prints the total CPU of those
interpreters (user + sys, from getrusage of the children) for this checkout
and, with --root, for another one timed in the same run, and their ratio.
``agreement``: tests/test_roa.py's batch-vs-Drake agreement case at --speed
(15 x 15 grid, 2 s horizon) with the Drake runs in this process (jobs=1)
and on a 2-worker local Dask cluster (jobs=2); prints the CPU of each, this
process and its children included, and their ratio. ``imports --commands``: the
CPU of one fresh interpreter per command of the ``bikebot`` command, run
on a bad input that it refuses (exit 2) after importing what it runs on
(tests/test_cli_exit_status.py's BAD lines; so its imports, no
simulation), and of what a Dask worker imports before its first sweep item
(distributed and the task's module), each marked * where it imported
matplotlib.pyplot; with --root the same for another
checkout, the two interleaved over --rounds rounds, and the ratio per line
and in total. ``imports --fork``:
the same imports as fresh interpreters and as the children of the
import server test_layers tried and dropped (benchmarks/import_server.py), two interleaved rounds each, and
the ratio.
``derivation``: tests/test_whipple.py's regeneration of the Whipple
equations (``whipple_derivation.derive()`` then ``generate()``, sympy) in a
fresh interpreter, for this checkout and, with --root, another one timed
in the same run: the CPU of each step, whether the text equals that
checkout's whipple_generated.py byte for byte, and the ratio.
``notebooks``: each notebook as tests/test_notebooks.py runs it
(BIKEBOT_NOTEBOOK_QUICK=1, a python3 kernel through nbclient), and a
notebook of its import statements only (a kernel's start and the imports,
no work): the CPU of each (this process and the kernel), the rest being
the notebook's own work; with --root the same for another checkout, in
the same run.
``durations``: writes tests/durations.json (seconds per test) from the
report of ``pytest -n 2 --dist loadgroup --durations=0``; tests/conftest.py
hands xdist's work out longest first by it (not a benchmark: a tool of the
same passage).
Asserts nothing; on a loaded machine compare the ratios, not the seconds.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime + _children_cpu()


def _modules(root: Path) -> list[str]:
    code = (
        "import pkgutil, bikebot_drake\n"
        "print('\\n'.join(m.name for m in pkgutil.walk_packages(bikebot_drake.__path__, 'bikebot_drake.')"
        " if not m.name.endswith('.__main__')))"
    )
    env = dict(os.environ, PYTHONPATH=str(root))
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=root, capture_output=True, text=True)
    return ["bikebot_drake"] + sorted(out.stdout.split())


def imports_cpu(root: Path, fork: bool = False, only: list[str] | None = None) -> tuple[int, float]:
    """(number of modules, CPU s) of importing each module of ``root`` alone:
    one fresh interpreter per module, or with ``fork`` one child per module
    of this checkout's import server (benchmarks/import_server.py, which
    tests/test_layers.py tried and dropped), the server's start included."""
    env = dict(os.environ, PYTHONPATH=str(root), MPLBACKEND="Agg")
    mods = only or _modules(root)
    c0 = _children_cpu()
    if fork:
        code = (ROOT / "benchmarks" / "import_server.py").read_text()
        server = subprocess.Popen(
            [sys.executable, "-c", code],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=env,
            cwd=root,
            text=True,
        )
        assert json.loads(server.stdout.readline()) == {"ready": []}
        for m in mods:
            server.stdin.write(m + "\n")
            server.stdin.flush()
            assert json.loads(server.stdout.readline())["returncode"] == 0, m
        server.stdin.close()
        server.wait()
    else:
        for m in mods:
            subprocess.run([sys.executable, "-c", f"import {m}"], env=env, cwd=root, check=True)
    return len(mods), _children_cpu() - c0


_DERIVATION = """
import time
t0 = time.process_time()
from bikebot_drake.plant import whipple_derivation as w
w.derive()
t1 = time.process_time()
text = w.generate()
t2 = time.process_time()
print(t1 - t0, t2 - t1, text == w.GENERATED.read_text())
"""


#: One refused input per command (exit 2 after its imports), as
#: tests/test_cli_exit_status.py's BAD table; "dask worker" is what a
#: LocalCluster worker imports before a campaign's first item.
COMMAND_LINES = {
    "params": ["params", "--json", "/proc/no-such-dir/p.json"],
    "gains": ["gains", "--speed", "-1"],
    "linearize": ["linearize", "--speed", "2", "--period", "abc"],
    "eigs": ["eigs", "--speeds", "abc", "--quiet"],
    "orbit-feasibility": ["orbit-feasibility", "--b", "-1"],
    "roa": ["roa", "--grid", "2"],
    "study": ["study", "--seeds", "0"],
    "compare": ["compare", "--speed", "-1"],
    "diagram": ["diagram", "--format", "bmp"],
    "simulate": ["simulate", "--speed", "-1"],
    "open-loop": ["open-loop", "--duration", "-1"],
    "animate": ["animate", "--speed", "-1"],
    "campaign": ["campaign", "--fault", "delay", "--values", "fast"],
    "handover": ["handover", "--pivots-deg", "abc"],
}
DASK_WORKER = "import distributed, bikebot_drake.scenarios.campaign"
#: `python -m bikebot_drake.cli ARGS`, and at the interpreter's exit one
#: line on stderr saying whether matplotlib.pyplot had been imported.
_COMMAND = (
    "import atexit, runpy, sys; "
    "atexit.register(lambda: sys.stderr.write('\\npyplot %s\\n' % ('matplotlib.pyplot' in sys.modules))); "
    "sys.argv[0] = 'bikebot'; runpy.run_module('bikebot_drake.cli', run_name='__main__')"
)


def command_imports_cpu(root: Path, name: str) -> tuple[float, bool]:
    """(CPU s, whether matplotlib.pyplot was imported) of one fresh
    interpreter: ``bikebot`` on COMMAND_LINES[name] (refused, exit 2) or,
    for "dask worker", DASK_WORKER."""
    env = dict(os.environ, PYTHONPATH=str(root), MPLBACKEND="Agg")
    if name == "dask worker":
        cmd = [
            sys.executable,
            "-c",
            DASK_WORKER + "; import sys; print('pyplot', 'matplotlib.pyplot' in sys.modules)",
        ]
    else:
        cmd = [sys.executable, "-c", _COMMAND, *COMMAND_LINES[name]]
    c0 = _children_cpu()
    out = subprocess.run(cmd, env=env, cwd=root, capture_output=True, text=True)
    if out.returncode != (0 if name == "dask worker" else 2):
        raise SystemExit(f"{name} in {root}: exit {out.returncode}: {out.stderr.strip()[-300:]}")
    return _children_cpu() - c0, "pyplot True" in out.stdout + out.stderr


def _notebook_cpu(root: Path, path: Path, imports_only: bool) -> float:
    """CPU s (this process and the kernel) of executing ``path`` as
    tests/test_notebooks.py does, or only its import statements."""
    import ast
    import tempfile

    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(path, as_version=4)
    if imports_only:
        lines = [
            ast.unparse(node)
            for cell in nb.cells
            if cell.cell_type == "code"
            for node in ast.parse(cell.source).body
            if isinstance(node, ast.Import | ast.ImportFrom)
        ]
        nb.cells = [nbformat.v4.new_code_cell("\n".join(lines))]
    with tempfile.TemporaryDirectory() as tmp:
        env = {"BIKEBOT_NOTEBOOK_QUICK": "1", "BIKEBOT_NOTEBOOK_OUT": tmp, "MPLBACKEND": "Agg"}
        env["PYTHONPATH"] = str(root)
        old = {k: os.environ.get(k) for k in env}
        os.environ.update(env)
        try:
            c0 = _cpu()
            NotebookClient(
                nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": tmp}}
            ).execute()
            return _cpu() - c0
        finally:
            for k, v in old.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v


def derivation_cpu(root: Path) -> tuple[float, float, bool]:
    """(derive CPU s, generate CPU s, byte-identical) of ``root``'s derivation."""
    env = dict(os.environ, PYTHONPATH=str(root))
    out = subprocess.run(
        [sys.executable, "-c", _DERIVATION], env=env, cwd=root, capture_output=True, text=True, check=True
    )
    derive, generate, same = out.stdout.split()
    return float(derive), float(generate), same == "True"


def durations(report: Path, out: Path, floor: float = 0.2) -> dict[str, float]:
    """tests/durations.json from a pytest ``--durations=0`` report: seconds per
    test (setup + call + teardown, a group's module fixture in its first test),
    the tests of at least ``floor`` s. tests/conftest.py orders xdist's work by it."""
    total: dict[str, float] = {}
    for line in report.read_text().splitlines():
        parts = line.strip().split(None, 2)  # a test id may hold spaces (parametrize ids of messages)
        if len(parts) == 3 and parts[0].endswith("s") and parts[1] in ("setup", "call", "teardown"):
            try:
                sec = float(parts[0][:-1])
            except ValueError:
                continue
            nodeid = parts[2].split("@", 1)[0]
            total[nodeid] = total.get(nodeid, 0.0) + sec
    kept = {k: round(v, 2) for k, v in sorted(total.items(), key=lambda kv: -kv[1]) if v >= floor}
    out.write_text(json.dumps(kept, indent=0) + "\n")
    return kept


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=("imports", "agreement", "derivation", "durations", "notebooks"))
    ap.add_argument("report", nargs="?", type=Path, help="durations: a pytest --durations=0 report")
    ap.add_argument("--root", type=Path, help="imports, derivation: another checkout to time in the same run")
    ap.add_argument(
        "--fork",
        action="store_true",
        help="imports: fresh interpreters against benchmarks/import_server.py's forks",
    )
    ap.add_argument("--modules", help="imports --fork: these modules (comma list) instead of all")
    ap.add_argument("--commands", action="store_true", help="imports: each command's imports (see above)")
    ap.add_argument("--rounds", type=int, default=3, help="imports --commands: interleaved rounds")
    ap.add_argument("--speed", type=float, default=1.2, help="agreement: m/s (0 for the gyro at standstill)")
    ap.add_argument("--only", help="notebooks: these notebooks (comma list of names, e.g. 02_tracking)")
    args = ap.parse_args(argv)
    if args.what == "durations":
        if args.report is None:
            ap.error("durations: give the --durations=0 report")
        kept = durations(args.report, ROOT / "tests" / "durations.json")
        print(f"tests/durations.json: {len(kept)} tests, {sum(kept.values()):.1f} s")
        return
    if args.what == "imports" and args.fork:
        # alternate the two ways, twice, so that the machine's load falls on both alike
        cpu = {False: 0.0, True: 0.0}
        for fork in (False, True, True, False):
            n, c = imports_cpu(ROOT, fork=fork, only=args.modules.split(",") if args.modules else None)
            cpu[fork] += c / 2
        print(f"{ROOT}: {n} modules imported alone, mean of 2 interleaved rounds each:")
        print(f"  one fresh interpreter per module: {cpu[False]:.1f} s CPU ({cpu[False] / n:.2f} s each)")
        fork = cpu[True]
        print(f"  one import server, a forked child per module: {fork:.1f} s CPU ({fork / n:.2f} s each)")
        print(f"ratio fork / fresh: {cpu[True] / cpu[False]:.2f}")
        return
    if args.what == "imports" and args.commands:
        roots = [ROOT] + ([args.root.resolve()] if args.root is not None else [])
        names = [*COMMAND_LINES, "dask worker"]
        cpu = {(r, n): 0.0 for r in roots for n in names}
        pyplot = {}
        for k in range(args.rounds):  # interleaved: the load falls on both alike
            for n in names:
                for r in roots if k % 2 == 0 else roots[::-1]:
                    c, pyplot[r, n] = command_imports_cpu(r, n)
                    cpu[r, n] += c / args.rounds
        print(
            f"CPU s per fresh interpreter, mean of {args.rounds} interleaved rounds "
            "(* matplotlib.pyplot imported): " + " | ".join(map(str, roots))
        )
        for n in names:
            line = " ".join(f"{cpu[r, n]:6.2f}{'*' if pyplot[r, n] else ' '}" for r in roots)
            ratio = f"  ratio {cpu[roots[0], n] / cpu[roots[1], n]:.2f}" if len(roots) == 2 else ""
            print(f"  {n:18s} {line}{ratio}")
        tot = [sum(cpu[r, n] for n in names) for r in roots]
        ratio = f"  ratio {tot[0] / tot[1]:.2f}" if len(roots) == 2 else ""
        print(f"  {'total':18s} " + " ".join(f"{t:6.2f} " for t in tot) + ratio)
        return
    if args.what == "imports":
        n, here = imports_cpu(ROOT)
        print(f"{ROOT}: {n} modules imported alone, {here:.1f} s CPU ({here / n:.2f} s each)")
        if args.root is not None:
            n2, there = imports_cpu(args.root.resolve())
            print(f"{args.root}: {n2} modules imported alone, {there:.1f} s CPU ({there / n2:.2f} s each)")
            print(f"ratio here / there: {here / there:.2f}")
        return
    if args.what == "notebooks":
        roots = [ROOT] + ([args.root.resolve()] if args.root is not None else [])
        total = {(r, k): 0.0 for r in roots for k in (True, False)}
        only = None if args.only is None else {n.strip().removesuffix(".ipynb") for n in args.only.split(",")}
        for path in sorted((ROOT / "notebooks").glob("*.ipynb")):
            if only is not None and path.stem not in only:
                continue
            for r in roots:
                start = _notebook_cpu(r, r / "notebooks" / path.name, imports_only=True)
                whole = _notebook_cpu(r, r / "notebooks" / path.name, imports_only=False)
                total[r, True] += start
                total[r, False] += whole
                print(f"{r}: {path.name}: kernel + imports {start:.1f} s, whole {whole:.1f} s CPU")
        for r in roots:
            st, wh = total[r, True], total[r, False]
            print(
                f"{r}: {'all six' if only is None else ', '.join(sorted(only))}: "
                f"kernel + imports {st:.1f} s of {wh:.1f} s CPU ({st / wh:.0%}); "
                f"own work {wh - st:.1f} s"
            )
        return
    if args.what == "derivation":
        totals = []
        for root in [ROOT] + ([args.root.resolve()] if args.root is not None else []):
            d, g, same = derivation_cpu(root)
            totals.append(d + g)
            print(
                f"{root}: derive {d:.1f} s + generate {g:.1f} s = {d + g:.1f} s CPU; "
                f"byte-identical to its whipple_generated.py: {same}"
            )
        if len(totals) == 2:
            print(f"ratio here / there: {totals[0] / totals[1]:.2f}")
        return
    from bikebot_drake.analysis import roa

    cfg = roa.RoaConfig(
        speed=args.speed, controller="gyro" if args.speed == 0 else "eic", grid=15, horizon=2.0
    )
    cpu = {}
    for jobs in (1, 2):
        c0, w0 = _cpu(), time.perf_counter()
        a = roa.agreement(cfg, cfg.grid**2, jobs=jobs)
        cpu[jobs] = _cpu() - c0
        wall = time.perf_counter() - w0
        print(f"jobs={jobs}: {a['agree']}/{a['n']} alike, {cpu[jobs]:.1f} s CPU, {wall:.1f} s wall")
    print(f"ratio jobs=2 / jobs=1: {cpu[2] / cpu[1]:.2f}")


if __name__ == "__main__":
    main()
