"""The thesis's result tables as data: Table 3.2 (controllers) and Tables 4.1–4.4 (filters).

Every runner of :mod:`baselines` prints its numbers beside these, and the tests check
the transcription against these objects (nobody re-declares them).

* :data:`TABLE3_2`: RMS formation errors of the thesis's controllers 1–4 (§3.3.3),
  ``TABLE3_2[profile | "avg"][controller] = (e_d [m], e_β [deg], e_θ [deg])``; its
  "formation error" column is the plain mean of the three. :data:`TABLE3_2_PROFILES`
  are the project's leader profiles standing for the thesis's profiles 1–3 (Fig. 3.13),
  and :data:`TABLE3_2_CONTROLLER` names the expert of each thesis controller.
* :data:`TABLES4`: RMS errors of the estimated leader state (§4.3–4.5),
  ``TABLES4[profile | "avg"][filter] = (v [m/s], ω [rad/s], d [m], β [rad], θ [rad])``
  for the EKF (Table 4.1), UKF (4.2), CDKF (4.3) and SPPF (4.4); its columns are
  :data:`TABLES4_COLUMNS`, the five profiles v^cω^c, v^dω^c, v^cω^d, v^dω^d, Mix under
  the project's names, then the thesis's average.
"""

from __future__ import annotations

__all__ = [
    "TABLE3_2",
    "TABLE3_2_CONTROLLER",
    "TABLE3_2_PROFILES",
    "TABLES4",
    "TABLES4_COLUMNS",
    "TABLES4_PROFILES",
]

#: Leader profiles of Table 3.2: the thesis's profiles 1–3, in its order.
TABLE3_2_PROFILES: tuple[str, ...] = ("vc_wc", "vc_wd", "vd_wd")
#: The thesis's label of each expert that implements one of its controllers 1–4.
TABLE3_2_CONTROLLER: dict[str, str] = {
    "approx_linearization": "controller 1",  # §3.2.2
    "lyapunov": "controller 2",  # §3.2.3
    "static_fl": "controller 3",  # §3.3.1
    "dynamic_fl": "controller 4",  # §3.3.2
}
#: Table 3.2 as transcribed: (e_d [m], e_β [deg], e_θ [deg]) for the profile average
#: ("avg") and profile 1 ("vc_wc").
TABLE3_2: dict[str, dict[str, tuple[float, float, float]]] = {
    "avg": {
        "controller 1": (0.1434, 4.9954, 15.9731),
        "controller 2": (0.3104, 6.3987, 16.1626),
        "controller 3": (0.2185, 3.7444, 16.5192),
        "controller 4": (0.3013, 4.4092, 16.2551),
    },
    "vc_wc": {
        "controller 1": (0.0533, 2.5741, 18.3964),
        "controller 2": (0.0718, 3.2726, 18.2408),
        "controller 3": (0.0128, 0.8470, 19.0622),
        "controller 4": (0.0166, 1.0526, 18.6247),
    },
}

#: Leader profiles of Tables 4.1–4.4, in the thesis's column order.
TABLES4_PROFILES: tuple[str, ...] = ("vc_wc", "vd_wc", "vc_wd", "vd_wd", "mix")
#: Column order of Tables 4.1–4.4: the profiles, then the thesis's Average_error.
TABLES4_COLUMNS: tuple[str, ...] = (*TABLES4_PROFILES, "avg")
#: Tables 4.1–4.4 as printed: rows v, ω, d, β, θ; columns :data:`TABLES4_COLUMNS`. Each
#: printed average is the mean of its five profiles to < 0.4 % (the EKF's are rounded
#: further).
_PRINTED4: dict[str, tuple[tuple[float, ...], ...]] = {
    "ekf": (  # Table 4.1
        (9.1e-3, 0.0136, 0.0333, 0.0604, 0.0399, 0.0313),
        (5.136e-4, 2.0036e-4, 4e-3, 6.2e-3, 4.6e-3, 3.1e-3),
        (0.0330, 0.0355, 0.1098, 0.1789, 0.1246, 0.0964),
        (0.0170, 0.0177, 0.1899, 0.3069, 0.2161, 0.15),
        (6.3e-3, 4.7e-3, 0.1466, 0.2170, 0.1586, 0.107),
    ),
    "ukf": (  # Table 4.2
        (8.9e-3, 0.014, 0.0336, 0.0603, 3.92e-2, 0.0312),
        (2.0474e-4, 3.6084e-4, 3.9e-3, 6.1e-3, 4.41e-3, 2.995e-3),
        (0.0344, 0.031, 0.105, 0.1629, 1.235e-1, 0.09136),
        (0.0171, 0.0173, 0.179, 0.3086, 0.2142, 0.14724),
        (5.7e-3, 4.5e-3, 0.144, 0.2160, 0.1581, 0.10566),
    ),
    "cdkf": (  # Table 4.3
        (8.6e-3, 0.014, 0.0337, 0.0604, 3.99e-2, 0.03132),
        (2.1714e-4, 3.9e-4, 3.9e-3, 6.1e-3, 4.6e-3, 3.041e-3),
        (0.0317, 0.0339, 0.1115, 0.1729, 1.247e-1, 0.09494),
        (0.0148, 0.0163, 0.186, 0.3088, 0.2185, 0.14888),
        (6.1e-3, 3.9e-3, 0.1475, 0.2179, 0.1586, 0.1068),
    ),
    "sppf": (  # Table 4.4
        (0.0106, 0.0148, 0.05, 0.0673, 0.0662, 0.04178),
        (4.0076e-4, 8.4007e-4, 4.2e-3, 6.4e-3, 5.2e-3, 3.4081e-3),
        (0.0336, 0.0394, 0.1709, 0.167, 0.1853, 0.11924),
        (0.0175, 0.0185, 0.3092, 0.31, 0.3217, 0.19538),
        (6.7e-3, 7.8e-3, 0.1985, 0.22, 0.2434, 0.13528),
    ),
}
#: Tables 4.1–4.4 by column: ``TABLES4[profile | "avg"][filter] = (v, ω, d, β, θ)``.
TABLES4: dict[str, dict[str, tuple[float, float, float, float, float]]] = {
    col: {
        f: (rows[0][j], rows[1][j], rows[2][j], rows[3][j], rows[4][j])
        for f, rows in _PRINTED4.items()
    }
    for j, col in enumerate(TABLES4_COLUMNS)
}
