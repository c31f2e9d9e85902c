"""Boundaries of a map as polylines (``boundaries:``, /map/boundaries): the refined crossings
against independent evaluations (numpy eigenvalues, the band edges' own bisection, the fold of
a continued cycle branch), the polylines' topology on fields with known contours, slices of a
3-D grid, a sweep reduced over Omega, limits, threshold contours, the file and the plot."""

from types import SimpleNamespace

import jax
import numpy as np
import pytest
import yaml

from gr_jax import compute_sweep
from gr_jax.analyses import continuation as cont
from gr_jax.analyses import thresholds as th
from gr_jax.analyses.harmonic_balance import limit_cycles
from gr_jax.analyses.linear import BandsOptions, growth_rate, unstable_bands
from gr_jax.analyses.worst_case import worst_growth_rate
from gr_jax.config_checks import ConfigError
from gr_jax.models.multiblade import coupled_state_matrix
from gr_jax.parameters import tang_dowell_1986
from gr_jax.plots.figures import stability_map
from gr_jax.plots.from_file import load_sweep_data
from gr_jax.storage import read_sweep
from gr_jax.sweep import contours as C
from gr_jax.sweep.runner import run_sweep
from gr_jax.sweep.spec import Axis, parse_spec
from sweep_files import one_line

HYDRAULIC = {"preset": "tang_dowell_1986", "blade_damper": "hydraulic"}


def spec_of(config: dict, output="out.h5"):
    return parse_spec(yaml.safe_dump({"output": output, **config}))


def plane_spec(x: Axis, y: Axis):
    """What ``contour_lines`` reads of a spec: the plane and its axes."""
    return SimpleNamespace(axes=(x, y), boundaries={"axes": [x.name, y.name]})


def numpy_growth_rate(params, Omega):
    """The multiblade growth rate [Hz] by numpy at one speed or an array of them [Hz]: the
    coupled block's eigenvalues (numpy's LAPACK, not XLA's) and the reactionless blade modes'
    real part -n_b."""
    speeds = np.atleast_1d(np.asarray(Omega, float))
    A = np.asarray(jax.vmap(lambda w: coupled_state_matrix(params, w))(speeds), dtype=float)
    g = np.maximum(np.linalg.eigvals(A).real.max(axis=-1), -float(np.asarray(params.n_b).reshape(-1)[0]))
    return float(g[0]) if np.ndim(Omega) == 0 else g


# --------------------------------------------------------------------------------------------
# Marching squares on known fields


def test_a_closed_contour_is_one_closed_polyline_on_the_curve():
    xs = Axis("a", np.linspace(-1.0, 1.0, 9), "linear")
    ys = Axis("b", np.linspace(-1.0, 1.0, 7), "linear")
    R = 0.6
    X, Y = np.meshgrid(xs.values, ys.values, indexing="ij")
    lines = C.contour_lines(plane_spec(xs, ys), X**2 + Y**2 - R**2, {},
                            lambda v: v["a"] ** 2 + v["b"] ** 2 - R**2, C.LINEAR_RTOL)
    assert len(lines) == 1
    x, y = lines[0]
    assert (x[0], y[0]) == (x[-1], y[-1])  # closed: the first vertex repeated
    # every grid line the circle crosses: 4 crossings per grid line inside |t| < R, none outside
    inside = lambda v: int(np.sum(np.abs(v) < R))  # noqa: E731
    assert len(x) - 1 == 2 * inside(xs.values) + 2 * inside(ys.values)
    # bisected to 1e-6 relative in the coordinate: on the circle to that much (|d r| <= |d t|)
    np.testing.assert_allclose(np.hypot(x, y), R, rtol=0, atol=2e-6)
    # the vertices go round in order: the polar angle changes monotonically
    turn = np.diff(np.unwrap(np.arctan2(y, x)))
    assert np.all(turn > 0) or np.all(turn < 0)


@pytest.mark.parametrize("centre, cut_off", [(1.0, {1, 3}), (-1.0, {0, 2})])
def test_a_saddle_cell_is_resolved_by_the_centre(centre, cut_off):
    """Corners 0 (i, j) and 2 (i+1, j+1) positive, 1 and 3 negative: the segments cut off the
    corners of the other sign than the centre's."""
    f = np.array([[1.0, -1.0], [-1.0, 1.0]])  # f[i, j]: corner 0 = f[0,0], 1 = f[1,0], 2 = f[1,1], 3 = f[0,1]
    segments = C.march(f, lambda cells: np.full(len(cells), centre))
    keys = [("x", 0, 0), ("y", 1, 0), ("x", 0, 1), ("y", 0, 0)]  # edge k joins corners k and k+1
    expected = {frozenset((keys[(k - 1) % 4], keys[k])) for k in cut_off}
    assert {frozenset(s) for s in segments} == expected


def test_open_lines_end_on_the_border_and_a_log_axis_is_bisected_in_log():
    xs = Axis("a", np.linspace(1.0, 3.0, 5), "linear")
    ys = Axis("b", np.geomspace(0.01, 10.0, 6), "log")
    X, Y = np.meshgrid(xs.values, ys.values, indexing="ij")
    # zero contour y = 0.1 x^2, crossing the plane from the left border to the right one
    f = np.log(Y) - np.log(0.1 * X**2)
    lines = C.contour_lines(plane_spec(xs, ys), f, {}, lambda v: np.log(v["b"]) - np.log(0.1 * v["a"] ** 2),
                            C.LINEAR_RTOL)
    assert len(lines) == 1
    x, y = lines[0]
    assert {x[0], x[-1]} == {1.0, 3.0}
    np.testing.assert_allclose(y, 0.1 * x**2, rtol=2e-6)
    # a NaN node removes its cells: the line is cut in two
    f[2, 2:4] = np.nan
    assert len(C.contour_lines(plane_spec(xs, ys), f, {}, None, 0.0)) == 2


def test_bisect_crossings_against_brackets_of_known_roots():
    roots = np.array([0.3, 1.7, 25.0])
    lo, hi = np.array([0.0, 1.0, 10.0]), np.array([1.0, 2.0, 100.0])
    got = C.bisect_crossings(lambda t: t - roots, lo, hi, np.zeros(3, bool), np.array([False, False, True]),
                             1e-6)
    # the final bracket is at most 1e-6 of the larger end wide (1e-6 in log for the log one)
    assert np.all(np.abs(got - roots) <= 0.5e-6 * np.array([1.0, 2.0, 25.0]) * 1.01)


# --------------------------------------------------------------------------------------------
# The linear boundary of a sweep: a 3-D grid (slices), in memory and in the file


LINEAR = {"model": HYDRAULIC,
          "grid": {"Omega": {"start": 0.9, "stop": 3.0, "num": 8}, "n_b": [0.005, 0.02, 0.05],
                   "n_x": [0.06, 0.12]},
          "analyses": {"linear": {}}, "boundaries": {"axes": ["Omega", "n_b"]}}


@pytest.fixture(scope="module")
def linear_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("boundaries") / "linear.h5"
    spec = spec_of(LINEAR, str(path))
    run_sweep(spec, progress=None)
    return spec, path, compute_sweep(spec)


def test_linear_crossings_against_numpy_eigenvalues_and_the_band_edges(linear_run):
    spec, _, result = linear_run
    b = C.read_boundaries(result.fields, result.group_attrs)["linear"]
    assert b.attrs["x_axis"] == "Omega" and b.attrs["y_axis"] == "n_b" and b.attrs["tolerance"] == C.LINEAR_RTOL
    Omega = np.asarray(spec.axes[0].values)
    base = spec.base_params
    seen = 0
    for x, y, fixed in b.lines():
        for w, nb in zip(x, y):
            params = base.replace(n_b=nb, n_x=fixed["n_x"])
            if nb in spec.axes[1].values and w not in Omega:  # a crossing along Omega
                # the sign changes within the final bracket (1e-6 relative): numpy's eigenvalues
                lo, hi = numpy_growth_rate(params, w * (1 - 1e-6)), numpy_growth_rate(params, w * (1 + 1e-6))
                assert lo * hi < 0, (w, nb, fixed)
                # and the band edges' own bisection (to 1e-6 Hz) has an edge there
                bands = unstable_bands(params, Omega.min(), Omega.max(), options=BandsOptions(num=201))
                edges = np.asarray(bands.edges)[np.isfinite(np.asarray(bands.edges))]
                assert np.min(np.abs(edges - w)) < 2e-6 * w + 1e-6
                seen += 1
            elif w in Omega:  # along n_b at a grid speed
                g = lambda v: float(growth_rate(base.replace(n_b=v, n_x=fixed["n_x"]), w))  # noqa: E731
                assert g(nb * (1 - 1e-6)) * g(nb * (1 + 1e-6)) < 0
                seen += 1
    assert seen > 8


def test_slices_of_a_3d_grid_equal_the_2d_sweeps(linear_run):
    spec, _, result = linear_run
    lines = C.read_boundaries(result.fields, result.group_attrs)["linear"]
    assert set(lines.slice) == {"n_x"}
    for n_x in (0.06, 0.12):
        flat = {**LINEAR, "grid": {**LINEAR["grid"], "n_x": [n_x]}}
        alone = C.map_boundaries(spec_of(flat), compute_sweep(spec_of(flat)).fields)["linear"]
        mine = [(x, y) for x, y, f in lines.lines() if f["n_x"] == n_x]
        theirs = [(x, y) for x, y, _ in alone.lines()]
        assert len(mine) == len(theirs) > 0
        for (xa, ya), (xb, yb) in zip(mine, theirs):
            np.testing.assert_allclose(xa, xb, rtol=1e-12)
            np.testing.assert_allclose(ya, yb, rtol=1e-12)


def test_the_file_holds_the_boundaries_as_compute_sweep_does_and_a_rerun_keeps_them(linear_run):
    spec, path, result = linear_run
    stored = read_sweep(path)
    base = "map/boundaries/linear"
    for name in ("x", "y", "count", "slice/n_x"):
        np.testing.assert_array_equal(stored[f"{base}/{name}"], result[f"{base}/{name}"])
        assert stored.field_attrs[f"{base}/{name}"]["units"] == result.field_attrs[f"{base}/{name}"]["units"]
    assert stored.field_attrs[f"{base}/x"]["units"] == "Hz" == spec.axes[0].units
    assert stored.field_attrs[f"{base}/y"]["units"] == spec.axes[1].units
    assert int(stored[f"{base}/count"].sum()) == stored[f"{base}/x"].size == stored[f"{base}/y"].size
    assert stored[f"{base}/slice/n_x"].shape == stored[f"{base}/count"].shape
    for name, dim in (("x", "vertex"), ("y", "vertex"), ("count", "polyline"), ("slice/n_x", "polyline")):
        assert stored.field_dims[f"{base}/{name}"] == result.field_dims[f"{base}/{name}"] == (dim,)
    attrs = stored.group_attrs[base]
    assert (attrs["x_axis"], attrs["y_axis"], float(attrs["tolerance"])) == ("Omega", "n_b", C.LINEAR_RTOL)
    assert "bisection" in attrs["method"]
    assert stored.group_attrs["map/boundaries"]["slice_axes"] == "n_x"
    assert stored.post_processed
    report = run_sweep(spec, progress=None)  # complete: nothing is written
    assert report.already_complete
    np.testing.assert_array_equal(read_sweep(path)[f"{base}/x"], stored[f"{base}/x"])


def test_a_failure_in_the_boundaries_leaves_the_grid_and_a_rerun_writes_them(tmp_path, monkeypatch):
    spec = spec_of(LINEAR, str(tmp_path / "failing.h5"))

    def fail(*args, **kwargs):
        raise RuntimeError("boundaries failed")

    monkeypatch.setattr(C, "map_boundaries", fail)
    with pytest.raises(RuntimeError, match="boundaries failed"):
        run_sweep(spec, progress=None)
    stored = read_sweep(tmp_path / "failing.h5")
    assert stored.chunk_done.all() and not stored.post_processed  # the grid is there, the end is not
    assert not any(p.startswith("map/boundaries") for p in stored.fields)
    monkeypatch.undo()
    report = run_sweep(spec, progress=None)
    assert report.chunks_computed == 0  # the grid is not recomputed
    again = read_sweep(tmp_path / "failing.h5")
    assert again.post_processed and "map/boundaries/linear/x" in again.fields
    np.testing.assert_array_equal(again["linear/growth_rate"], stored["linear/growth_rate"])


def test_the_map_draws_the_lines_of_its_slice_with_a_legend(linear_run):
    _, path, _ = linear_run
    data = load_sweep_data(str(path))
    fig = stability_map(data, select={"n_x": 0.12})
    ax = fig.axes[0]
    expected = [x for x, _, f in data.boundaries["linear"]["lines"] if f["n_x"] == 0.12]
    drawn = [np.asarray(line.get_xdata(), float) for line in ax.get_lines()]
    for x in expected:
        assert any(d.shape == x.shape and np.array_equal(d, x) for d in drawn)
    legend = [t.get_text() for legend in fig.legends for t in legend.get_texts()]
    assert "linear stability boundary" in legend
    # each slice keeps its own lines
    for n_x in (0.06, 0.12):
        kept = data.sel(n_x=n_x).boundaries["linear"]["lines"]
        assert kept and all(f["n_x"] == n_x for _, _, f in kept)


# --------------------------------------------------------------------------------------------
# A sweep reduced over Omega: the worst case's zero contour


def test_the_boundary_of_a_reduced_sweep_is_where_the_worst_case_changes_sign():
    spec = spec_of({"model": HYDRAULIC, "reduce": "Omega",
                    "grid": {"Omega": {"start": 0.9, "stop": 3.0, "num": 12}, "n_b": [0.1, 0.3, 1.0],
                             "n_x": [0.12, 0.3]},
                    "analyses": {"linear": {}}, "boundaries": {}})
    assert spec.reduced is not None and spec.boundaries["axes"] == ["n_b", "n_x"]
    speeds = np.asarray(spec.reduced.values)
    nb, nx = np.meshgrid(spec.axes[0].values, spec.axes[1].values, indexing="ij")
    batch = jax.vmap(lambda a, b: spec.base_params.replace(n_b=a, n_x=b))(nb.reshape(-1), nx.reshape(-1))
    worst = np.asarray(worst_growth_rate(batch, speeds).growth_rate).reshape(nb.shape)
    assert (worst > 0).any() and (worst < 0).any()
    b = C.map_boundaries(spec, {"linear/growth_rate": worst})["linear"]
    assert "worst case" in b.attrs["method"] and b.count.size >= 1
    dense = np.linspace(speeds.min(), speeds.max(), 301)  # an independent worst case: a dense numpy scan
    for x, y, _ in b.lines():
        for a, c in zip(x, y):
            step = (1e-6 * a, 0.0) if c in spec.axes[1].values else (0.0, 1e-6 * c)
            sides = []
            for sign in (-1, 1):
                p = spec.base_params.replace(n_b=a + sign * step[0], n_x=c + sign * step[1])
                sides.append(float(worst_growth_rate(p, speeds).growth_rate))
            assert sides[0] * sides[1] < 0, (a, c)
            # the dense scan's maximum at the vertex is not above the refined worst case there
            # (zero, to the bracket: what the refinement guarantees), and falls short of it only
            # by the sampling of a smooth peak between speeds 7 mHz apart (seen: < 4e-6 Hz)
            scan = float(numpy_growth_rate(spec.base_params.replace(n_b=a, n_x=c), dense).max())
            assert -1e-4 < scan <= max(sides) + 1e-9, (a, c, scan)


# --------------------------------------------------------------------------------------------
# Where limit cycles exist and where they reach the limits (harmonic balance)


HB_SWEEP = {"model": {**HYDRAULIC, "params": {"m_hx": 0.5}},
            "grid": {"Omega": {"start": 2.5, "stop": 3.0, "num": 6}, "sigma": [0.3, 0.6]},
            "analyses": {"hb": {}}, "limits": {"roll": 1.5, "lag_deg": 20.0},
            "boundaries": {"axes": ["Omega", "sigma"]}}


@pytest.fixture(scope="module")
def hb_result():
    spec = spec_of(HB_SWEEP)
    return spec, compute_sweep(spec)


def test_the_cycles_boundary_is_the_fold_of_the_continued_branch(hb_result):
    """Beyond the linear band the cycles exist up to the fold of the branch (subcritical): the
    boundary's crossings along Omega are continuation's fold (Moore-Spence, exact to ~1e-10) to
    the bisection's final bracket."""
    spec, result = hb_result
    b = C.read_boundaries(result.fields, result.group_attrs)["cycles"]
    assert b.attrs["tolerance"] == C.HB_RTOL
    found = 0
    for sigma in spec.axes[1].values:
        branch = cont.limit_cycle_branch(spec.base_params.replace(sigma=sigma))
        fold = float(branch.fold_parameter[0])
        assert bool(branch.fold_converged[0])
        crossings = b.x[(b.y == sigma) & ~np.isin(b.x, spec.axes[0].values)]
        assert crossings.size == 1
        assert abs(crossings[0] - fold) <= C.HB_RTOL * fold
        found += 1
    assert found == 2


def test_the_limit_lines_are_where_the_largest_cycle_reaches_the_limit(tmp_path):
    """Inside the band (Omega 1.4 to 1.7 Hz), where the multi-seed search finds the large cycle
    at every point, the largest cycle's roll and lag amplitudes straddle their limits across
    each vertex (the bracket: 2 HB_RTOL wide at most). Same analyses and limits as HB_SWEEP:
    its compiled functions serve."""
    spec = spec_of({**HB_SWEEP, "grid": {"Omega": [1.4, 1.7], "sigma": [0.15, 0.5]}}, str(tmp_path / "limits.h5"))
    result = compute_sweep(spec)
    run_sweep(spec, progress=None)
    fig = stability_map(load_sweep_data(str(tmp_path / "limits.h5")))
    legend = [t.get_text() for legend in fig.legends for t in legend.get_texts()]
    assert {"lag 20 deg", "roll 1.5 rad"} <= set(legend)
    lines = C.read_boundaries(result.fields, result.group_attrs)
    assert {"limits/roll", "limits/lag_deg"} <= set(lines)
    assert lines["limits/roll"].attrs["limit"] == 1.5 and lines["limits/lag_deg"].attrs["limit_units"] == "deg"
    kappa = float(spec.base_params.kappa[0])
    checked = 0
    for name, measure in (("roll", lambda b: b.theta_x0), ("lag_deg", lambda b: np.degrees(b.xi0 / kappa))):
        limit = spec.limits[name]
        for x, y, _ in lines[f"limits/{name}"].lines():
            for w, s in zip(x, y):
                along_Omega = s in spec.axes[1].values
                largest = []
                for side in (-1, 1):  # harmonic balance just either side of the vertex, along its grid line
                    step = 1 + 2 * side * C.HB_RTOL
                    cycles = limit_cycles(spec.base_params.replace(sigma=s if along_Omega else s * step),
                                          w * step if along_Omega else w)
                    amp = np.asarray(measure(cycles.branches), float)
                    largest.append(np.nanmax(amp) if np.isfinite(amp).any() else 0.0)
                assert (largest[0] - limit) * (largest[1] - limit) < 0, (name, w, s, largest)
                checked += 1
    assert checked >= 4


# --------------------------------------------------------------------------------------------
# Threshold contours (the threshold itself replaced by a known field: its bisection is tested
# in tests/test_thresholds.py)


def _fake_threshold(monkeypatch):
    def bisection(batch, Omega, *, options, hb_result):
        m = np.asarray(batch.m_db, float).reshape(Omega.shape[0], -1)[:, 0]
        t = 0.1 * np.asarray(Omega) + 4.0 * m  # a plane: its contours are straight lines
        n = Omega.shape[0]
        return SimpleNamespace(threshold=t, lower=t, upper=t, status=np.zeros(n), edge_amplitude=t)

    monkeypatch.setattr(th, "hb_threshold", lambda batch, Omega: SimpleNamespace(
        exists=np.zeros(Omega.shape, bool), theta_x0=np.full(Omega.shape, np.nan)))
    monkeypatch.setattr(th, "disturbance_threshold", bisection)


def test_threshold_levels_and_the_threshold_curve(monkeypatch, tmp_path):
    _fake_threshold(monkeypatch)
    model = {"preset": "tang_dowell_1986", "blade_damper": "dry_friction", "params": {"m_hx": 0.5}}
    spec = spec_of({"model": model, "grid": {"Omega": [1.5, 2.0, 2.5], "m_db": [0.01, 0.02, 0.03]},
                    "analyses": {"threshold": {"n_bisect": 3}},
                    "boundaries": {"threshold_levels": [0.25, 0.3]}}, str(tmp_path / "levels.h5"))
    result = compute_sweep(spec)
    run_sweep(spec, progress=None)
    fig = stability_map(load_sweep_data(str(tmp_path / "levels.h5")))
    legend = [t.get_text() for legend in fig.legends for t in legend.get_texts()]
    assert {"threshold 0.25 rad", "threshold 0.3 rad"} <= set(legend)
    lines = C.read_boundaries(result.fields, result.group_attrs)
    assert set(lines) == {"threshold/0.25", "threshold/0.3"}
    for level in (0.25, 0.3):
        b = lines[f"threshold/{level:g}"]
        assert b.attrs["level"] == level and b.count.size == 1
        # the field is linear in both coordinates: its interpolated contour is exact
        np.testing.assert_allclose(0.1 * b.x + 4.0 * b.y, level, rtol=1e-12)
    # with theta_x0 a plane axis: the threshold curve itself, against the other axis
    spec = spec_of({"model": model, "grid": {"Omega": [1.5, 2.0, 2.5], "theta_x0": [0.1, 0.4], "m_db": [0.02]},
                    "analyses": {"threshold": {"n_bisect": 3}}, "boundaries": {"axes": ["Omega", "theta_x0"]}})
    curve = C.read_boundaries(*(lambda r: (r.fields, r.group_attrs))(compute_sweep(spec)))["threshold"]
    np.testing.assert_array_equal(curve.x, [1.5, 2.0, 2.5])
    np.testing.assert_allclose(curve.y, 0.1 * curve.x + 4.0 * 0.02, rtol=1e-12)
    np.testing.assert_array_equal(curve.slice["m_db"], [0.02])
    # levels are contours over two other axes: not with theta_x0 in the plane
    with pytest.raises(ConfigError, match=r"boundaries.threshold_levels: with theta_x0 in boundaries.axes"):
        spec_of({"model": model, "grid": {"Omega": [1.5, 2.0], "theta_x0": [0.1, 0.4]},
                 "analyses": {"threshold": {}}, "boundaries": {"axes": ["Omega", "theta_x0"], "threshold_levels": [0.2]}})


# --------------------------------------------------------------------------------------------
# Bad input


@pytest.mark.parametrize("boundaries, analyses, key, words", [
    ({"axes": ["Omega", "m_hx"]}, {"linear": {}}, "boundaries.axes[1]", "'m_hx' is not a grid axis"),
    ({"axes": ["Omega", "Omega"]}, {"linear": {}}, "boundaries.axes[1]", "two different axes"),
    ({"kinds": ["cycles"]}, {"linear": {}}, "boundaries.kinds[0]", "needs analyses.hb"),
    ({"kinds": ["limits"]}, {"linear": {}, "hb": {}}, "boundaries.kinds[0]", "needs limits"),
    ({"kinds": ["contours"]}, {"linear": {}}, "boundaries.kinds[0]", "contours"),
    ({"threshold_levels": [-0.1]}, {"linear": {}}, "boundaries.threshold_levels[0]", "-0.1"),
    ({"kinds": "linear"}, {"linear": {}}, "boundaries.kinds", "must be a list"),
    ({"threshold_levels": [0.1]}, {"linear": {}}, "boundaries.threshold_levels", "no threshold boundary"),
])
def test_bad_boundaries_name_the_key_and_the_value(boundaries, analyses, key, words):
    config = {"model": HYDRAULIC, "grid": {"Omega": [1.0, 2.0], "n_b": [0.01, 0.02]}, "analyses": analyses,
              "boundaries": boundaries}
    with pytest.raises(ConfigError) as err:
        spec_of(config)
    message = one_line(str(err.value))
    assert key in message and words in message, message
