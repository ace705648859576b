"""``hipkin experiment paper``'s verdicts on the paper's findings follow from the numbers (both ways, on
made-up numbers), and its options are checked before any work. Torch-free."""

import importlib.util
import inspect

import numpy as np
import pytest

from hipkin_core.errors import ValidationError
from hipkin_plugins.experiments.paper_options import label_path, parse_cycles, parse_numbers
from hipkin_plugins.experiments.paper_report import (
    PAPER_VS_AB,
    PAPER_VS_SK,
    SWEEP_NAMES,
    adaptation_finding,
    approach_finding,
    approach_sweep,
    findings,
    knee_finding,
    plot_sweep,
    pm,
    sweep_means,
    sweep_table,
    worst_pairing_finding,
)


def test_adaptation_finding_reproduced_only_when_the_adapted_model_beats_both():
    good = adaptation_finding("AB+SK→SK", 8.0, 10.0, 12.0)  # 20 % vs AB, 33.3 % vs SK
    assert good.reproduced is True
    assert "vs AB 20.0 % (above the paper's 9.7 %)" in good.evidence and "vs SK 33.3 %" in good.evidence
    small = adaptation_finding("AB+SK→SK", 9.5, 10.0, 10.5)  # beats both, by less than the paper
    assert small.reproduced is True and "below the paper's 9.7 %" in small.evidence
    worse_than_sk = adaptation_finding("AB+SK→SK", 9.0, 10.0, 8.5)
    assert worse_than_sk.reproduced is False and "vs SK -5.9 %" in worse_than_sk.evidence
    assert "not reproduced" in worse_than_sk.line() and PAPER_VS_AB == 9.7 and PAPER_VS_SK == 19.9


def test_worst_pairing_finding_names_the_worst():
    assert worst_pairing_finding({"AB→SK": 9.0, "SK→SK": 11.0, "AB+SK→SK": 8.0}).reproduced is True
    found = worst_pairing_finding({"AB→SK": 12.0, "SK→SK": 11.0, "AB+SK→SK": 8.0})
    assert found.reproduced is False and found.evidence.endswith("the worst is AB→SK.")


def test_knee_finding_needs_the_knee_above_the_hip_in_every_pairing():
    above = {"AB→AB": {"hip": 4.0, "knee": 6.0}, "SK→SK": {"hip": 5.0, "knee": 5.5}}
    assert knee_finding(above).reproduced is True
    mixed = {"AB→AB": {"hip": 4.0, "knee": 6.0}, "SK→SK": {"hip": 5.0, "knee": 4.5}}
    found = knee_finding(mixed)
    assert found.reproduced is False and "knee above hip in 1 of 2 pairings" in found.evidence


def test_approach_finding_on_the_gap_between_the_sk_and_the_adapted_model():
    sk = [(0.02, 12.0), (0.06, 10.0), (0.2, 8.5)]
    adapted = [(0.02, 9.0), (0.06, 8.5), (0.2, 8.0)]
    found = approach_finding(sk, adapted)
    assert found.reproduced is True and "it closes by 83 % (3.00° → 0.50°" in found.evidence
    widening = approach_finding(sk, [(0.02, 11.0), (0.06, 8.0), (0.2, 6.0)])
    assert widening.reproduced is False and "closes by -150 %" in widening.evidence
    barely = approach_finding([(0.02, 12.84), (0.2, 12.65)], [(0.02, 8.27), (0.2, 8.12)])
    assert barely.reproduced is False and "closes by 1 % (4.57° → 4.53°" in barely.evidence
    already = approach_finding([(0.02, 8.0), (0.2, 7.0)], [(0.02, 9.0), (0.2, 8.0)])
    assert already.reproduced is False and "already" in already.evidence
    single = approach_finding([(0.06, 8.0)], [(0.06, 9.0)])
    assert single.reproduced is None and "not assessed" in single.line()


def _sweep_rows(xs, key="ratio_requested"):
    """Two subjects per sweep point; the SK model's gap to the adapted one closes from 3° to 0.5°."""
    gaps = {0.02: 3.0, 0.06: 2.0, 0.2: 0.5, 1: 3.0, 2: 2.0, 3: 0.5}
    return [
        {"subject": s, key: x, "ratio": x, "labelled_samples": 100, "cycles_per_speed_min": 1,
         "cycles_per_speed_max": 1, "label_rmse_deg": 5.0, "AB→SK_rmse_deg": 12.0,
         "SK→SK_rmse_deg": 8.0 + gaps[x] + d, "AB+SK→SK_rmse_deg": 8.0 + d}
        for x in xs for s, d in (("S01", 0.0), ("S02", 1.0))
    ]  # fmt: skip


def test_the_sweep_order_asked_changes_neither_the_verdict_nor_the_table_nor_the_plot(tmp_path, monkeypatch):
    import hipkin_core.plots

    forward, backward = _sweep_rows((0.02, 0.06, 0.2)), _sweep_rows((0.2, 0.02, 0.06))
    for rows in (forward, backward):
        assert sweep_means(rows, "ratio_requested", "SK→SK") == [(0.02, 11.5), (0.06, 10.5), (0.2, 9.0)]
    verdicts = [
        approach_finding(sweep_means(r, "ratio_requested", "SK→SK"), sweep_means(r, "ratio_requested", "AB+SK→SK"))
        for r in (forward, backward)
    ]
    assert verdicts[0] == verdicts[1] and verdicts[0].reproduced is True and "closes by 83 %" in verdicts[0].evidence
    shuffled = approach_finding([(0.2, 9.0), (0.02, 11.5)], [(0.02, 8.5), (0.2, 8.5)])
    assert shuffled.reproduced is True and "(3.00° → 0.50°" in shuffled.evidence, "paired by x, not by position"
    table = sweep_table(backward, "ratio_requested", "ratio", ["SK→SK"])
    assert [line.split(" | ")[0] for line in table[2:]] == ["| 0.02", "| 0.06", "| 0.2"]
    drawn = []
    monkeypatch.setattr(hipkin_core.plots, "_save", lambda figure, path, plt: drawn.append(figure))
    plot_sweep(backward, "ratio_requested", "ratio (%)", tmp_path / "sweep.png", scale=100.0)
    lines = drawn[0].axes[0].get_lines()
    assert lines and all(list(line.get_xdata()) == [2.0, 6.0, 20.0] for line in lines)


def test_finding_d_falls_back_to_the_cycles_sweep_when_the_ratio_sweep_has_one_point():
    cycles = _sweep_rows((3, 1, 2), "cycles_per_speed")
    for ratio_rows in ((), _sweep_rows((0.06,))):
        assert approach_sweep(ratio_rows, cycles) == (cycles, "cycles_per_speed")
    ratios = _sweep_rows((0.02, 0.2))
    assert approach_sweep(ratios, cycles) == (ratios, "ratio_requested"), "the ratio sweep first"
    assert approach_sweep((), ()) == ((), "ratio_requested")
    found = approach_finding(
        sweep_means(cycles, "cycles_per_speed", "SK→SK"),
        sweep_means(cycles, "cycles_per_speed", "AB+SK→SK"),
        SWEEP_NAMES["cycles_per_speed"],
    )
    assert found.reproduced is True and "gap SK→SK − AB+SK→SK per cycles per speed: 1: +3.00°" in found.evidence
    none = approach_finding([], [])
    assert none.reproduced is None and "the sweep has 0 ratio values" in none.evidence
    with pytest.raises(ValidationError, match=r"findings: x_key 'cycles': expected one of ratio_requested"):
        findings({}, [], "cycles")
    with pytest.raises(ValidationError, match=r"the SK points \[0.02\] and the adapted ones \[0.06\] differ"):
        approach_finding([(0.02, 9.0)], [(0.06, 8.0)])


def test_mean_and_sd_over_subjects_and_the_sweep_table():
    assert pm([1.0, 3.0]) == "2.00 ± 1.41" and pm([2.0]) == "2.00" and pm([]) == "—"
    rows = [
        {"x": 1, "ratio": 0.02, "labelled_samples": 240, "cycles_per_speed_min": 1, "cycles_per_speed_max": 1,
         "label_rmse_deg": 5.0, "SK→SK_rmse_deg": 10.0},
        {"x": 1, "ratio": 0.03, "labelled_samples": 260, "cycles_per_speed_min": 1, "cycles_per_speed_max": 2,
         "label_rmse_deg": 7.0, "SK→SK_rmse_deg": 12.0},
    ]  # fmt: skip
    header, _, row = sweep_table(rows, "x", "cycles per speed", ["SK→SK"])
    assert header.startswith("| cycles per speed asked | ratio taken | cycles per speed taken |")
    assert row == f"| 1 | 0.025 ± 0.007 | 1–2 | 250 ± 14 | 11.00 ± 1.41 | 6.00 ± {np.sqrt(2):.2f} |"


def test_the_paper_preset_is_hipkin_labels_paper_chain():
    from hipkin_core.cli_label import PAPER_PRESET

    path = label_path("paper")
    assert path["angles"] == "paper-3d" == PAPER_PRESET["angles"]
    assert path["filter"] == PAPER_PRESET["filter"]["name"] and path["filter_params"] == {"window": 50, "polyorder": 4}
    assert label_path("default") == {}
    with pytest.raises(ValidationError, match=r"--preset 'fancy': expected one of default, paper"):
        label_path("fancy")


def test_list_options_are_checked():
    assert parse_cycles("1,2,3") == (1, 2, 3) and parse_cycles("none") == () and parse_cycles("") == ()
    with pytest.raises(ValidationError, match=r"--cycles-per-speed '0,1': expected whole numbers >= 1, found 0"):
        parse_cycles("0,1")
    with pytest.raises(ValidationError, match=r"--cycles-per-speed '1,x': expected a comma list"):
        parse_cycles("1,x")
    with pytest.raises(ValidationError, match=r"--ratios '0.02,0.02': a value is repeated"):
        parse_numbers("0.02,0.02", "--ratios", float, "numbers")


def test_the_default_sweep_is_the_issues():
    from hipkin_plugins.experiments.paper import DEFAULT_RATIOS, paper, run_paper_experiment

    assert DEFAULT_RATIOS == (0.02, 0.04, 0.06, 0.1, 0.2)
    options = inspect.signature(paper).parameters
    assert options["ratios"].default == "0.02,0.04,0.06,0.1,0.2" and options["cycles_per_speed"].default == "1,2,3"
    assert inspect.signature(run_paper_experiment).parameters["ratios"].default == DEFAULT_RATIOS


def test_the_command_refuses_bad_options_before_any_work(tmp_path, capsys):
    from hipkin_core.cli import main

    # a base model is loaded after the check that the study's stages load here (torch-free: the TCN's does not)
    base_error = "no such model file" if importlib.util.find_spec("torch") else "needs torch"
    for option, value, message in (
        ("--cycles-per-speed", "0", "expected whole numbers >= 1"),
        ("--preset", "fancy", "expected one of default, paper"),
        ("--base", str(tmp_path / "absent.pt"), base_error),
    ):
        with pytest.raises(SystemExit) as exit_:
            main(["experiment", "paper", "--out", str(tmp_path / "study"), option, value])
        captured = capsys.readouterr()
        assert exit_.value.code == 1 and message in captured.out + captured.err, captured
        assert not (tmp_path / "study").exists()
