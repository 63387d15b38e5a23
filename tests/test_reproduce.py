"""``qpik reproduce --quick``: outputs exist, are valid, documented, and their data make sense.

One quick run per test session (``reproduced`` fixture, ~45 s on 2 cores); every test reads its
outputs. Tolerances: limits are checked with the relative slack of :mod:`qpik.sim.metrics`
(1e-9 of the limit), the QP/closed-form equivalence with docs/design.md §4's 1e-6 rad/s.
"""

from __future__ import annotations

import json
import subprocess
import sys
import types
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.image as mpimg
import numpy as np
import pytest

from qpik.commands import reproduce as rp
from qpik.errors import ConfigError
from qpik.sim import report, results_json

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
EXPECTED_FIGURES = {
    *(f"fig{i}_{w}.png" for i in range(3, 10) for w in ("paper", "all")),
    "table3_damping.png",
    "qp_vs_closed_form.png",
    "monte_carlo.png",
}
#: one row per claim of the paper (the issue's list, plus the abstract's 1e-3 mm)
EXPECTED_CLAIMS = (
    "fk_q_home",
    "mismatch_78_9",
    "lm_spike_12_5",
    "cold_start_velocity_0_18",
    "reduction_98",
    "max_accel_5_2",
    "quintic_wandering_14_2",
    "convergence_0_1mm",
    "tracking_0_04mm",
    "manipulability_0_12_0_35",
    "manipulability_range_tracking",
    "table3_lambda_1e-4",
    "table3_lambda_1e-3",
    "table3_lambda_1e-2",
    "table3_lambda_1e-1",
    "cold_start_time_15_5ms",
    "tracking_step_3_2ms",
    "flops_850",
)
LIMIT_SLACK = 1 + 1e-9
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def reproduced(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """Run ``qpik reproduce --quick --out TMP`` once; return the folder and results.json."""
    out = tmp_path_factory.mktemp("reproduce")
    cmd = [sys.executable, "-m", "qpik.cli", "reproduce", "--quick", "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    (out / "stderr.txt").write_text(proc.stderr)  # not a terminal: the progress lines
    return out, json.loads((out / "results.json").read_text())


def test_progress_lines_without_a_terminal(reproduced: tuple[Path, dict[str, Any]]) -> None:
    """stderr is a pipe: one line as each experiment starts and one as it ends, with its time."""
    out, res = reproduced
    lines = (out / "stderr.txt").read_text().splitlines()
    names = list(res["experiments"])
    assert names == list(rp.EXPERIMENTS)
    for k, name in enumerate(names, start=1):
        status = res["experiments"][name]["status"]
        start = f"qpik reproduce: {name} started ({k}/{len(names)})"
        end = [x for x in lines if x.startswith(f"qpik reproduce: {name} {status} in ")]
        assert start in lines and len(end) == 1, (name, lines)
        assert lines.index(start) < lines.index(end[0])
        assert f"({k}/{len(names)}, " in end[0]


def test_every_experiment_ran_or_says_why(reproduced: tuple[Path, dict[str, Any]]) -> None:
    _, res = reproduced
    exps = res["experiments"]
    assert list(exps) == list(rp.EXPERIMENTS)
    for name, e in exps.items():
        assert e["status"] in ("ok", "skipped"), (name, e)
        if e["status"] == "skipped":
            assert e["note"], name  # never skipped silently
    for name in ("paper_figures", "damping_table", "qp_vs_closed_form", "monte_carlo", "claims"):
        assert exps[name]["status"] == "ok", name


def test_figures_are_valid_pngs(reproduced: tuple[Path, dict[str, Any]]) -> None:
    out, res = reproduced
    listed = {f for e in res["experiments"].values() for f in e["figures"]}
    assert EXPECTED_FIGURES <= listed
    for name in listed:
        path = out / name
        assert path.read_bytes()[:8] == PNG_SIGNATURE, name
        img = mpimg.imread(path)
        assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 300, (name, img.shape)
        assert np.ptp(img[..., :3]) > 0.5, f"{name} is blank"


def test_report_shows_every_figure(reproduced: tuple[Path, dict[str, Any]]) -> None:
    out, res = reproduced
    text = (out / "report.md").read_text()
    for name in EXPECTED_FIGURES:
        assert f"]({name})" in text, name
    for name, e in res["experiments"].items():
        if e["status"] != "ok":
            assert e["note"] in text, name


def test_claims_md_has_every_claim(reproduced: tuple[Path, dict[str, Any]]) -> None:
    out, res = reproduced
    claims = res["claims"]
    assert set(EXPECTED_CLAIMS) <= set(claims)
    rows = [line for line in (out / "claims.md").read_text().splitlines() if line.startswith("| ")]
    verdicts = {v.value for v in report.Verdict}
    for cid in EXPECTED_CLAIMS:
        c = claims[cid]
        assert c["verdict"] in verdicts
        assert c["paper"] and c["measured"] and c["interpretation"] and c["reason"]
        matching = [
            r for r in rows if r.startswith(f"| {c['claim'].replace('|', chr(92) + '|')} |")
        ]
        assert len(matching) == 1, cid
        assert f"**{c['verdict']}**" in matching[0]
    assert sum(res["claims_summary"].values()) == len(claims)


def test_results_keys_are_documented(reproduced: tuple[Path, dict[str, Any]]) -> None:
    _, res = reproduced
    assert results_json.undocumented_keys(res) == []
    docs = (ROOT / "docs" / "results.md").read_text()
    assert docs == results_json.results_keys_markdown(), (
        "run scripts/update_readme_results.py --docs"
    )


def test_figure_data_sanity(reproduced: tuple[Path, dict[str, Any]]) -> None:
    _, res = reproduced
    m, kn = res["methods"], res["paper_figures"]["key_numbers"]
    scen = res["paper_figures"]["scenario"]
    v_max, a_max = scen["v_max_rad_s"], scen["a_max_rad_s2"]
    qp = m["qpik"]
    assert qp["peak_speed_cmd"] <= v_max * LIMIT_SLACK
    assert qp["peak_accel_cmd"] <= a_max * LIMIT_SLACK
    assert qp["over_limits"]["velocity_commanded"] == 0
    assert qp["over_limits"]["acceleration_commanded"] == 0
    assert qp["sync_time"] is not None
    # the LM baseline's first-step spike exceeds the bound (the paper's point, Fig. 4)
    assert kn["lm"]["first_step_speed"] > v_max
    assert m["lm"]["over_limits"]["velocity_commanded"] > 0
    # Fig. 3: the joint-space quintic leaves the line, qpik's transition follows it
    assert m["quintic"]["max_path_deviation"] > 10 * qp["max_path_deviation"]
    assert qp["max_path_deviation"] < 1e-3  # [m]
    # Fig. 6: the paper's static iterations reach ε = 0.1 mm within 20 iterations
    st = res["paper_figures"]["static"]["si"]
    assert st["status"] == "converged" and st["iterations"] <= 20
    assert st["errors_m"][-1] < 1e-4


def test_qp_vs_closed_form_data(reproduced: tuple[Path, dict[str, Any]]) -> None:
    _, res = reproduced
    qc = res["qp_vs_closed_form"]
    for solver, d in qc["equivalence"]["solvers"].items():
        assert d["max_abs_error"] <= 1e-6, solver
    viol = qc["violation"]
    v_max = res["paper_figures"]["scenario"]["v_max_rad_s"]
    assert viol["dls"]["metrics"]["peak_speed_cmd"] > v_max
    for form in ("qp_weighted", "qp_strict"):
        assert viol[form]["metrics"]["peak_speed_cmd"] <= v_max * LIMIT_SLACK
        assert viol[form]["metrics"]["over_limits"]["velocity_commanded"] == 0
    assert qc["priority"]["strict_never_worse_share"] == 1.0
    times = qc["step_time"]["controllers"]
    assert times["closed_form"]["ratio_to_closed_form"] == pytest.approx(1.0)


def test_table3_and_monte_carlo_data(reproduced: tuple[Path, dict[str, Any]]) -> None:
    _, res = reproduced
    rows = res["damping_table"]["rows"]
    assert set(rows) == {"mm", "m"}
    for reading, unit in (("mm", 1e-3), ("m", 1.0)):
        assert [r["lambda"] for r in rows[reading]] == [1e-4, 1e-3, 1e-2, 1e-1]
        for r in rows[reading]:
            assert r["lambda_m"] == pytest.approx(r["lambda"] * unit)
    mc = res["monte_carlo"]
    assert mc["n"] >= 1
    for s in mc["summary"].values():
        assert 0.0 <= s["success_rate"] <= s["sync_rate"] <= 1.0
    assert mc["summary"]["qpik"]["runs_over_velocity"] == 0.0


def test_fk_claim_is_the_known_fact(reproduced: tuple[Path, dict[str, Any]]) -> None:
    _, res = reproduced
    c = res["claims"]["fk_q_home"]
    assert c["verdict"] == "does not hold"
    np.testing.assert_allclose(c["data"]["x_q05_mm"], [43.98, 24.03, 103.68], atol=0.01)
    assert c["data"]["paper_point_from_base_mm"] == pytest.approx(136.2, abs=0.05)
    assert res["claims"]["mismatch_78_9"]["data"] is not None


# ------------------------------------------------------------------- units without a run
def test_readme_section_replaces_only_between_markers(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\nbefore\n{report.README_START}\nold\n{report.README_END}\nafter\n")
    results = {"meta": {"quick": True, "wall_time_s": 1.0}, "headline": report.headline({})}
    assert report.update_readme(readme, results)
    text = readme.read_text()
    assert text.startswith("# x\n\nbefore\n") and text.endswith(f"{report.README_END}\nafter\n")
    assert "old" not in text
    assert not report.update_readme(readme, results)  # idempotent
    readme.write_text("no markers\n")
    with pytest.raises(ConfigError, match="markers"):
        report.update_readme(readme, results)


def test_missing_experiment_is_skipped_with_a_note(tmp_path: Path) -> None:
    entry, result = rp.run_experiment("does_not_exist", tmp_path, True, {}, 1, "loky")
    assert result is None
    assert entry["status"] == "skipped"
    assert "experiments.does_not_exist" in entry["note"]


def test_failing_experiment_is_recorded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def boom(out: Path, quick: bool) -> dict[str, Any]:
        raise RuntimeError("kaputt")

    fake = types.ModuleType("experiments.fake_failing")
    fake.run = boom  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "experiments.fake_failing", fake)
    entry, result = rp.run_experiment("fake_failing", tmp_path, True, {}, 1, "loky")
    assert result is None
    assert entry["status"] == "failed" and "kaputt" in entry["note"]


def test_undocumented_key_is_reported() -> None:
    assert results_json.undocumented_keys({"meta": {"quick": True}, "surprise": 1}) == ["surprise"]
    assert results_json.undocumented_keys({"methods": {"any_name": {"x": 1}}}) == []


def test_report_shows_the_arm_moving(reproduced: tuple[Path, dict[str, Any]]) -> None:
    from PIL import Image

    out, res = reproduced
    name = res["paper_figures"]["animation"]
    assert f"]({name})" in (out / "report.md").read_text()
    with Image.open(out / name) as gif:
        assert gif.format == "GIF" and gif.n_frames >= 10
