"""The layers: reading and drawing results loads no analysis, and the shared tables load nothing.

Each check runs in a fresh Python (a subprocess of this one, with this checkout first on the
path), since this process has long since imported everything.
"""

import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: What the analyses bring with them; storage and plots must not load any of it.
HEAVY = ("equinox", "diffrax", "optimistix", "lineax")


def _loaded_after(code: str) -> list[str]:
    """The modules loaded in a fresh Python after running ``code``."""
    script = code + "\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))\n"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([ROOT, os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, cwd=ROOT,
                          timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1])


def _heavy(modules: list[str]) -> list[str]:
    return [m for m in modules if m.split(".")[0] in HEAVY or m == "gr_jax.analyses" or m.startswith("gr_jax.analyses.")]


@pytest.mark.parametrize("module", ["gr_jax.storage", "gr_jax.storage.hdf5", "gr_jax.storage.sizing_file",
                                    "gr_jax.plots", "gr_jax.plots.sizing", "gr_jax.plots.from_file"])
def test_storage_and_plots_load_no_analysis(module):
    assert _heavy(_loaded_after(f"import {module}")) == []


def test_the_units_of_a_sizing_figure_load_no_analysis():
    # The units of a design variable come from gr_jax.units, not from the sweep spec (which checks
    # steps against the analyses' stability bounds and so imports them).
    code = "from gr_jax.plots.sizing import _attrs_units\nassert _attrs_units(None, 'sigma') == '1/rad'"
    assert _heavy(_loaded_after(code)) == []


@pytest.mark.parametrize("module", ["gr_jax.units", "gr_jax.plot_kinds", "gr_jax.config_checks", "gr_jax.results"])
def test_the_shared_tables_load_no_analysis(module):
    # ``import gr_jax`` imports jax (to turn on float64), so only the analyses are refused here.
    assert _heavy(_loaded_after(f"import {module}")) == []


@pytest.mark.parametrize("name", ["units", "plot_kinds", "results"])
def test_the_tables_import_nothing(name):
    """Run on their own (without the package's __init__), the tables load no jax at all."""
    path = os.path.join(ROOT, "gr_jax", f"{name}.py")
    loaded = _loaded_after(f"import runpy\nrunpy.run_path({path!r})")
    assert [m for m in loaded if m.split(".")[0] in ("jax", "gr_jax") + HEAVY] == []
