"""The paper's reported test figures (its Tables 2 and 3), cited beside ours in the report
and the README. They are the paper's numbers, not measurements of this project: LMDrive's
1,494 test routes, the paper's recipe, three seeds."""

from __future__ import annotations

from typing import NamedTuple


class PaperMain(NamedTuple):
    """A row of the paper's main table (mean over three seeds)."""

    ade: float
    fde: float
    rel_fde_reduction: float | None  # seed-wise, against the plain baseline (fraction)


class PaperPaired(NamedTuple):
    """A row of the paper's route-paired table (ΔFDE = FDE_plain − FDE_row, metres)."""

    mean: float
    median: float
    ci_low: float
    ci_high: float
    wins: int


PAPER_TEST_ROUTES = 1494
PAPER_MAIN: dict[str, PaperMain] = {
    "plain_wp": PaperMain(0.846, 1.815, None),
    "fwd_final": PaperMain(0.864, 1.848, -0.0181),
    "shuffled_teacher": PaperMain(0.817, 1.772, 0.0239),
    "wp_student": PaperMain(0.803, 1.716, 0.0548),
    "wp_student_teacher": PaperMain(0.802, 1.716, 0.0546),
    "ru_sidecar": PaperMain(0.608, 1.223, 0.326),
    "ru_no_dyn": PaperMain(0.921, 1.797, 0.0099),
    "ru_no_sel": PaperMain(0.89, 1.74, 0.0413),
    "ru_sidecar_teacher": PaperMain(0.594, 1.186, 0.347),
    "oracle_selected": PaperMain(0.561, 1.146, 0.3684),
    "sim_state_dyn": PaperMain(0.103, 0.174, 0.9042),
}
PAPER_PAIRED: dict[str, PaperPaired] = {
    "fwd_final": PaperPaired(-0.034, -0.021, -0.042, -0.025, 641),
    "shuffled_teacher": PaperPaired(0.033, 0.078, 0.013, 0.053, 897),
    "wp_student": PaperPaired(0.132, 0.148, 0.113, 0.149, 1069),
    "wp_student_teacher": PaperPaired(0.112, 0.142, 0.094, 0.130, 1047),
    "ru_sidecar": PaperPaired(0.854, 0.806, 0.823, 0.885, 1445),
    "ru_sidecar_teacher": PaperPaired(0.891, 0.823, 0.861, 0.922, 1448),
    "oracle_selected": PaperPaired(0.642, 0.611, 0.610, 0.674, 1360),
    "sim_state_dyn": PaperPaired(1.979, 1.991, 1.937, 2.022, 1494),
}
# FDE reduction of each RU-sidecar row against its matched control (the paper's text).
PAPER_VS_CONTROL = {"ru_sidecar": 0.287, "ru_sidecar_teacher": 0.309}
