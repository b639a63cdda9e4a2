"""The README's Python blocks run as written (the public API they show
exists and behaves as they say)."""

import re
from pathlib import Path

import matplotlib
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
BLOCKS = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)


def test_the_readme_has_python_examples():
    assert len(BLOCKS) >= 2


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_python_block_runs(index):
    matplotlib.use("Agg")
    namespace = {}
    exec(compile(BLOCKS[index], f"README.md python block {index}", "exec"), namespace)
    import matplotlib.pyplot as plt

    plt.close("all")
    if "result" in namespace and "simulator" in namespace:
        # The Diagram's default context starts on the scenario's initial state:
        # after 1 s the bike is where the full run is at 1 s.
        result, simulator, handles = namespace["result"], namespace["simulator"], namespace["handles"]
        plant_context = handles["plant"].GetMyContextFromRoot(simulator.get_context())
        x = plant_context.get_continuous_state_vector().CopyToVector()
        i = int(np.argmin(np.abs(result.t - 1.0)))
        assert result.metrics["completed"]
        assert np.allclose(x[:2], result.series["state"][:2, i], atol=1e-6)
