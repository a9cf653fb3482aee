"""data.py: reading measurement files; SI columns converted with the case's material, by hand here."""

from __future__ import annotations

import math

import pytest

import chutecli
from chutecli.data import DEFAULT_REL_ERROR, read_curve_data, read_profile_data


def test_si_columns_are_converted_with_the_material(tmp_path):
    case = chutecli.default_case()  # d = 0.1 cm, ρp = 2.9 g/cm³, g = 981 cm/s²
    path = tmp_path / "si.csv"
    path.write_text("theta_deg,holdup_kg_m2,flow_rate_kg_m_s\n16,2.9,1.0\n", encoding="utf-8")
    row = read_curve_data(path, case).frame.iloc[0]
    rho_d = 2900.0 * 0.001                                   # kg/m²: m_T* = m_T/(ρp d)
    assert row["m_T_star"] == pytest.approx(2.9 / rho_d, rel=1e-12)
    assert row["mdot_star"] == pytest.approx(1.0 / (rho_d * math.sqrt(9.81 * 0.001)), rel=1e-12)
    assert row["m_T_star_err"] == pytest.approx(DEFAULT_REL_ERROR * row["m_T_star"], rel=1e-12)


def test_numbers_in_every_ordinary_spelling_are_read(tmp_path):
    path = tmp_path / "n.csv"
    path.write_text("theta_deg,m_T_star,mdot_star\n+16,.5,1e1\n16.,5E-1,10.0\n", encoding="utf-8")
    frame = read_curve_data(path, chutecli.default_case()).frame
    assert list(frame["theta_deg"]) == [16.0, 16.0] and list(frame["m_T_star"]) == [0.5, 0.5]
    assert list(frame["mdot_star"]) == [10.0, 10.0]


def test_comments_blank_lines_bom_and_crlf(tmp_path):
    path = tmp_path / "c.csv"
    path.write_bytes(b"\xef\xbb\xbf# a comment\r\n\r\ntheta_deg,m_T_star,mdot_star\r\n16,5,10\r\n")
    ds = read_curve_data(path, chutecli.default_case())
    assert len(ds.frame) == 1 and int(ds.frame["line"].iloc[0]) == 4


def test_profiles_default_uncertainty(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("theta_deg,m_T_star,y_over_d,u_over_sqrt_gd\n16,5,1,2\n16,5,2,3\n", encoding="utf-8")
    frame = read_profile_data(path).frame
    assert list(frame["u_err"]) == [pytest.approx(0.2), pytest.approx(0.3)]
    assert set(frame["key"]) == {"m_T_star"}


def test_a_bare_quote_inside_a_field_is_text(tmp_path):
    path = tmp_path / "q.csv"
    path.write_text('theta_deg,m_T_star,mdot_star,base\n16,10,5,6" aluminium\n', encoding="utf-8")
    assert read_curve_data(path, chutecli.default_case()).frame["base"].iloc[0] == '6" aluminium'
