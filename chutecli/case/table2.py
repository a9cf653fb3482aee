"""Paper table 2, stored once: the glass beads and the two bases (docs/model.md §2).

The bundled case files (cases/*.toml) and the built-in case name these
presets instead of repeating their values.
"""

from __future__ import annotations

from typing import Any


#: Bases of paper table 2 (docs/model.md §2): δ [deg], e_w, φ′.
BASE_PRESETS: dict[str, dict[str, float]] = {
    "smooth-aluminium": {
        "wall_friction_angle_deg": 12.3,
        "wall_restitution": 0.91,
        "specularity": 0.25,
    },
    "160-grit": {
        "wall_friction_angle_deg": 15.0,
        "wall_restitution": 0.80,
        "specularity": 0.60,
    },
}

#: The glass beads of paper table 2 (docs/model.md §2), in CGS units.
MATERIAL_PRESETS: dict[str, dict[str, float]] = {
    "jnj1990-glass-beads": {
        "diameter_cm": 0.10,
        "particle_density_g_cm3": 2.90,
        "internal_friction_angle_deg": 28.5,
        "restitution": 0.91,
        "anisotropy": 2.0,
        "close_packing": 0.65,
        "friction_onset": 0.50,
        "friction_coefficient_dyn_cm2": 0.5,
        "friction_exponent_n": 5.0,
        "friction_exponent_p": 2.0,
        "gravity_cm_s2": 981.0,
    },
}


#: Where the presets' values come from.
PRESET_SOURCE = ("P. C. Johnson, P. Nott & R. Jackson, J. Fluid Mech. 210 (1990) 501-535, table 2 "
                 "(glass beads; smooth aluminium and 160-grit sandpaper bases)")


def presets() -> dict[str, dict[str, dict[str, Any]]]:
    """The bundled presets: ``{"material": {name: values}, "base": {name: values}}``.

    Each entry's values are in the case file's keys and units (CGS), with a
    ``source`` naming where they come from.
    """
    return {
        "material": {name: {**values, "source": PRESET_SOURCE} for name, values in MATERIAL_PRESETS.items()},
        "base": {name: {**values, "source": PRESET_SOURCE} for name, values in BASE_PRESETS.items()},
    }
