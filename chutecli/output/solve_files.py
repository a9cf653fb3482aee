"""Files of `chute solve` (one solution, or every state with --all/--mdot) and `chute profiles`."""

from __future__ import annotations

from pathlib import Path

from .files import staged_directory, to_json, write_atomic
from .tables import profile_frame, states_frame, summary_dict


def write_solution(target: Path, sol, case, accuracy=None, plot=True) -> list[str]:
    """profile.csv, summary.json and (``plot``) profile.png — all or nothing."""
    written = ["profile.csv", "summary.json"]
    with staged_directory(target) as stage:
        profile_frame(sol).to_csv(stage / "profile.csv", index=False, float_format="%.10g")
        write_atomic(stage / "summary.json", to_json(summary_dict(sol, case, accuracy)))
        if plot:
            from .figures import plot_profile

            plot_profile(sol, stage / "profile.png", title=case.name)
            written.append("profile.png")
    return written


def write_states(target: Path, case, states, accuracy, selected_by: dict, plot=True) -> list[str]:
    """solutions.csv, a profile-<k>.csv (and .png) per state, summary.json — all or nothing."""
    frame = states_frame(states)
    written = ["solutions.csv", "summary.json"]
    with staged_directory(target) as stage:
        frame.to_csv(stage / "solutions.csv", index=False, float_format="%.10g")
        for k, state in enumerate(states, start=1):
            profile_frame(state.solution).to_csv(stage / f"profile-{k}.csv", index=False, float_format="%.10g")
            written.append(f"profile-{k}.csv")
            if plot:
                from .figures import plot_profile

                plot_profile(state.solution, stage / f"profile-{k}.png",
                             title=f"{case.name} #{k} (branch {state.branch}, "
                                   f"{'stable' if state.stable else 'unstable'})")
                written.append(f"profile-{k}.png")
        write_atomic(stage / "summary.json", to_json({
            "case": case.name, "theta_deg": case.flow.theta_deg,
            "selected_by": selected_by,
            "solutions": [{**summary_dict(s.solution, case, a), "branch": s.branch, "curve": s.curve,
                           "stable": s.stable} for s, a in zip(states, accuracy)],
        }))
    return written


def write_profiles(target: Path, case, solutions, accuracy, plot=True) -> list[str]:
    """profiles.csv (all depths, a column H_over_d), summary.json, profiles.png — all or nothing."""
    import pandas as pd

    written = ["profiles.csv", "summary.json"]
    with staged_directory(target) as stage:
        frames = []
        for sol in solutions:
            f = profile_frame(sol)
            f.insert(0, "H_over_d", sol.H_over_d)
            frames.append(f)
        pd.concat(frames, ignore_index=True).to_csv(stage / "profiles.csv", index=False, float_format="%.10g")
        write_atomic(stage / "summary.json",
                     to_json({"solutions": [summary_dict(s, case, a) for s, a in zip(solutions, accuracy)]}))
        if plot:
            from .figures import plot_profiles

            plot_profiles(solutions, stage / "profiles.png",
                          title=f"{case.name}: θ = {case.flow.theta_deg:g}°, free surface: {case.model.free_surface}")
            written.append("profiles.png")
    return written
