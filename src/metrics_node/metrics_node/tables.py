"""Markdown and LaTeX tables laid out like the paper's Tables I-II and III.

Tables I-II (one per dataset): per estimator a header row, then one row per object with the
median rotation, translation, ADD(-S), MSSD and MSPD errors, the 90th percentile of the
translation error and the success rate of each gripper. The pose errors do not depend on
the gripper; they are taken from the parallel-gripper cell when there is one (else the
first gripper's). Table III: AUC of rotation, translation, ADD(-S) and MSSD per gripper,
the smallest of each gripper's four in bold (the paper's convention). Three decimals;
an empty cell (no data) is "-".
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from metrics_node.aggregate import GRIPPER_ORDER, SummaryRow
from grasp_eval_core.object_names import object_name

DATASET_TITLES = {"ycbv": "YCB-V", "lmo": "LM-O", "tless": "T-LESS", "lm": "LM"}
ESTIMATOR_TITLES = {"dope": "DOPE", "ncf": "NCF", "epos": "EPOS", "gdrnpp": "GDRNPP",
                    "zebrapose": "ZebraPose", "megapose": "MegaPose"}

ERROR_COLUMNS: tuple[tuple[str, str], ...] = (
    ("Rot. Err. (deg)", "re_med_deg"),
    ("Trans. Err. (mm)", "te_med_mm"),
    ("90th perc. Tr. Err. (mm)", "te_p90_mm"),
    ("ADD(-S) (mm)", "add_s_med_mm"),
    ("MSSD (mm)", "mssd_med_mm"),
    ("MSPD (pixels)", "mspd_med_px"),
)
AUC_COLUMNS: tuple[tuple[str, str], ...] = (
    ("AUC Rot. Err.", "auc_re"),
    ("AUC Trans. Err.", "auc_te"),
    ("AUC ADD(-S)", "auc_add_s"),
    ("AUC MSSD", "auc_mssd"),
)


def dataset_title(dataset: str) -> str:
    return DATASET_TITLES.get(dataset.lower(), dataset)


def estimator_title(estimator: str) -> str:
    return ESTIMATOR_TITLES.get(estimator.lower(), estimator)


def gripper_title(gripper: str) -> str:
    return gripper.capitalize()


@dataclass
class _Object:
    obj_id: int
    by_gripper: dict[str, SummaryRow] = field(default_factory=dict)

    def errors_row(self) -> SummaryRow:
        for g in GRIPPER_ORDER:
            if g in self.by_gripper:
                return self.by_gripper[g]
        return next(iter(self.by_gripper.values()))


@dataclass
class _Layout:
    """Summary rows arranged as dataset -> estimator -> object -> gripper (input order kept)."""

    grippers: list[str]
    datasets: dict[str, dict[str, dict[int, _Object]]]


def _layout(summary: Sequence[SummaryRow]) -> _Layout:
    datasets: dict[str, dict[str, dict[int, _Object]]] = {}
    seen: list[str] = []
    for s in summary:
        objs = datasets.setdefault(s.dataset, {}).setdefault(s.estimator, {})
        objs.setdefault(s.obj_id, _Object(s.obj_id)).by_gripper[s.gripper] = s
        if s.gripper not in seen:
            seen.append(s.gripper)
    grippers = [g for g in GRIPPER_ORDER if g in seen] + [g for g in seen if g not in GRIPPER_ORDER]
    for ests in datasets.values():
        for est, objs in ests.items():
            ests[est] = dict(sorted(objs.items()))
    return _Layout(grippers, datasets)


def _num(v: float | None) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.3f}"


def _error_cells(obj: _Object, grippers: Sequence[str]) -> list[str]:
    base = obj.errors_row()
    cells = [_num(getattr(base, attr)) for _, attr in ERROR_COLUMNS]
    cells += [_num(obj.by_gripper[g].success_rate) if g in obj.by_gripper else "-" for g in grippers]
    return cells


def _auc_cells(obj: _Object, grippers: Sequence[str]) -> list[tuple[str, bool]]:
    """(text, is_best) per AUC cell; best = smallest finite AUC of that gripper."""
    cells: list[tuple[str, bool]] = []
    for g in grippers:
        row = obj.by_gripper.get(g)
        vals = [math.nan if row is None else getattr(row, attr) for _, attr in AUC_COLUMNS]
        finite = [v for v in vals if not math.isnan(v)]
        low = min(finite) if finite else None
        cells += [(_num(v), low is not None and f"{v:.3f}" == f"{low:.3f}") for v in vals]
    return cells


# --------------------------------------------------------------------------- Markdown

def _md_row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def markdown_error_tables(summary: Sequence[SummaryRow]) -> str:
    """Tables I-II: median errors and success rates, one Markdown table per dataset."""
    lay = _layout(summary)
    out: list[str] = []
    for ds, ests in lay.datasets.items():
        head = [dataset_title(ds)] + [h for h, _ in ERROR_COLUMNS] + \
            [f"Success Rate ({gripper_title(g)})" for g in lay.grippers]
        out += [f"### {dataset_title(ds)}: median errors and grasp success", "",
                _md_row(head), _md_row(["---"] + ["---:"] * (len(head) - 1))]
        for est, objs in ests.items():
            out.append(_md_row([f"**{estimator_title(est)}**"] + [""] * (len(head) - 1)))
            for obj in objs.values():
                out.append(_md_row([object_name(ds, obj.obj_id)] + _error_cells(obj, lay.grippers)))
        out.append("")
    out.append("Errors are medians except the 90th percentile of translation error; "
               "success rates are shares of trials.")
    return "\n".join(out) + "\n"


def markdown_auc_tables(summary: Sequence[SummaryRow]) -> str:
    """Table III: AUC of the cumulative failure curve per metric and gripper."""
    lay = _layout(summary)
    out: list[str] = []
    for ds, ests in lay.datasets.items():
        head = [dataset_title(ds)] + [f"{h} ({gripper_title(g)})" for g in lay.grippers
                                      for h, _ in AUC_COLUMNS]
        out += [f"### {dataset_title(ds)}: area under the cumulative failure-rate curve", "",
                _md_row(head), _md_row(["---"] + ["---:"] * (len(head) - 1))]
        for est, objs in ests.items():
            out.append(_md_row([f"**{estimator_title(est)}**"] + [""] * (len(head) - 1)))
            for obj in objs.values():
                cells = [f"**{t}**" if best else t for t, best in _auc_cells(obj, lay.grippers)]
                out.append(_md_row([object_name(ds, obj.obj_id)] + cells))
        out.append("")
    out.append("Lower is better; 0 means no failure. The smallest AUC per gripper is in bold.")
    return "\n".join(out) + "\n"


def markdown_tables(summary: Sequence[SummaryRow]) -> str:
    """Both Markdown tables, errors first."""
    return markdown_error_tables(summary) + "\n" + markdown_auc_tables(summary)


# --------------------------------------------------------------------------- LaTeX

_TEX_ESCAPES = str.maketrans({"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "_": r"\_",
                              "#": r"\#", "$": r"\$", "{": r"\{", "}": r"\}"})


def _tex(text: str) -> str:
    return text.translate(_TEX_ESCAPES)


def _stack(label: str) -> str:
    """Column header over two lines like the paper's: the unit (or the rest) goes below."""
    cut = label.rfind(" (") if " (" in label else label.find(" ")
    first, rest = (label, "") if cut < 0 else (label[:cut], label[cut + 1:])
    return r"\begin{tabular}{@{}c@{}}" + _tex(first) + r" \\ " + _tex(rest) + r"\end{tabular}"


def latex_error_tables(summary: Sequence[SummaryRow]) -> str:
    """Tables I-II as LaTeX ``tabular`` environments (needs no package beyond LaTeX)."""
    lay = _layout(summary)
    ncol = len(ERROR_COLUMNS) + len(lay.grippers)
    spec = "l|ccc|ccc|" + "c" * len(lay.grippers)
    out: list[str] = []
    for ds, ests in lay.datasets.items():
        heads = [_stack(h) for h, _ in ERROR_COLUMNS] + \
            [_stack(f"Success Rate ({gripper_title(g)})") for g in lay.grippers]
        out += [r"\begin{tabular}{" + spec + "}", r"\hline",
                "    " + " &\n    ".join([_tex(dataset_title(ds))] + heads) + r" \\ \hline\hline"]
        for est, objs in ests.items():
            out.append(rf"    \textbf{{{_tex(estimator_title(est))}}} " + "&" * ncol + r" \\")
            for obj in objs.values():
                out.append(r"    \hspace{10px} " + _tex(object_name(ds, obj.obj_id)) + " & " +
                           " & ".join(_error_cells(obj, lay.grippers)) + r" \\")
            out.append(r"    \hline")
        out += [r"\end{tabular}", ""]
    return "\n".join(out)


def latex_auc_tables(summary: Sequence[SummaryRow]) -> str:
    """Table III as LaTeX: four AUC columns per gripper, best per gripper in bold."""
    lay = _layout(summary)
    n = len(AUC_COLUMNS)
    spec = "l|" + "|".join("c" * n for _ in lay.grippers)
    groups = " & ".join(rf"\multicolumn{{{n}}}{{c}}{{\textbf{{{gripper_title(g)}}}}}"
                        for g in lay.grippers)
    out = [r"\begin{tabular}{" + spec + "}", r"\hline", "    & " + groups + r" \\"]
    for ds, ests in lay.datasets.items():
        heads = [_stack(h) for _ in lay.grippers for h, _ in AUC_COLUMNS]
        out.append("    " + " &\n    ".join([_tex(dataset_title(ds))] + heads) + r" \\ \hline\hline")
        for est, objs in ests.items():
            out.append(rf"    \textbf{{{_tex(estimator_title(est))}}} " + "&" * (n * len(lay.grippers)) + r" \\")
            for obj in objs.values():
                cells = [rf"\textbf{{{t}}}" if best else t for t, best in _auc_cells(obj, lay.grippers)]
                out.append(r"    \hspace{10px} " + _tex(object_name(ds, obj.obj_id)) + " & " +
                           " & ".join(cells) + r" \\")
            out.append(r"    \hline")
    out += [r"\end{tabular}", ""]
    return "\n".join(out)


def latex_tables(summary: Sequence[SummaryRow]) -> str:
    """Both LaTeX tables, errors first, as a fragment to ``\\input`` into a document."""
    return ("% Tables I-II: medians (90th percentile for Tr. Err.), success rates\n"
            + latex_error_tables(summary) + "\n% Table III: AUC of the cumulative failure curve\n"
            + latex_auc_tables(summary))
