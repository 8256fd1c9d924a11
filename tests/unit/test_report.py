"""Tables, plots and the report / metrics commands, on small synthetic inputs."""
from __future__ import annotations

import csv
import math
import re

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from grasp_eval.cli import main as cli
from metrics_node.aggregate import summarize
from metrics_node.commands.report import write_report
from metrics_node.tables import latex_tables, markdown_auc_tables, markdown_error_tables
from grasp_eval_core.trials import TrialRow, write_trials


def make_rows(seed: int = 0, n: int = 30) -> list[TrialRow]:
    """Two estimators, two datasets, two grippers; success falls with translation error."""
    rng = np.random.default_rng(seed)
    rows = []
    for est in ("zebrapose", "gdrnpp"):
        for ds, objs in (("ycbv", (5, 12)), ("lmo", (10,))):
            for obj in objs:
                for i in range(n):
                    te = float(abs(rng.normal(0, 12)))
                    common = dict(estimator=est, dataset=ds, scene_id=48, im_id=i, obj_id=obj,
                                  gt_id=0, score=0.9, visib_fract=0.8, gt_R=np.eye(3),
                                  gt_t=np.array([0.0, 0.0, 700.0]), est_R=np.eye(3),
                                  est_t=np.array([0.0, 0.0, 700.0 + te]), re_deg=float(rng.uniform(0, 8)),
                                  te_mm=te, te_view_mm=0.9 * te, add_s_mm=te + 0.5,
                                  mssd_mm=te + 2.0, mspd_px=te / 3)
                    for grip, tol in (("parallel", 8.0), ("underactuated", 20.0)):
                        rows.append(TrialRow(gripper=grip, success=te < tol, **common))
    return rows


def test_write_report_writes_every_artefact(tmp_path):
    rows = make_rows()
    paths = write_report(rows, tmp_path / "rep")
    assert set(paths) == {"summary", "leaderboard", "tolerance", "tables_md", "tables_tex",
                          "failure_curves_by_gripper", "failure_curves_by_estimator",
                          "success_vs_error", "view_share", "leaderboard_plot",
                          "tolerance_parallel", "tolerance_underactuated"}
    for name, path in paths.items():
        assert path.is_file() and path.parent == tmp_path / "rep", name
        if path.suffix == ".png":
            assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 20_000
    with paths["summary"].open() as f:
        assert len(list(csv.DictReader(f))) == 2 * 2 * 3  # estimators x grippers x objects


def test_report_names_each_cells_reference_grasp_kind(tmp_path):
    rows = make_rows(n=3)
    kinds = {"5 parallel": "hand-made", "5 underactuated": "synthesised", "99 parallel": "synthesised"}
    tables = write_report(rows, tmp_path / "rep", plots=False,
                          reference_grasps=kinds)["tables_md"].read_text()
    section = tables[tables.index("## Reference grasps"):]
    assert "| ycbv | 5 | parallel | hand-made |" in section
    assert "| ycbv | 5 | underactuated | synthesised |" in section
    assert "99" not in section and "| 12 |" not in section  # only cells of the rows it names
    plain = write_report(rows, tmp_path / "plain", plots=False)["tables_md"].read_text()
    assert "Reference grasps" not in plain


def test_markdown_tables_follow_the_paper_layout():
    rows = make_rows()
    rows = [r for r in rows if not (r.obj_id == 12 and r.gripper == "underactuated")]
    summary = summarize(rows)
    md = markdown_error_tables(summary)
    lines = md.splitlines()
    assert lines[0] == "### YCB-V: median errors and grasp success"  # paper order: YCB-V first
    header = lines[2]
    assert header.split(" | ")[1:4] == ["Rot. Err. (deg)", "Trans. Err. (mm)", "90th perc. Tr. Err. (mm)"]
    assert header.endswith("Success Rate (Parallel) | Success Rate (Underactuated) |")
    zebra = lines.index("| **ZebraPose** |  |  |  |  |  |  |  |  |")
    assert lines.index("| **GDRNPP** |  |  |  |  |  |  |  |  |") < zebra  # the paper's order
    cell = next(s for s in summary if (s.estimator, s.obj_id, s.gripper) == ("zebrapose", 5, "parallel"))
    und = next(s for s in summary if (s.estimator, s.obj_id, s.gripper) == ("zebrapose", 5, "underactuated"))
    mustard = next(line for line in lines[zebra:] if line.startswith("| Mustard bottle"))
    cells = mustard.strip("| ").split(" | ")
    assert cells[1:] == [f"{cell.re_med_deg:.3f}", f"{cell.te_med_mm:.3f}", f"{cell.te_p90_mm:.3f}",
                         f"{cell.add_s_med_mm:.3f}", f"{cell.mssd_med_mm:.3f}",
                         f"{cell.mspd_med_px:.3f}", f"{cell.success_rate:.3f}",
                         f"{und.success_rate:.3f}"]
    bleach = next(line for line in lines if line.startswith("| Bleach"))
    assert bleach.endswith(" | - |")  # no underactuated trials: empty cell
    assert "| Egg box |" in md and "### LM-O" in md


def test_auc_table_bolds_the_smallest_auc_per_gripper():
    summary = summarize(make_rows())
    md = markdown_auc_tables(summary)
    row = next(line for line in md.splitlines() if line.startswith("| Mustard bottle"))
    cells = row.strip("| ").split(" | ")[1:]
    assert len(cells) == 8
    s = next(x for x in summary if (x.estimator, x.obj_id, x.gripper) == ("gdrnpp", 5, "parallel"))
    values = [s.auc_re, s.auc_te, s.auc_add_s, s.auc_mssd]
    best = min(values)
    for text, v in zip(cells[:4], values):
        assert text == (f"**{v:.3f}**" if f"{v:.3f}" == f"{best:.3f}" else f"{v:.3f}")


def test_latex_tables_are_well_formed():
    tex = latex_tables(summarize(make_rows()))
    assert tex.count(r"\begin{tabular}") == tex.count(r"\end{tabular}")
    assert tex.count("{") == tex.count("}")
    rows = [line for line in tex.splitlines() if line.strip().startswith(r"\hspace{10px}")]
    assert len(rows) == 2 * 2 * 3  # (estimators x objects) in Tables I-II and again in III
    widths = {line.count(" & ") for line in rows}
    assert widths == {8}  # 8 value columns either way
    assert r"\hspace{10px} Mustard bottle &" in tex and r"\textbf{ZebraPose}" in tex


def test_report_command(tmp_path, capsys):
    trials = tmp_path / "trials.csv"
    write_trials(trials, make_rows(n=12))
    assert cli(["report", str(trials), "--out", str(tmp_path / "out"), "--no-plots"]) == 0
    out = capsys.readouterr()
    assert out.out.startswith("### YCB-V: median errors and grasp success")
    assert "area under the cumulative failure-rate curve" in out.out
    assert (tmp_path / "out" / "tables.tex").is_file()
    assert not list((tmp_path / "out").glob("*.png"))


def test_report_of_no_trials_is_a_clear_error(tmp_path, capsys):
    trials = tmp_path / "empty.csv"
    write_trials(trials, [])
    assert cli(["report", str(trials), "--out", str(tmp_path / "out")]) == 2
    assert "no trials to report" in capsys.readouterr().err


def test_metrics_command_on_the_demo_dataset(tmp_path, capsys):
    from grasp_eval_core.bop import BopDataset
    from grasp_eval_core.demo_dataset import make_demo_dataset

    root = make_demo_dataset(tmp_path / "data", n_scenes=1, images_per_scene=2)
    ds = BopDataset(root)
    shift = np.array([6.0, 0.0, 8.0])  # 10 mm
    spin = Rotation.from_rotvec(np.radians(4.0) * np.array([1.0, 0.0, 0.0])).as_matrix()
    lines = ["scene_id,im_id,obj_id,score,R,t,time"]
    expected = {}
    for im_id in ds.image_ids(48):
        for k, g in enumerate(ds.gt(48, im_id)):
            R = g.R @ spin if k == 0 else g.R  # first instance rotated, the others shifted
            t = g.t_mm if k == 0 else g.t_mm + shift
            lines.append(f"48,{im_id},{g.obj_id},0.9,{' '.join(repr(float(v)) for v in R.ravel())},"
                         f"{' '.join(repr(float(v)) for v in t)},0.1")
            expected[(im_id, g.gt_id)] = (k, g.visib_fract)
    lines.append("48,1,2,0.1,1 0 0 0 1 0 0 0 1,0 0 900,0.1")  # a second object-2 estimate
    results = tmp_path / "est_ycbv-test.csv"
    results.write_text("\n".join(lines) + "\n")
    out = tmp_path / "metrics.csv"
    assert cli(["metrics", "--dataset", str(root), "--results", str(results),
                "--min-visib", "0.5", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    with out.open() as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["scene_id", "im_id", "obj_id", "gt_id", "score", "re_deg", "te_mm",
                             "te_view_mm", "add_s_mm", "mssd_mm", "mspd_px"]
    n_visible = sum(1 for _, v in expected.values() if v is None or v >= 0.5)
    assert len(rows) == n_visible and f"{n_visible} matched GT instances" in err
    assert "1 false positives" in err
    for r in rows:
        k, _ = expected[(int(r["im_id"]), int(r["gt_id"]))]
        if k == 0:
            assert float(r["re_deg"]) == pytest.approx(4.0) and float(r["te_mm"]) == 0.0
            assert float(r["mssd_mm"]) > 0.0
        else:
            assert float(r["re_deg"]) == pytest.approx(0.0, abs=1e-5)
            for col in ("te_mm", "add_s_mm", "mssd_mm"):  # none of the proxies is symmetric
                assert float(r[col]) == pytest.approx(10.0), col
            assert 0.0 < float(r["te_view_mm"]) <= 10.0 and float(r["mspd_px"]) > 0.0
        assert not any(math.isnan(float(r[c])) for c in list(r)[5:])
    # Full precision, not rounded for display.
    assert any(len(re.sub(r"^-?\d+\.", "", r["te_view_mm"])) > 6 for r in rows)
