"""Check named mutants of analysis/sos.py by hand: each mutant applied in turn in one process
(mutmut 3's ``set_mutant_under_test``), then the named test functions of
tests/test_mutants_sos.py called directly; a mutant is killed if one of them raises.

Run in the module's scratch ``out/mutation/bikebot_drake_analysis_sos/mutants/`` (after a
``mutmut run`` there generated the mutants), without PYTHONPATH:

    python ../../../../tools/mutation_byhand.py x_rigorous_margin_step "1 2 3" "test_a test_b"

A lower bound on what mutmut with the module's whole selection kills (only the named tests run);
docs/testing.md (Scores, analysis/sos.py) says where it was used.
"""

from __future__ import annotations

import inspect
import os
import sys
import warnings


def run(names: list[str], tests: list[str]) -> None:
    import pytest
    from mutmut.mutation.trampoline import set_mutant_under_test

    # the mutated package and tests of the folder run in, not an installed copy
    sys.path[:0] = [os.getcwd(), os.path.join(os.getcwd(), "tests")]
    import test_mutants_sos as tests_module

    for t in tests:  # only plain test functions (a parametrized one would need its cases)
        extra = set(inspect.signature(getattr(tests_module, t)).parameters) - {"monkeypatch"}
        if extra:
            raise SystemExit(f"error: tests: {t} takes {sorted(extra)}; name tests without parameters")
    for name in [""] + names:  # first without a mutant: every test must pass
        set_mutant_under_test(name)
        verdict = "survived"
        for t in tests:
            fn = getattr(tests_module, t)
            mp = pytest.MonkeyPatch() if "monkeypatch" in inspect.signature(fn).parameters else None
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    fn(**({"monkeypatch": mp} if mp else {}))
            except BaseException as e:  # noqa: BLE001 (a mutant may raise anything, SystemExit included)
                verdict = f"killed by {t}: {type(e).__name__}"
                break
            finally:
                if mp:
                    mp.undo()
        if not name and verdict != "survived":
            raise SystemExit(f"error: tests: without a mutant, {verdict.removeprefix('killed by ')}")
        if name:
            print(name.rsplit(".", 1)[1], verdict, flush=True)
    set_mutant_under_test("")


if __name__ == "__main__":
    func, nums, tests = sys.argv[1], sys.argv[2].split(), sys.argv[3].split()
    run([f"bikebot_drake.analysis.sos.{func}__mutmut_{n}" for n in nums], tests)
