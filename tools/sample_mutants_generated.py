"""A sampled mutation score of whipple_generated.mass_forcing.

mutmut copies a mutated function whole for each of its mutants; for
``mass_forcing`` (about 690 statements, some 3000 mutants) the generation
alone did not end in 8 minutes on the loaded machine, so mutmut's rows
score the module's other functions only (docs/testing.md). This draws
``--count`` mutants of ``mass_forcing`` at random, of mutmut's own kinds
(a binary operator swapped: + and -, * and /, ** to *; a number n to
n + 1; a dict key of k, q, u or inputs renamed), applies each to the
function's source by ``ast``, and runs the tests of
tests/test_mutants_whipple_generated.py that call it against the mutant
(in this process, the test module's ``gen.mass_forcing`` replaced).
Prints the killed count, a 95 % Wilson interval, and the survivors.

    python tools/sample_mutants_generated.py [--count 200] [--seed 0]
"""

from __future__ import annotations

import argparse
import ast
import copy
import importlib.util
import math
import random
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SWAP = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult, ast.Pow: ast.Mult}


def _sites(fn: ast.FunctionDef) -> list[tuple[str, int]]:
    """(kind, index among the nodes of ast.walk) of every mutation site."""
    out = []
    for i, node in enumerate(ast.walk(fn)):
        if isinstance(node, ast.BinOp) and type(node.op) in SWAP:
            out.append(("op", i))
        elif (
            isinstance(node, ast.Constant)
            and isinstance(node.value, (int, float))
            and not isinstance(node.value, bool)
        ):
            out.append(("number", i))
        elif (
            isinstance(node, ast.Subscript)
            and isinstance(node.slice, ast.Constant)
            and isinstance(node.slice.value, str)
        ):
            out.append(("key", i))
    return out


def _mutate(fn: ast.FunctionDef, kind: str, index: int) -> tuple[ast.FunctionDef, str]:
    new = copy.deepcopy(fn)
    node = list(ast.walk(new))[index]
    before = ast.unparse(node)
    if kind == "op":
        node.op = SWAP[type(node.op)]()
    elif kind == "number":
        node.value = node.value + 1
    else:
        node.slice.value = f"XX{node.slice.value}XX"
    return new, f"{before}  ->  {ast.unparse(node)}"


def _wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return c - h, c + h


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=200, help="mutants drawn (default 200)")
    ap.add_argument("--seed", type=int, default=0, help="of the draw (default 0)")
    args = ap.parse_args(argv)
    if args.count < 1:
        ap.exit(2, f"error: --count {args.count}: must be an integer >= 1\n")
    sys.path.insert(0, str(ROOT))
    from bikebot_drake.plant import whipple_generated as gen

    spec = importlib.util.spec_from_file_location("_t", ROOT / "tests" / "test_mutants_whipple_generated.py")
    t = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(t)
    tests = [lambda: t.test_mass_forcing_is_kanes_m_and_f_at_random_states_and_bicycles(0),
             lambda: t.test_mass_forcing_is_kanes_m_and_f_at_random_states_and_bicycles(1),
             t.test_a_scalar_state_gives_scalar_entries_and_a_batch_broadcasts_against_scalar_parameters,
             t.test_autodiff_entries_carry_the_values_and_the_derivatives_of_the_trees]  # fmt: skip
    cpu = time.process_time()
    for test in tests:  # the original passes (and derive() is cached)
        test()
    source = Path(gen.__file__).read_text()
    fn = next(
        n for n in ast.parse(source).body if isinstance(n, ast.FunctionDef) and n.name == "mass_forcing"
    )
    sites = _sites(fn)
    rng = random.Random(args.seed)
    drawn = rng.sample(sites, min(args.count, len(sites)))
    original = gen.mass_forcing
    killed, survivors = 0, []
    try:
        for kind, index in drawn:
            mutant, what = _mutate(fn, kind, index)
            ns = {"np": gen.np, "_matrix": gen._matrix}
            exec(compile(ast.Module([mutant], []), "<mutant>", "exec"), ns)
            gen.mass_forcing = ns["mass_forcing"]
            dead = False
            for test in tests:
                try:
                    test()
                except Exception:  # an assertion or an error: the mutant is killed
                    dead = True
                    break
            killed += dead
            if not dead:
                survivors.append(what)
    finally:
        gen.mass_forcing = original
    n = len(drawn)
    lo, hi = _wilson(killed, n)
    kinds = {k: sum(1 for s in sites if s[0] == k) for k in ("op", "number", "key")}
    print(f"mass_forcing: {len(sites)} mutation sites {kinds}; drawn {n} (seed {args.seed})")
    for s in survivors:
        print(f"  survived: {s}")
    print(f"killed {killed} / {n} ({100 * killed / n:.1f} %), 95 % Wilson interval {100 * lo:.1f} to "
          f"{100 * hi:.1f} %, CPU {time.process_time() - cpu:.1f} s")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
