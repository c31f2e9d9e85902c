"""Units of every name a grid axis may take (rates in Hz as in docs/model.md).

One table for the sweep files, the HDF5 files and the plots. This module imports nothing, so the
plots and the storage read it without the sweep spec or the analyses.
"""

#: Units of each grid name: the rotor speed, the model parameters, the initial conditions.
UNITS = {
    "Omega": "Hz", "nu0": "1", "eps1": "1", "eps2": "1", "eps3": "1", "P_x": "Hz", "P_z": "Hz",
    "n_b": "Hz", "n_x": "Hz", "n_z": "Hz", "m_hx": "1/rad", "m_dx": "Hz^2", "m_hz": "1/rad",
    "m_dz": "Hz^2", "kappa": "1", "omega_lag": "Hz", "sigma": "1/rad", "m_db": "Hz^2", "m0": "Hz^2", "d": "Hz",
    "s_b": "1", "s_gx": "1", "s_gz": "1",
    "theta_x0": "rad", "theta_z0": "rad", "N": "1", "sample": "1",
}


def units_of(name: str) -> str:
    """Units of a grid name, also of one blade's coefficient ("n_b[0]": those of n_b)."""
    if name.endswith("]") and "[" in name:
        name = name.partition("[")[0]
    return UNITS.get(name, "1")
