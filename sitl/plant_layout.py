"""The layout of the plant kernel's flat vectors (state, aux, outputs, parameters).

sitl/plant_kernel.py and sitl/plant_contact.py index the vectors with these constants;
sitl/plant.py builds them (pack_params) and reads them back.
"""

from __future__ import annotations

import math

import numpy as np

from companion.params import Params

# state vector indices
IX, IY, IPSI, IVX, IVY, IWZ, IOM1, IOM2, IFAN, IDP = range(10)
NX = 10

# aux vector: step counter, previous body acceleration (for the load transfer), track-slip
# timer, slide distance, event times (-1 until the event happens, see sitl/plant_kernel.py's
# _events)
A_CNT, A_AXP, A_AYP, A_SLIDT, A_SLIDD, A_EV_TIP, A_EV_DET, A_EV_SLID, A_EV_TSLIP = range(9)
NAUX = 9
EVENT_NAMES = ("tipped", "detached", "slid", "track_slip")
_EVENT_IDX = (A_EV_TIP, A_EV_DET, A_EV_SLID, A_EV_TSLIP)
#: the events after which the robot is no longer where its controller has it: a run ends
#: at the first of them. A slipping track alone does not end a run.
ENDING_EVENTS = ("tipped", "detached", "slid")

# output vector indices (values at the start of the last substep's force evaluation);
# the per-track pairs (O_FN1, O_FN2), (O_F1, O_F2) ... are adjacent, track 1 first
(O_FN1, O_FN2, O_FNQ, O_F1, O_F2, O_R1, O_R2, O_AXSF, O_AYSF, O_SAT1, O_SAT2,
 O_FY1, O_FY2, O_MZL1, O_MZL2, O_SFX, O_SFY, O_SMZ, O_AXK, O_AYK, O_WZD,
 O_N1RAW, O_N2RAW, O_VERR, O_FT) = range(25)
NOUT = 25

# parameter vector indices
(P_M, P_IZ, P_L, P_B, P_H, P_R, P_G, P_GC, P_GS, P_MU, P_MUD, P_MUF, P_MUT, P_MUDT,
 P_K, P_KS, P_AP, P_FANK, P_FANMAX, P_FANTAU, P_CHTAU, P_LEAKA, P_LEAKWL, P_MOTTAU,
 P_OMMAX, P_ALMAX, P_EPS, P_KLAT) = range(28)
NP = 28


def pack_params(p: Params) -> np.ndarray:
    """The flat float64 parameter vector of the kernel, packed once."""
    v = np.zeros(NP)
    v[P_M], v[P_IZ], v[P_L], v[P_B], v[P_H], v[P_R] = p.m, p.Iz, p.l, p.B, p.H, p.r
    v[P_G] = p.G
    v[P_GC] = p.G * math.cos(p.gamma)  # in-plane weight, along -Y
    v[P_GS] = p.G * math.sin(p.gamma)  # normal weight, pulling off the wall
    v[P_MU], v[P_MUD], v[P_MUF] = p.mu, p.mu_delta, p.mu_f
    v[P_MUT], v[P_MUDT], v[P_K] = p.mu_t, p.mu_delta_t, p.K_shear
    v[P_KLAT] = p.K_shear_lat
    v[P_KS] = p.k_s if math.isfinite(p.k_s) else 1e300  # d = 0: no seal load
    v[P_AP] = p.Ap
    v[P_FANK], v[P_FANMAX], v[P_FANTAU] = p.fan_k_pa_per_rpm2, p.fan_max_rpm, p.fan_tau_s
    v[P_CHTAU], v[P_LEAKA], v[P_LEAKWL] = p.chamber_tau_s, p.leak_amp, p.leak_wavelength_m
    v[P_MOTTAU], v[P_OMMAX], v[P_ALMAX] = p.motor_tau_s, p.motor_omega_max_rps, p.motor_alpha_max_rps2
    v[P_EPS] = p.slip_eps_mps
    return v
