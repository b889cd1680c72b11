"""The README's Python example runs as written, and the top-level API composes."""

import os
import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _readme_example() -> str:
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README has no ```python example"
    return blocks[0]


def test_readme_example_is_short():
    lines = [ln for ln in _readme_example().splitlines() if ln.strip()]
    assert len(lines) <= 10, lines


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    """Run the README example verbatim in a fresh folder; its namespace comes back."""
    folder = tmp_path_factory.mktemp("readme")
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        ns: dict = {}
        exec(compile(_readme_example(), "README.md", "exec"), ns)
    finally:
        os.chdir(cwd)
    ns["folder"] = folder
    return ns


def test_readme_example_runs(example, capsys):
    assert (example["folder"] / "run.png").stat().st_size > 10_000
    d, run = example["d"], example["run"]
    assert d.certified and d.kind == "lpv-reduced"
    assert run.time[0] == 0.0 and run.states.shape == (4, len(run))
    assert run.inputs.shape == (2, len(run))
    assert np.allclose(run.signal("roll_rad", unit="deg"), np.degrees(run["roll_rad"]))


def test_design_gives_its_controller(example, tmp_path):
    import lpvlane
    from lpvlane.synthesis import verify_controller_json

    d, red = example["d"], example["red"]
    assert isinstance(d, lpvlane.Design)
    ctrl = d.controller()
    theta = example["data"]["theta"][0]
    x = np.array([0.1, 0.0, 0.01, 0.0])
    k = ctrl.gain(theta)
    assert k.shape == (4,) and ctrl.steer(x, theta) == pytest.approx(float(k @ x))
    # the same controller as through controller.json
    path = d.to_json(tmp_path / "c.json")
    assert verify_controller_json(path).certified
    via_file = lpvlane.lateral_controller(path, d.vehicle.steer_max_rad)
    assert np.allclose(via_file.gain(theta), k)
    # design() takes the Reduction, its dict or the file
    assert lpvlane.design(red.summary, "lti", with_alpha_max=False).kind == "lti"


def test_top_level_names_resolve():
    import lpvlane

    for name in lpvlane.__all__:
        assert getattr(lpvlane, name) is not None, name
    with pytest.raises(AttributeError):
        lpvlane.no_such_name  # noqa: B018


def test_import_is_lazy():
    """``import lpvlane`` loads no numerical stack (the names resolve on first use)."""
    import subprocess
    import sys

    code = ("import sys, lpvlane; heavy = [m for m in ('numpy', 'cvxpy', 'matplotlib') "
            "if m in sys.modules]; assert not heavy, heavy; lpvlane.SimResult; "
            "assert 'numpy' in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)
