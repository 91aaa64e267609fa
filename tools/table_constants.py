"""The plant parameters (appendix A, table A.1) and the units the table fits are made in.

The fits in ``tools/`` are written in the units the thesis prints (bar, rpm, l/min) and
converted to SI with these factors; every physical constant comes from ``SvdpParameters``.
"""
from __future__ import annotations

from svdp_gym.plant.parameters import BAR_TO_PA, RPM_TO_RAD_S, SvdpParameters

BAR = BAR_TO_PA                  # Pa
RPM = RPM_TO_RAD_S               # rad/s per rpm
LPM = 1.0e-3 / 60.0              # m^3/s per l/min

P = SvdpParameters()             # appendix A, table A.1, with the errata of docs/model.md
D_P_REV = P.displacement_piston_m3_rev
D_R_REV = P.displacement_rod_m3_rev
A_P, A_R, ALPHA = P.piston_area_m2, P.rod_area_m2, P.area_ratio
L_C = P.stroke_m
