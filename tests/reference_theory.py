"""The paper's dimensional kinetic theory in CGS, written independently of chutecli.

Lun et al. (1984) as modified by Johnson, Nott & Jackson (1990), docs/model.md §2–§4.
Shared by the tests that check chutecli's dimensionless functions and the
balances of its converged solutions.  Nothing here imports chutecli's formulas.
"""

from __future__ import annotations

import math

import numpy as np

from chutecli.model.parameters import make_flow_parameters

# ---------------------------------------------------------------------------
# Material constants, docs/model.md §2 (paper table 2, glass beads), CGS units
# ---------------------------------------------------------------------------
D_CM = 0.10  # particle diameter d [cm]
RHO_P = 2.90  # particle density ρp [g/cm³]
G = 981.0  # gravity [cm/s²]
PHI_DEG = 28.5  # internal angle of friction φ
ALPHA = 2.0  # anisotropy constant α
NU0 = 0.65  # random close packing ν0
NU_MIN = 0.50  # onset of friction ν_min
FR = 0.5  # Fr of (2.18) [dyn/cm²]
N_EXP = 5.0  # n of (2.18)
P_EXP = 2.0  # p of (2.18)
E_P = 0.91  # particle–particle restitution (table 2)
E_P_ALT = 0.80  # a second, more dissipative value

BASES = {
    "smooth": {"delta_deg": 12.3, "e_w": 0.91, "phi_w": 0.25},  # smooth aluminium
    "sandpaper": {"delta_deg": 15.0, "e_w": 0.80, "phi_w": 0.60},  # 160-grit sandpaper
}

SIN_PHI = math.sin(math.radians(PHI_DEG))

NUS = [0.001, 0.01, 0.1, 0.3, 0.45, 0.49, 0.51, 0.55, 0.6, 0.64]
ETAS = [0.5 * (1.0 + E_P), 0.5 * (1.0 + E_P_ALT)]  # η = (1 + e_p)/2
CS_STEP = 1e-30


def eta_of(e_p):
    return 0.5 * (1.0 + e_p)


# ---------------------------------------------------------------------------
# The test's own dimensional kinetic theory (docs/model.md §2–§4), CGS
# ---------------------------------------------------------------------------
def g0_ref(nu):
    """(2.16): g0 = 1/(1 − (ν/ν0)^⅓); principal complex power so complex-step works."""
    nu = np.asarray(nu)
    return 1.0 / (1.0 - (nu / NU0) ** (1.0 / 3.0))


def d_nu2g0_ref(nu):
    """d(ν² g0)/dν by complex step of the test's own ν² g0 (real ν only)."""
    z = np.asarray(nu, dtype=float) + 1j * CS_STEP
    return np.imag(z * z * g0_ref(z)) / CS_STEP


def p_c_ref(nu, T, eta, kinetic=True):
    """Collisional (+ kinetic) pressure [dyn/cm²]: ρp ν T (1 + 4ην g0), or 4ρp η ν² g0 T."""
    g0 = g0_ref(nu)
    if kinetic:
        return RHO_P * nu * T * (1.0 + 4.0 * eta * nu * g0)
    return 4.0 * RHO_P * eta * nu**2 * g0 * T


def mu_ref(nu, T, eta):
    """Collisional viscosity μ [g/(cm·s)], (2.12) with the 8/5 factors."""
    g0 = g0_ref(nu)
    pre = (2.0 + ALPHA) / 3.0 * (5.0 * RHO_P * D_CM * np.sqrt(np.pi * T) / 96.0)
    term1 = (1.0 + 8.0 / 5.0 * eta * nu * g0) * (1.0 + 8.0 / 5.0 * eta * (3.0 * eta - 2.0) * nu * g0)
    term1 = term1 / (eta * (2.0 - eta) * g0)
    term2 = 768.0 / (25.0 * np.pi) * eta * nu**2 * g0
    return pre * (term1 + term2)


def kappa_ref(nu, T, eta):
    """Pseudo-thermal conductivity κ [g/(cm·s)]."""
    g0 = g0_ref(nu)
    pre = 25.0 * RHO_P * D_CM * np.sqrt(np.pi * T) / (16.0 * eta * (41.0 - 33.0 * eta))
    term1 = (1.0 / g0 + 12.0 / 5.0 * eta * nu) * (1.0 + 12.0 / 5.0 * eta**2 * (4.0 * eta - 3.0) * nu * g0)
    term2 = 64.0 / (25.0 * np.pi) * (41.0 - 33.0 * eta) * eta**2 * nu**2 * g0
    return pre * (term1 + term2)


def lambda_ref(nu, T, eta):
    """Coefficient of ∇ν in the energy flux λ [g·cm/s³]; d(ν²g0)/dν by complex step."""
    g0 = g0_ref(nu)
    pre = 25.0 * RHO_P * D_CM * T**1.5 * np.sqrt(np.pi) / (16.0 * eta * (41.0 - 33.0 * eta))
    return (
        pre
        * (1.0 / (nu * g0) + 12.0 / 5.0 * eta)
        * (12.0 / 5.0) * eta * (2.0 * eta - 1.0) * (eta - 1.0)
        * d_nu2g0_ref(nu)
    )


def gamma_diss_ref(nu, T, eta):
    """Collisional dissipation Γ [erg/(cm³·s)] = (48/√π) η(1−η) ρp ν² g0 T^{3/2}/d."""
    return 48.0 / np.sqrt(np.pi) * eta * (1.0 - eta) * RHO_P * nu**2 * g0_ref(nu) * T**1.5 / D_CM


def wall_shear_ref(nu, T, u_sl, phi_w):
    """Collisional wall shear (2.4) S_c [dyn/cm²] = (π√3/6) φ′ (ν/ν0) ρp g0 √T u_sl."""
    return np.pi * math.sqrt(3.0) / 6.0 * phi_w * (nu / NU0) * RHO_P * g0_ref(nu) * np.sqrt(T) * u_sl


def wall_dissipation_ref(nu, T, e_w):
    """Wall dissipation (2.6) 𝒟 [erg/(cm²·s)] = (π√3/4)(1 − e_w²)(ν/ν0) ρp g0 T^{3/2}."""
    return np.pi * math.sqrt(3.0) / 4.0 * (1.0 - e_w**2) * (nu / NU0) * RHO_P * g0_ref(nu) * T**1.5


def n_f_ref(nu):
    """Frictional normal stress (2.18) [dyn/cm²]; 0 for ν ≤ ν_min."""
    nu = np.asarray(nu, dtype=float)
    on = nu > NU_MIN
    x = np.where(on, nu - NU_MIN, 0.0)
    return np.where(on, FR * x**P_EXP / (NU0 - nu) ** N_EXP, 0.0)


class Scales:
    """The scalings of docs/model.md §3 for a given inclination θ and depth H (CGS)."""

    def __init__(self, theta_deg=16.0, H_cm=2.0):
        th = math.radians(theta_deg)
        self.H = H_cm
        self.A = H_cm / D_CM
        self.B = math.tan(th)
        self.tan_theta = math.tan(th)
        self.stress = RHO_P * G * D_CM * math.cos(th)  # ρp g d cosθ
        self.temperature = G * D_CM * math.cos(th)  # g d cosθ
        self.velocity = math.sqrt(G * H_cm * math.sin(th))  # (g H sinθ)^½
        # energy flux q = κ dT/dy ~ ρp d (g d cosθ)^{3/2} / H, and its y-derivative
        self.energy_flux = RHO_P * D_CM * self.temperature**1.5 / H_cm
        self.energy_source = RHO_P * D_CM * self.temperature**1.5 / H_cm**2


def make_prm(base="smooth", theta_deg=16.0, H_cm=2.0, e_p=E_P, kinetic_pressure=True):
    b = BASES[base]
    return make_flow_parameters(
        H_over_d=H_cm / D_CM,
        theta_deg=theta_deg,
        e_p=e_p,
        e_w=b["e_w"],
        specularity=b["phi_w"],
        alpha=ALPHA,
        nu0=NU0,
        nu_min=NU_MIN,
        fr_dyn_cm2=FR,
        n=N_EXP,
        p=P_EXP,
        phi_deg=PHI_DEG,
        delta_deg=b["delta_deg"],
        rho_p_g_cm3=RHO_P,
        d_cm=D_CM,
        g_cm_s2=G,
        kinetic_pressure=kinetic_pressure,
    )


