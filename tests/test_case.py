"""Case files: loading, validation messages, overrides, round trips.

Expected material and base values are those of Johnson, Nott & Jackson (1990),
table 2, as transcribed in docs/model.md §2.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import tomllib
from pathlib import Path

import pytest
import tomli_w

import chutecli.case as case_mod
from chutecli.case import (
    BASE_PRESETS,
    MATERIAL_PRESETS,
    Base,
    Case,
    CaseError,
    Material,
    ModelOptions,
    Numerics,
    Output,
    Sweep,
    apply_overrides,
    default_case,
    dump_case_toml,
    load_case,
    parse_theta_values,
)

REPO = Path(__file__).resolve().parents[1]
CASES = REPO / "cases"

# Paper table 2 (docs/model.md §2), glass beads; CGS.
TABLE2_MATERIAL = Material(
    diameter_cm=0.10,
    particle_density_g_cm3=2.90,
    internal_friction_angle_deg=28.5,
    restitution=0.91,
    anisotropy=2.0,
    close_packing=0.65,
    friction_onset=0.50,
    friction_coefficient_dyn_cm2=0.5,
    friction_exponent_n=5.0,
    friction_exponent_p=2.0,
    gravity_cm_s2=981.0,
    preset="jnj1990-glass-beads",
)
TABLE2_SMOOTH = Base(name="smooth-aluminium", wall_friction_angle_deg=12.3,
                     wall_restitution=0.91, specularity=0.25)
TABLE2_ROUGH = Base(name="160-grit", wall_friction_angle_deg=15.0,
                    wall_restitution=0.80, specularity=0.60)

# The same beads spelled out key by key, for cases without a material preset.
CUSTOM_MATERIAL = {
    "diameter_cm": 0.10,
    "particle_density_g_cm3": 2.90,
    "internal_friction_angle_deg": 28.5,
    "restitution": 0.91,
    "anisotropy": 2.0,
    "close_packing": 0.65,
    "friction_onset": 0.50,
    "friction_coefficient_dyn_cm2": 0.5,
    "friction_exponent_n": 5,
    "friction_exponent_p": 2,
    "gravity_cm_s2": 981.0,
}

MINIMAL = {
    "material": {"preset": "jnj1990-glass-beads"},
    "base": {"preset": "smooth-aluminium"},
    "flow": {"theta_deg": 16.0, "H_over_d": 20.0},
}

DELETE = object()


def edited(edits: dict) -> dict:
    """MINIMAL with "section.key" (or top-level "key") entries set or deleted."""
    raw = copy.deepcopy(MINIMAL)
    for dotted, value in edits.items():
        *section, key = dotted.split(".")
        table = raw.setdefault(section[0], {}) if section else raw
        if value is DELETE:
            table.pop(key, None)
        else:
            table[key] = value
    return raw


def write(tmp_path: Path, raw: dict, name: str = "bad-case.toml") -> Path:
    path = tmp_path / name
    path.write_text(tomli_w.dumps(raw), encoding="utf-8")
    return path


def without_source(case: Case) -> Case:
    return dataclasses.replace(case, source="", description="")


# --------------------------------------------------------------------------
# Bundled cases and the built-in default
# --------------------------------------------------------------------------


def test_smooth_case_is_table_2_smooth_column():
    case = load_case(CASES / "jnj1990-smooth.toml")
    assert case.name == "jnj1990-smooth"
    assert case.material == TABLE2_MATERIAL
    assert case.base == TABLE2_SMOOTH
    assert (case.flow.theta_deg, case.flow.H_over_d) == (16.0, 20.0)
    assert case.sweep == Sweep(theta_deg=(15.0, 15.5, 16.0, 16.5, 17.0, 17.5, 18.0),
                               H_over_d_min=1.0, H_over_d_max=60.0)
    assert case.model == ModelOptions()


def test_rough_case_is_table_2_rough_column():
    case = load_case(CASES / "jnj1990-rough.toml")
    assert case.name == "jnj1990-rough"
    assert case.material == TABLE2_MATERIAL
    assert case.base == TABLE2_ROUGH
    assert (case.flow.theta_deg, case.flow.H_over_d) == (19.0, 10.0)
    assert case.sweep == Sweep(theta_deg=(18.0, 19.0, 20.0), H_over_d_min=1.0, H_over_d_max=60.0)


@pytest.mark.parametrize("name, base", [("jnj1990-smooth", TABLE2_SMOOTH), ("jnj1990-rough", TABLE2_ROUGH)])
def test_case_files_name_the_presets_and_repeat_no_value_of_table_2(tmp_path, name, base):
    """Table 2 is written once, in the presets: the bundled files give only the preset names, and load to
    the same case as the file with every value written out (as the files were up to session 6)."""
    raw = tomllib.loads((CASES / f"{name}.toml").read_text(encoding="utf-8"))
    assert raw["material"] == {"preset": TABLE2_MATERIAL.preset} and raw["base"] == {"preset": base.name}
    spelled = copy.deepcopy(raw)
    spelled["material"].update({k: getattr(TABLE2_MATERIAL, k) for k in CUSTOM_MATERIAL})
    spelled["base"].update({k: getattr(base, k) for k in ("wall_friction_angle_deg", "wall_restitution",
                                                            "specularity")})
    old = load_case(write(tmp_path, spelled, f"{name}.toml"))
    new = load_case(CASES / f"{name}.toml")
    assert without_source(old) == without_source(new)
    assert (new.material.preset, new.base.name) == (TABLE2_MATERIAL.preset, base.name)  # not "(modified)"


def test_smooth_file_equals_default_case(monkeypatch):
    monkeypatch.chdir(REPO)
    from_file = load_case("cases/jnj1990-smooth.toml")
    built_in = default_case()
    assert from_file.source == "cases/jnj1990-smooth.toml"
    assert built_in.source == "<built-in>"
    assert built_in.name == "jnj1990-smooth"
    assert without_source(from_file) == without_source(built_in)


def test_presets_are_table_2():
    assert MATERIAL_PRESETS["jnj1990-glass-beads"] == {
        k: float(v) for k, v in CUSTOM_MATERIAL.items()
    }
    assert BASE_PRESETS["smooth-aluminium"] == {
        "wall_friction_angle_deg": 12.3, "wall_restitution": 0.91, "specularity": 0.25}
    assert BASE_PRESETS["160-grit"] == {
        "wall_friction_angle_deg": 15.0, "wall_restitution": 0.80, "specularity": 0.60}


def test_optional_sections_take_dataclass_defaults(tmp_path):
    case = load_case(write(tmp_path, MINIMAL, "my-run.toml"))
    assert case.name == "my-run"
    assert case.description == ""
    assert case.model == ModelOptions()
    assert case.numerics == Numerics()
    assert case.output == Output()
    assert case.sweep == Sweep()
    assert case.material == TABLE2_MATERIAL
    assert case.base == TABLE2_SMOOTH


def test_explicit_keys_modify_a_preset(tmp_path):
    raw = edited({"base.wall_restitution": 0.85, "material.restitution": 0.8})
    case = load_case(write(tmp_path, raw))
    assert case.base == dataclasses.replace(TABLE2_SMOOTH, name="smooth-aluminium (modified)",
                                            wall_restitution=0.85)
    assert case.material == dataclasses.replace(TABLE2_MATERIAL, restitution=0.8,
                                                preset="jnj1990-glass-beads (modified)")


def test_no_presets_gives_custom(tmp_path):
    raw = edited({"material": CUSTOM_MATERIAL,
                  "base": {"wall_friction_angle_deg": 14.0, "wall_restitution": 0.9,
                           "specularity": 0.5}})
    case = load_case(write(tmp_path, raw))
    assert case.material == dataclasses.replace(TABLE2_MATERIAL, preset=None)
    assert case.base == Base("custom", 14.0, 0.9, 0.5)


@pytest.mark.parametrize(
    "sweep, expected",
    [
        ([18, 19.5], (18.0, 19.5)),
        ("15:16:0.5", (15.0, 15.5, 16.0)),
        (17, (17.0,)),
        ([], ()),
    ],
)
def test_sweep_theta_forms(tmp_path, sweep, expected):
    case = load_case(write(tmp_path, edited({"sweep.theta_deg": sweep})))
    assert case.sweep.theta_deg == expected
    assert all(type(t) is float for t in case.sweep.theta_deg)


# --------------------------------------------------------------------------
# Dimensionless groups
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "file, theta, A, e_w, phi_prime, delta",
    [
        ("jnj1990-smooth.toml", 16.0, 20.0, 0.91, 0.25, 12.3),
        ("jnj1990-rough.toml", 19.0, 10.0, 0.80, 0.60, 15.0),
    ],
)
def test_flow_parameters_are_the_groups_of_3_9_3_10(file, theta, A, e_w, phi_prime, delta):
    prm = load_case(CASES / file).flow_parameters()
    th = math.radians(theta)
    assert prm.A == A
    assert prm.B == pytest.approx(math.tan(th), rel=1e-14)
    assert prm.C == pytest.approx(1.0 - e_w**2, rel=1e-14)
    assert prm.D == phi_prime
    assert prm.eta == pytest.approx((1.0 + 0.91) / 2.0, rel=1e-14)
    assert prm.fr_star == pytest.approx(0.5 / (2.90 * 981.0 * 0.10 * math.cos(th)), rel=1e-14)
    assert prm.sin_phi == pytest.approx(math.sin(math.radians(28.5)), rel=1e-14)
    assert prm.tan_delta == pytest.approx(math.tan(math.radians(delta)), rel=1e-14)
    assert (prm.nu0, prm.nu_min, prm.alpha, prm.n, prm.p) == (0.65, 0.50, 2.0, 5.0, 2.0)
    assert prm.kinetic_pressure is True and prm.include_f4 is False


def test_flow_parameters_follow_arguments_and_model_options():
    case = apply_overrides(default_case(), ["model.kinetic_pressure=false", "model.f4=true"])
    prm = case.flow_parameters(theta_deg=17.0, H_over_d=35)
    assert prm.A == 35.0
    assert prm.B == pytest.approx(math.tan(math.radians(17.0)), rel=1e-14)
    assert prm.kinetic_pressure is False and prm.include_f4 is True
    assert case.flow.theta_deg == 16.0  # the case itself is unchanged


def test_with_flow_copies_and_validates():
    case = default_case()
    moved = case.with_flow(theta_deg=18, H_over_d=5.5)
    assert (moved.flow.theta_deg, moved.flow.H_over_d) == (18.0, 5.5)
    assert moved.base == case.base and case.flow.theta_deg == 16.0
    with pytest.raises(CaseError, match=r"^--theta: must be in \(0, 90\), got 95$"):
        case.with_flow(theta_deg=95)
    with pytest.raises(CaseError, match=r"^--hd: must be in \(0, 10000\], got 0$"):
        case.with_flow(H_over_d=0)
    with pytest.raises(CaseError, match=r"^--theta: expected a number, got boolean true$"):
        case.with_flow(theta_deg=True)


# --------------------------------------------------------------------------
# SI spellings
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "key, value, field, expected",
    [
        ("diameter_mm", 1.0, "diameter_cm", 0.1),
        ("diameter_m", 0.001, "diameter_cm", 0.1),
        ("particle_density_kg_m3", 2900, "particle_density_g_cm3", 2.9),
        ("friction_coefficient_Pa", 0.05, "friction_coefficient_dyn_cm2", 0.5),
        ("gravity_m_s2", 9.81, "gravity_cm_s2", 981.0),
    ],
)
def test_si_spellings_convert_to_cgs(tmp_path, key, value, field, expected):
    material = {k: v for k, v in CUSTOM_MATERIAL.items() if k != field}
    material[key] = value
    case = load_case(write(tmp_path, edited({"material": material})))
    assert getattr(case.material, field) == pytest.approx(expected, rel=1e-15)


def test_si_spelling_on_a_preset_equal_to_it_is_not_a_modification(tmp_path):
    case = load_case(write(tmp_path, edited({"material.diameter_mm": 1.0})))
    assert case.material == TABLE2_MATERIAL


def test_two_spellings_of_one_quantity_is_an_error(tmp_path):
    path = write(tmp_path, edited({"material.diameter_cm": 0.1, "material.diameter_mm": 1.0}))
    with pytest.raises(CaseError) as exc:
        load_case(path)
    msg = str(exc.value)
    assert msg.startswith(f"{path}: material.diameter_mm: conflicts with material.diameter_cm")
    assert "'diameter_m'" in msg


# --------------------------------------------------------------------------
# Validation messages
# --------------------------------------------------------------------------

ERRORS = [
    # unknown names, with difflib suggestions
    ("unknown-key", {"model.kinetc_pressure": True}, "model.kinetc_pressure",
     "unknown key (did you mean 'model.kinetic_pressure'?)"),
    ("unknown-material-key", {"material.diameter_cn": 0.1}, "material.diameter_cn",
     "did you mean 'material.diameter_cm'?"),
    ("unknown-section", {"modle.f4": True}, "modle", "unknown section 'modle' (did you mean 'model'?)"),
    ("unknown-top-level-key", {"nmae": "x"}, "nmae", "did you mean 'name'?"),
    # wrong types
    ("number-got-string", {"flow.theta_deg": "abc"}, "flow.theta_deg",
     "expected a number, got string 'abc'"),
    ("number-got-bool", {"flow.H_over_d": True}, "flow.H_over_d", "expected a number, got boolean true"),
    ("integer-got-float", {"numerics.grid_points": 81.0}, "numerics.grid_points",
     "expected an integer, got number 81.0"),
    ("integer-got-bool", {"numerics.max_iterations": True}, "numerics.max_iterations",
     "expected an integer, got boolean true"),
    ("bool-got-int", {"model.f4": 1}, "model.f4", "expected true or false, got integer 1"),
    ("string-got-number", {"numerics.start": 1}, "numerics.start", "expected a string, got integer 1"),
    ("sweep-item-not-number", {"sweep.theta_deg": [16, "x"]}, "sweep.theta_deg",
     "item 1: expected a number, got string 'x'"),
    ("section-not-table", {"flow": 3}, "flow", "expected a table"),
    # ranges
    ("e_p-zero", {"material.restitution": 0.0}, "material.restitution", "must be in (0, 1], got 0.0"),
    ("e_p-above-one", {"material.restitution": 1.2}, "material.restitution", "must be in (0, 1], got 1.2"),
    ("e_w-zero", {"base.wall_restitution": 0}, "base.wall_restitution", "must be in (0, 1], got 0"),
    ("e_w-above-one", {"base.wall_restitution": 1.5}, "base.wall_restitution", "must be in (0, 1]"),
    ("phi_prime-negative", {"base.specularity": -0.1}, "base.specularity", "must be in [0, 1], got -0.1"),
    ("phi_prime-above-one", {"base.specularity": 1.1}, "base.specularity", "must be in [0, 1], got 1.1"),
    ("delta-90", {"base.wall_friction_angle_deg": 90}, "base.wall_friction_angle_deg", "must be in [0, 90)"),
    ("phi-zero", {"material.internal_friction_angle_deg": 0}, "material.internal_friction_angle_deg",
     "must be in (0, 90)"),
    ("theta-zero", {"flow.theta_deg": 0}, "flow.theta_deg", "must be in (0, 90), got 0"),
    ("theta-90", {"flow.theta_deg": 90.0}, "flow.theta_deg", "must be in (0, 90), got 90.0"),
    ("theta-95", {"flow.theta_deg": 95}, "flow.theta_deg", "must be in (0, 90), got 95"),
    ("theta-nan", {"flow.theta_deg": float("nan")}, "flow.theta_deg", "expected a finite number"),
    ("hd-zero", {"flow.H_over_d": 0}, "flow.H_over_d", "must be in (0, 10000], got 0"),
    ("hd-negative", {"flow.H_over_d": -5.0}, "flow.H_over_d", "must be in (0, 10000], got -5.0"),
    ("d-zero", {"material.diameter_cm": 0.0}, "material.diameter_cm", "must be > 0"),
    ("d-mm-negative", {"material.diameter_mm": -1}, "material.diameter_mm", "must be > 0, got -1"),
    ("rho_p-negative", {"material.particle_density_g_cm3": -2.9}, "material.particle_density_g_cm3",
     "must be > 0"),
    ("nu0-above-fcc", {"material.close_packing": 0.8}, "material.close_packing",
     "must be in (0, 0.7405], got 0.8"),
    ("nu_min-above-nu0", {"material.friction_onset": 0.7}, "material.friction_onset",
     "friction_onset (nu_min = 0.7) must be less than close_packing (nu0 = 0.65)"),
    ("nu_min-equal-nu0", {"material.friction_onset": 0.65}, "material.friction_onset",
     "(nu_min = 0.65) must be less than close_packing (nu0 = 0.65)"),
    ("alpha-negative", {"material.anisotropy": -1}, "material.anisotropy", "must be >= 0"),
    ("Fr-negative", {"material.friction_coefficient_dyn_cm2": -0.5},
     "material.friction_coefficient_dyn_cm2", "must be >= 0"),
    ("n-zero", {"material.friction_exponent_n": 0}, "material.friction_exponent_n", "must be > 0"),
    ("g-zero", {"material.gravity_cm_s2": 0}, "material.gravity_cm_s2", "must be > 0"),
    ("grid-too-small", {"numerics.grid_points": 2}, "numerics.grid_points", "must be in [3, 20001], got 2"),
    ("tolerance-zero", {"numerics.tolerance": 0.0}, "numerics.tolerance", "must be in [1e-13, 1e-06]"),
    ("iterations-zero", {"numerics.max_iterations": 0}, "numerics.max_iterations", "must be in [1, 10000]"),
    ("smoothing-negative", {"numerics.lock_smoothing": -1e-3}, "numerics.lock_smoothing", "must be in [0, 0.1]"),
    ("start-unknown", {"numerics.start": "medium"}, "numerics.start",
     "must be one of 'loose', 'dense', got 'medium'"),
    ("method-unknown", {"numerics.method": "gauss-seidel"}, "numerics.method", "must be one of 'newton'"),
    ("free-surface-unknown", {"model.free_surface": "open"}, "model.free_surface",
     "must be one of 'force-balance'"),
    ("sweep-theta-out-of-range", {"sweep.theta_deg": [16, 95]}, "sweep.theta_deg",
     "every value must be in (0, 90), got 95.0"),
    ("sweep-range-bad-step", {"sweep.theta_deg": "15:18:0"}, "sweep.theta_deg", "step must be > 0"),
    ("sweep-hd-order", {"sweep.H_over_d_min": 10.0, "sweep.H_over_d_max": 5.0}, "sweep.H_over_d_max",
     "H_over_d_max (5.0) must be greater than H_over_d_min (10.0)"),
    ("empty-directory", {"output.directory": " "}, "output.directory", "must not be empty"),
    # presets
    ("unknown-base-preset", {"base.preset": "rough"}, "base.preset",
     "unknown preset 'rough' (valid: '160-grit', 'smooth-aluminium')"),
    ("unknown-material-preset", {"material.preset": "sand"}, "material.preset",
     "unknown preset 'sand' (valid: 'jnj1990-glass-beads')"),
    # missing
    ("missing-theta", {"flow.theta_deg": DELETE}, "flow.theta_deg", "missing required key"),
    ("missing-base-key", {"base": {"wall_friction_angle_deg": 12.3, "wall_restitution": 0.91}},
     "base.specularity", "missing required key (no preset given)"),
    ("missing-diameter", {"material": {k: v for k, v in CUSTOM_MATERIAL.items() if k != "diameter_cm"}},
     "material.diameter_cm", "'diameter_mm'"),
    ("missing-section", {"flow": DELETE}, "flow", "missing required section [flow]"),
]


@pytest.mark.parametrize("edits, key, fragment", [e[1:] for e in ERRORS], ids=[e[0] for e in ERRORS])
def test_validation_errors_name_file_and_key(tmp_path, edits, key, fragment):
    path = write(tmp_path, edited(edits))
    with pytest.raises(CaseError) as exc:
        load_case(path)
    msg = str(exc.value)
    assert msg.startswith(f"{path}: {key}: "), msg
    assert fragment in msg, msg
    assert "\n" not in msg
    assert path.name in msg


def test_invalid_toml(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[flow]\ntheta_deg = = 16\n", encoding="utf-8")
    with pytest.raises(CaseError) as exc:
        load_case(path)
    msg = str(exc.value)
    assert msg.startswith(f"{path}: not valid TOML: ")
    assert "line 2" in msg and "\n" not in msg


def test_missing_file(tmp_path):
    path = tmp_path / "nowhere.toml"
    with pytest.raises(CaseError, match="no such file") as exc:
        load_case(path)
    assert str(exc.value) == f"{path}: no such file"


def test_allowed_values_are_read_from_the_module_tuples(tmp_path, monkeypatch):
    monkeypatch.setattr(case_mod.schema, "SOLVER_METHODS", ("newton", "arclength"))  # where validation reads it
    case = load_case(write(tmp_path, edited({"numerics.method": "arclength"})))
    assert case.numerics.method == "arclength"


# --------------------------------------------------------------------------
# Overrides
# --------------------------------------------------------------------------


def test_overrides_happy_path():
    case = apply_overrides(
        default_case(),
        ["model.kinetic_pressure=false", "model.f4=true", "base.preset=160-grit", "flow.theta_deg=17.5"],
    )
    assert case.model == ModelOptions(kinetic_pressure=False, f4=True)
    assert case.base == TABLE2_ROUGH
    assert case.flow.theta_deg == 17.5 and case.flow.H_over_d == 20.0
    assert case.material == TABLE2_MATERIAL
    assert case.source == "<built-in>"


def test_override_of_a_preset_value_and_of_a_unit_spelling():
    base = load_case(CASES / "jnj1990-smooth.toml")
    case = apply_overrides(base, ["base.wall_restitution=0.85", "material.diameter_mm=2",
                                  "numerics.grid_points=81", "sweep.theta_deg=16:17:0.5"])
    assert case.base == dataclasses.replace(TABLE2_SMOOTH, name="smooth-aluminium (modified)",
                                            wall_restitution=0.85)
    assert case.material.diameter_cm == pytest.approx(0.2)
    assert case.material.preset == "jnj1990-glass-beads (modified)"
    assert case.numerics.grid_points == 81
    assert case.sweep.theta_deg == (16.0, 16.5, 17.0)
    # Keys set before a preset in the same call survive the new preset.
    kept = apply_overrides(base, ["base.specularity=0.45", "base.preset=160-grit"])
    assert kept.base == Base("160-grit (modified)", 15.0, 0.80, 0.45)


def test_override_of_a_string_key_takes_the_text():
    case = apply_overrides(default_case(), ["output.directory=2024", "name=run 7"])
    assert case.output.directory == "2024"
    assert case.name == "run 7"


BAD_OVERRIDES = [
    ("model.f4=maybe", "model.f4", "expected true or false, got string 'maybe'"),
    ("flow.theta_deg=95", "flow.theta_deg", "must be in (0, 90), got 95"),
    ("model.kinetc_pressure=true", "model.kinetc_pressure", "did you mean 'model.kinetic_pressure'?"),
    ("modle.f4=true", "modle.f4", "did you mean 'model'?"),
    ("base.preset=rough", "base.preset", "(valid: '160-grit', 'smooth-aluminium')"),
    ("numerics.grid_points=81.0", "numerics.grid_points", "expected an integer, got number 81.0"),
    ("material.close_packing=0.4", "material.close_packing", "(nu_min = 0.5) must be less than close_packing (nu0 = 0.4)"),
]


@pytest.mark.parametrize("assignment, key, fragment", BAD_OVERRIDES)
def test_bad_overrides_name_the_override(assignment, key, fragment):
    with pytest.raises(CaseError) as exc:
        apply_overrides(load_case(CASES / "jnj1990-smooth.toml"), [assignment])
    msg = str(exc.value)
    assert msg.startswith(f"--set {key}: "), msg
    assert fragment in msg and "\n" not in msg


@pytest.mark.parametrize("assignment", ["flow.theta_deg", "=5", ".x=1", "flow.=1", "a.b.c=1", "theta=5"])
def test_malformed_assignment(assignment):
    with pytest.raises(CaseError) as exc:
        apply_overrides(default_case(), [assignment])
    assert str(exc.value) == f"--set: expected section.key=value, got {assignment!r}"


def test_override_and_file_give_the_same_theta_message(tmp_path):
    path = write(tmp_path, edited({"flow.theta_deg": 95}))
    with pytest.raises(CaseError) as from_file:
        load_case(path)
    with pytest.raises(CaseError) as from_set:
        apply_overrides(default_case(), ["flow.theta_deg=95"])
    assert str(from_file.value).removeprefix(f"{path}: flow.theta_deg: ") == \
        str(from_set.value).removeprefix("--set flow.theta_deg: ")


# --------------------------------------------------------------------------
# Writing cases back out
# --------------------------------------------------------------------------

ROUND_TRIPS = {
    "default": lambda: default_case(),
    "rough": lambda: load_case(CASES / "jnj1990-rough.toml"),
    "modified": lambda: apply_overrides(default_case(), ["base.wall_restitution=0.85",
                                                         "material.friction_coefficient_Pa=0.1",
                                                         "model.kinetic_pressure=false"]),
    "custom": lambda: apply_overrides(default_case(), ["sweep.theta_deg=[]", "numerics.start=dense"]),
}


@pytest.mark.parametrize("which", list(ROUND_TRIPS))
def test_dump_round_trip(tmp_path, which):
    case = ROUND_TRIPS[which]()
    path = tmp_path / "out" / "resolved.toml"
    dump_case_toml(case, path)
    again = load_case(path)
    assert again.source == str(path)
    assert dataclasses.replace(again, source=case.source) == case
    assert json.loads(json.dumps(case.to_dict())) == tomllib.loads(path.read_text(encoding="utf-8"))


def test_dump_round_trip_of_a_custom_base(tmp_path):
    raw = edited({"base": {"wall_friction_angle_deg": 14.0, "wall_restitution": 0.9, "specularity": 0.5},
                  "material": CUSTOM_MATERIAL})
    case = load_case(write(tmp_path, raw, "custom.toml"))
    assert "preset" not in case.to_dict()["base"]
    dump_case_toml(case, tmp_path / "again.toml")
    assert dataclasses.replace(load_case(tmp_path / "again.toml"), source=case.source) == case


# --------------------------------------------------------------------------
# Angle lists
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, expected",
    [
        ("15:18:0.5", (15.0, 15.5, 16.0, 16.5, 17.0, 17.5, 18.0)),
        ("15:18:0.7", (15.0, 15.7, 16.4, 17.1, 17.8)),
        ("18,19,20", (18.0, 19.0, 20.0)),
        ("16", (16.0,)),
        (" 16 , 17.25 ", (16.0, 17.25)),
        ("16:16:1", (16.0,)),
        ("15:16:0.5,18", (15.0, 15.5, 16.0, 18.0)),
    ],
)
def test_parse_theta_values(text, expected):
    assert parse_theta_values(text) == expected


def test_parse_theta_values_includes_stop_within_tolerance():
    values = parse_theta_values("0.1:0.3:0.1")
    assert values == (0.1, 0.2, 0.3)
    assert parse_theta_values("10:10.9999999999999:1")[-1] == 10.9999999999999


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("", "empty"),
        ("   ", "empty"),
        ("15:18:0", "step must be > 0"),
        ("15:18:-0.5", "step must be > 0"),
        ("18:15:0.5", "greater than stop"),
        ("abc", "not a number"),
        ("15:x:1", "not a number"),
        ("18,,20", "empty item"),
        ("15:18", "start:stop:step"),
        ("15:18:1:2", "start:stop:step"),
        ("nan", "not a finite number"),
        ("0:90:1e-6", "more than"),
    ],
)
def test_parse_theta_values_rejects_malformed(text, fragment):
    with pytest.raises(ValueError, match=None) as exc:
        parse_theta_values(text)
    assert fragment in str(exc.value)


# ---------------------------------------------------------------------------
# with_free_surface: a condition together with the model options it needs
# ---------------------------------------------------------------------------

def test_with_free_surface_sets_the_options_the_condition_needs():
    reduced = apply_overrides(default_case(), ["model.kinetic_pressure=false", "model.f4=true"])
    asym = case_mod.with_free_surface(reduced, "asymptotic")
    assert (asym.model.free_surface, asym.model.kinetic_pressure, asym.model.f4) == ("asymptotic", True, False)
    assert asym.model == apply_overrides(reduced, ["model.free_surface=asymptotic", "model.kinetic_pressure=true",
                                                   "model.f4=false"]).model
    back = case_mod.with_free_surface(asym, "force-balance")  # needs nothing: the other options stay
    assert (back.model.free_surface, back.model.kinetic_pressure, back.model.f4) == ("force-balance", True, False)
    for name, needs in case_mod.FREE_SURFACE_NEEDS.items():  # the cross-check refuses what the table requires
        assert name in case_mod.FREE_SURFACE_CONDITIONS
        for key, value in needs.items():
            with pytest.raises(CaseError, match=f"{name}.*needs"):
                apply_overrides(asym, [f"model.free_surface={name}", f"model.{key}={str(not value).lower()}"])


def test_with_free_surface_names_its_source_in_one_line():
    with pytest.raises(CaseError) as err:
        case_mod.with_free_surface(default_case(), "no-such-surface", source="--compare-free-surface")
    assert str(err.value).startswith("--compare-free-surface model.free_surface:") and "\n" not in str(err.value)
