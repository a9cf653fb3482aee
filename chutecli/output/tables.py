"""Tabular results (profile.csv, summary.json) of a steady solution."""

from __future__ import annotations

import numpy as np
import pandas as pd

from .._version import __version__
from ..solution import Solution

REFERENCE = (
    "P. C. Johnson, P. Nott & R. Jackson, Frictional-collisional equations of motion for "
    "particulate flows and their application to chutes, J. Fluid Mech. 210 (1990) 501-535"
)

#: profile.csv columns and what they mean (units in brackets).
PROFILE_COLUMNS = {
    "Y": "y/H, height above the base over the depth [dimensionless]",
    "y_over_d": "y/d, height above the base [particle diameters]",
    "nu": "solids volume fraction [dimensionless]",
    "u_star": "u/(g H sin(theta))^0.5 [dimensionless]",
    "u_over_sqrt_gd": "u/(g d)^0.5 [dimensionless]",
    "T_star": "T/(g d cos(theta)), grain temperature [dimensionless]",
    "T_over_gd": "T/(g d) [dimensionless]",
    "Sigma_star": "total normal stress / (rho_p g d cos(theta)) = total shear stress / tan(theta)",
    "locked": "1 where the material moves as a rigid block (Sigma < N_f sin(phi)/tan(theta)), else 0",
    "collisional_normal_stress_star": "f1 T*, collisional+kinetic normal stress / (rho_p g d cos(theta))",
    "frictional_normal_stress_star": "N_f / (rho_p g d cos(theta))",
    "collisional_shear_stress_star": "collisional shear stress / (rho_p g d cos(theta))",
    "frictional_shear_stress_star": "frictional shear stress / (rho_p g d cos(theta))",
    "energy_flux_star": "F = f3 T*^0.5 dT*/dY + f4 T*^1.5 dnu/dY (minus the upward pseudo-thermal flux)",
    "tail": "1 for rows above the matching height (the asymptote (5.4)-(5.6), asymptotic free surface), else 0",
}


def profile_frame(sol: Solution) -> pd.DataFrame:
    """One row per grid point, columns as in :data:`PROFILE_COLUMNS`.

    Under the asymptotic free surface, rows with ``tail = 1`` continue the
    profile above the matching height with the asymptote, up to ν = 1e-6
    (stress and flux columns empty there).
    """
    frame = _layer_frame(sol)
    tail = sol.tail()
    if tail is None:
        return frame
    prm = sol.parameters
    rows = pd.DataFrame({
        "Y": tail["Y"], "y_over_d": tail["y_over_d"], "nu": tail["nu"], "u_star": tail["u_star"],
        "u_over_sqrt_gd": tail["u_star"] * np.sqrt(sol.H_over_d * prm.sin_theta),
        "T_star": tail["T_star"], "T_over_gd": tail["T_star"] * prm.cos_theta,
        "locked": 0, "tail": 1,
    })
    return pd.concat([frame, rows], ignore_index=True)


def _layer_frame(sol: Solution) -> pd.DataFrame:
    return pd.DataFrame({
        "Y": sol.Y,
        "y_over_d": sol.y_over_d,
        "nu": sol.nu,
        "u_star": sol.u_star,
        "u_over_sqrt_gd": sol.u_over_sqrt_gd,
        "T_star": sol.T_star,
        "T_over_gd": sol.T_over_gd,
        "Sigma_star": sol.Sigma_star,
        "locked": sol.locked.astype(int),
        "collisional_normal_stress_star": sol.collisional_normal_stress,
        "frictional_normal_stress_star": sol.frictional_normal_stress,
        "collisional_shear_stress_star": sol.collisional_shear_stress,
        "frictional_shear_stress_star": sol.frictional_shear_stress,
        "energy_flux_star": sol.flux_star,
        "tail": 0,
    })


def summary_dict(sol: Solution, case, grid_error=None) -> dict:
    """summary.json: headline numbers, how the solve went, and what was solved.

    ``grid_error``: a :class:`~chutecli.analysis.accuracy.GridErrorEstimate`
    to record (``chute solve`` estimates it); omitted when None.
    """
    head = sol.headline()
    extra = {} if grid_error is None else {"discretisation_error_estimate": grid_error.as_dict()}
    if sol.richardson is not None:
        extra["richardson"] = {
            **sol.richardson,
            "meaning": ("m_T_star, mdot_star and u_slip_star above are Richardson-extrapolated (second order) from "
                        "the two finest of grid_points; profile.csv and every other number are the profile grid's "
                        "(the last of grid_points); on_profile_grid gives the three on that grid"),
        }
    return {
        "case": case.name,
        "theta_deg": sol.theta_deg,
        "H_over_d": sol.H_over_d,
        **head,
        "converged": sol.converged,
        "residual_norm": sol.residual_norm,
        "iterations": sol.iterations,
        "grid_points": sol.grid_points,
        "start": sol.start,
        "n_solutions_found": sol.n_solutions_found,
        "ln_T_star_top": sol.ln_T_top,
        **extra,
        "model": sol.model,
        "case_parameters": case.to_dict(),
        "units": {
            "m_T_star": "m_T/(rho_p d), hold-up per unit base area",
            "mdot_star": "mdot/(rho_p d (g d)^0.5), flow rate per unit width",
            "u_slip_star": "u(0)/(g H sin(theta))^0.5",
        },
        "profile_columns": PROFILE_COLUMNS,
        "chutecli_version": __version__,
        "reference": REFERENCE,
    }


def states_frame(states) -> pd.DataFrame:
    """solutions.csv of ``chute solve --all`` / ``--mdot``: one row per state."""
    return pd.DataFrame([{
        "branch": st.branch,
        "curve": st.curve,
        "H_over_d": st.solution.H_over_d,
        "m_T_star": st.solution.holdup,
        "mdot_star": st.solution.flow_rate,
        "u_slip_star": st.solution.slip_velocity,
        "nu_mean": st.solution.nu_mean,
        "locked_fraction": st.solution.locked_fraction,
        "regime": st.solution.regime,
        "stable": st.stable,
        "residual_norm": st.solution.residual_norm,
    } for st in states])
