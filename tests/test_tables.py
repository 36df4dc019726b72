"""benchmarks/tables.py: the renderers on fixture JSON written here, the marked blocks of the README
and docs/, the stamps, the checks before anything runs, and quick runs end to end into a copy."""

from __future__ import annotations

import json
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # benchmarks/ and baselines/ live at the repository root, not in the wheel
    sys.path.insert(0, str(ROOT))

from benchmarks import tables  # noqa: E402
from benchmarks.fault_table import CASES  # noqa: E402

MARKED_PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


# ---------------------------------------------------------------------------------------------
# fixtures: the JSON the scripts write, reduced to what the renderers read
# ---------------------------------------------------------------------------------------------
def evaluation(name: str, episodes: int = 20, seed: int = 10_000, **means: float) -> dict:
    keys = ("return", "last_quarter_distance", "final_distance", "capture", "collisions", "crashes")
    summary = {k: {"mean": means.get(k, 0.0), "std": 0.5} for k in keys}
    return {"name": name, "summary": summary,
            "settings": {"scenario": "cooperative", "obs_mode": "estimate", "episodes": episodes, "seed": seed}}


def training_run(seed: int, lq: float, gap: float, minutes: float, *, algo: str = "ppo", variant: str = "",
                 random_return: float = -1229.0, heldout_lq: float = 1.0) -> tables.TrainingRun:
    results = {"label": "PPO", "timesteps": 3_022_848, "return_gap_fraction": gap, "train_seconds": 60 * minutes,
               "policies": [evaluation("random", **{"return": random_return, "last_quarter_distance": 319.0}),
                            evaluation("scripted", **{"return": -14.1, "last_quarter_distance": 0.393}),
                            evaluation("PPO", **{"return": -15.0 - seed, "last_quarter_distance": lq})]}
    heldout = evaluation("ppo", seed=tables.HELDOUT_SEED, last_quarter_distance=heldout_lq)
    return tables.TrainingRun(algo, variant, seed, results, heldout)


def rows(table: str) -> list[list[str]]:
    """The cells of a rendered Markdown table's rows (header and rule dropped)."""
    lines = [line for line in table.splitlines() if line.startswith("|")]
    return [[cell.strip() for cell in line.strip("|").split("|")] for line in lines[2:]]


def header(table: str) -> list[str]:
    return [cell.strip() for cell in table.splitlines()[0].strip("|").split("|")]


def reproduce_results(literal_error: float = 4.31, improved_error: float = 0.0035, cartesian_coverage: float = 0.91,
                      bound_met: bool = True) -> dict:
    def tracking(bound: float | None) -> dict:
        variants = {"literal": {"error_20s": literal_error, "error_steady": literal_error},
                    "improved": {"error_20s": 8.7e-4, "error_steady": improved_error}}
        return {"bound": bound, "bound_met": bound_met if bound is not None else None, "variants": variants}

    def estimation() -> dict:
        nees = lambda coverage, median: {"coverage": coverage, "median_nees": median}  # noqa: E731
        return {"filters": {"cartesian": {"nees_target": nees(cartesian_coverage, 13.4), "nees_own": nees(0.96, 6.0)},
                            "literal": {"nees_target": nees(0.75, 112.0), "nees_own": nees(0.95, 6.0)}},
                "pcrb": {"cartesian_ratio_trajectory": 1.07, "literal_ratio_trajectory": 21.13}}

    cases = {name: tracking(0.05) for _, names, _ in tables.TRACKING_ROWS for name in names}
    cases.update({name: estimation() for _, names in tables.ESTIMATION_ROWS for name in names})
    return {"meta": {"runs": 50}, "cases": cases}


def throughput_results(vmas: bool = True) -> dict:
    def result(name: str, mode: str, batch: int, rate: float, n: int = 3) -> dict:
        return {"name": name, "mode": mode, "B": batch, "N": n, "env_steps_per_s": rate, "agent_steps_per_s": rate * n,
                "cpu_env_steps_per_s": rate / 2}

    results = [result("uav ParallelEnv", "truth", 1, 16_000.0), result("uav ParallelEnv", "measurement", 1, 12_000.0),
               result("uav ParallelEnv", "estimate", 1, 1_000.0), result("mpe2 simple_tag", "-", 1, 2_500.0, 4),
               result("uav PursuitVecEnv", "measurement", 1024, 300_000.0),
               result("uav PursuitVecEnv", "estimate", 1024, 20_000.0),
               result("uav PursuitTorchRLEnv", "measurement", 1024, 250_000.0),
               result("PPO + PursuitVecEnv", "measurement", 48, 10_000.0),
               result("PPO + SuperSuit", "measurement", 48, 4_000.0)]
    if vmas:
        results.append(result("VMAS simple_tag", "-", 1024, 60_000.0, 4))
    ratios = {}
    for _, key, numerator, denominator, unit in tables.THROUGHPUT_ROWS:
        ours, peer = (tables._throughput_case(results, case) for case in (numerator, denominator))
        target = {"batched1024_torchrl_vs_pursuitvecenv": None}.get(key, 2.0)
        if peer is None:
            ratios[key] = {"ratio": None, "target": target, "met": None, "why": "peer or case missing"}
        else:
            value = ours[unit] / peer[unit]
            ratios[key] = {"ratio": value, "cpu_ratio": value, "target": target,
                           "met": None if target is None else bool(value >= target), "unit": unit}
    return {"results": results, "ratios": ratios}


# ---------------------------------------------------------------------------------------------
# renderers
# ---------------------------------------------------------------------------------------------
def test_the_rl_table_gives_the_mean_and_spread_across_seeds():
    runs = [training_run(seed, lq, gap, minutes, heldout_lq=h)
            for seed, lq, gap, minutes, h in ((0, 0.62, 0.998, 8.0, 0.7), (1, 0.67, 0.999, 8.4, 0.8),
                                              (2, 0.72, 1.0, 8.2, 0.9))]
    table = tables.render_rl(runs)
    assert header(table)[:8] == ["policy", "seeds", "return", "last-quarter dist (m)", "final dist (m)",
                                 "capture frac", "collisions", "crashes"]  # baselines.evaluate.format_table's names
    assert header(table)[8:] == ["return gap closed (%)", "train (min)", "block 2: last-quarter dist (m)",
                                 "block 2: collisions", "block 2: crashes"]
    random, scripted, ppo = rows(table)
    assert random[:4] == ["random", "--", "-1229.0", "319"] and scripted[:4] == ["scripted", "--", "-14.1", "0.393"]
    assert scripted[-3:] == ["--", "--", "--"]  # no second-block evaluation of the references given
    assert ppo[0] == "PPO (3.0M agent steps)" and ppo[1] == "3"
    assert ppo[2] == f"-16.0 ± {np.std([-15, -16, -17], ddof=1):.1f}"
    assert ppo[3] == f"0.67 ± {np.std([0.62, 0.67, 0.72], ddof=1):.3g}"
    assert ppo[8] == f"{100 * np.mean([0.998, 0.999, 1.0]):.1f} ± {100 * np.std([0.998, 0.999, 1.0], ddof=1):.1f}"
    assert ppo[9] == "8.2 ± 0.2" and ppo[10] == "0.8 ± 0.1"
    assert "seed 30000" in table and "± = sample standard deviation across the training seeds" in table


def test_the_rl_table_gives_the_references_on_the_second_block_and_counts_collisions():
    """A collision ends an episode as a ground impact does, and the expert's own second block is
    the yardstick of the learners' there: both are columns."""
    runs = [training_run(0, 0.6, 1.0, 8.0)]
    references = [evaluation("random", seed=tables.HELDOUT_SEED, last_quarter_distance=330.0),
                  evaluation("scripted", seed=tables.HELDOUT_SEED, last_quarter_distance=0.396, collisions=0.05)]
    random, scripted, _ = rows(tables.render_rl(runs, references=references))
    assert random[-3:] == ["330", "0.00", "0.00"] and scripted[-3:] == ["0.396", "0.05", "0.00"]
    assert scripted[6] == "0.00"  # the first block's collisions


def test_the_rl_table_gives_one_row_per_learner_and_variant():
    runs = [training_run(s, 0.6, 1.0, 8.0, variant=v) for v in ("", "--message-dim 54") for s in (0, 1)]
    names = [row[0] for row in rows(tables.render_rl(runs))]
    assert names == ["random", "scripted", "PPO (3.0M agent steps)", "PPO, `--message-dim 54` (3.0M agent steps)"]


def test_the_rl_table_shows_the_references_of_each_variant_that_changes_them():
    runs = [training_run(0, 0.6, 1.0, 8.0), training_run(0, 0.9, 1.0, 6.0, variant="--message-dim 0",
                                                         random_return=-1199.0)]
    names = [row[0] for row in rows(tables.render_rl(runs))]
    assert names[:4] == ["random", "scripted", "random, `--message-dim 0`", "scripted, `--message-dim 0`"]


def test_the_rl_table_refuses_references_that_differ_between_seeds():
    runs = [training_run(0, 0.6, 1.0, 8.0), training_run(1, 0.6, 1.0, 8.0, random_return=-1000.0)]
    with pytest.raises(ValueError, match="random and scripted differ between the runs"):
        tables.render_rl(runs)


def test_the_second_block_is_held_out_from_every_other_seed():
    from baselines.episodes import TEST_SEED, VALIDATION_SEED

    assert tables.HELDOUT_SEED not in (TEST_SEED, VALIDATION_SEED) and tables.HELDOUT_SEED > 1000


def test_one_seed_gives_its_figures_without_a_spread():
    (_, _, ppo) = rows(tables.render_rl([training_run(0, 0.62, 0.998, 8.0)]))
    assert ppo[1] == "1" and ppo[3] == "0.62" and "±" not in "".join(ppo)


def test_the_team_size_table_gives_each_training_size_at_every_n():
    def summary(ret: float, lq: float, collisions: float = 0.0) -> dict:
        return evaluation("x", **{"return": ret, "last_quarter_distance": lq, "collisions": collisions})["summary"]

    references = {n: {"random": summary(-1200.0, 300.0), "scripted": summary(-15.0 - n, 0.3)} for n in (3, 5)}
    models = {("PPO `--features sets`", 3): {3: [summary(-20.0, 0.6), summary(-30.0, 0.9)],
                                            5: [summary(-40.0, 1.2), summary(-60.0, 1.5, 0.1)]}}
    table = tables.render_team_size(references, models, 20)
    assert header(table) == ["policy", "N", "return", "return gap closed (%)", "last-quarter dist (m)", "x scripted",
                             "collisions"]
    got = rows(table)
    assert [row[:2] for row in got[:4]] == [["random", "3"], ["random", "5"], ["scripted", "3"], ["scripted", "5"]]
    at3, at5 = got[4], got[5]
    assert at3[0] == "PPO `--features sets`, trained at N = 3" and at5[0].endswith("(zero-shot)")
    gaps = [100 * (r + 1200) / (-18.0 + 1200) for r in (-20.0, -30.0)]
    assert at3[3] == f"{np.mean(gaps):.1f} ± {np.std(gaps, ddof=1):.1f}"
    assert at5[5] == f"{np.mean([4.0, 5.0]):.2f} ± {np.std([4.0, 5.0], ddof=1):.2f}"  # x scripted at N = 5 (0.3 m)
    assert at5[6] == f"0.05 ± {np.std([0.0, 0.1], ddof=1):.2f}" and "2 training seeds a row" in table


@pytest.mark.slow
def test_the_team_size_table_quick_end_to_end(tmp_path, monkeypatch):
    """Trains at 3 and 5 chasers (one seed each, a few steps) and flies both at 3, 5 and 8."""
    quick_run(tmp_path, monkeypatch, "team-size", "--seeds", "0")
    table = (tmp_path / "out" / "team-size" / "tables.md").read_text()
    names = [(row[0], row[1]) for row in rows(table)]
    assert ("PPO `--features sets`, trained at N = 5 (zero-shot)", "8") in names and len(names) == 6 + 2 * 3


def test_the_dissertation_tables():
    tracking = rows(tables.render_tracking(reproduce_results()))
    assert tracking[0] == ["3.1 Case 1 / Case 2 / straight / circle / helix, at 20 s", "4.31 / 4.31 / 4.31 / 4.31 / 4.31",
                           " / ".join(["8.7e-4"] * 5), "0.05 (met)"]
    assert tracking[1] == ["4.2 topology 1 (3 UAVs), steady", "4.31", "0.0035", "0.05 (met)"]
    assert rows(tables.render_tracking(reproduce_results(bound_met=False)))[1][3] == "0.05 (**not met**)"
    estimation = rows(tables.render_estimation_cases(reproduce_results()))
    assert estimation[0] == ["3.2 white noise, ground seeker", "**91 %** / 75 %", "**1.07** / 21.1", "96 %"]
    assert estimation[-1][1] == "**91 %** / **91 %** (literal 75 % / 75 %)"
    low = rows(tables.render_estimation_cases(reproduce_results(cartesian_coverage=0.15)))
    assert low[0][1] == "15 % / 75 % (median NEES 13.4 / 112)"
    # seed blocks: mean ± std, bold only where every block is consistent
    blocks = rows(tables.render_estimation_cases([reproduce_results(cartesian_coverage=c) for c in (0.92, 0.96, 0.88)]))
    assert blocks[0][1] == "92 ± 4 % / 75 ± 0 %" and blocks[0][3] == "96 ± 0 %"
    blocks = rows(tables.render_estimation_cases([reproduce_results(cartesian_coverage=c) for c in (0.92, 0.96, 0.94)]))
    assert blocks[0][1] == "**94 ± 2 %** / 75 ± 0 %" and blocks[0][2] == "**1.07 ± 0.00** / 21.1 ± 0.00"


def test_a_missing_case_is_named():
    results = reproduce_results()
    del results["cases"]["thesis_4_2_topology2"]
    with pytest.raises(ValueError, match="thesis_4_2_topology2"):
        tables.render_tracking(results)


def test_significant_figures():
    assert [tables.significant(x, 2) for x in (8.66e-4, 9.0e-4, 1.27e-10, 0.003474, 4.31, 99.7, 1718.0, None)] == \
        ["8.7e-4", "9.0e-4", "1.3e-10", "0.0035", "4.3", "100", "1718", "-"]
    assert [tables.ratio_text(x) for x in (1.0997, 21.13, 112.4)] == ["1.10", "21.1", "112"]


def test_the_fault_table_follows_its_cases():
    results = {}
    for name, setting, reference, _, _ in CASES:
        entry = {"distance": 0.5, "terminations": 0}
        if reference is not None:
            entry.update(reference=0.25, ratio=2.5, passed=False)
        results[f"{name}: {setting}"] = entry
    table = rows(tables.render_faults(results))
    assert len(table) == len(CASES)
    assert table[0] == ["fault-free", "topology 1", "0.50", "--", "--", "--", "0"]
    assert table[1][2:] == ["0.50", "0.25", "2.50", "FAIL", "0"]
    del results[f"{CASES[3][0]}: {CASES[3][1]}"]
    with pytest.raises(ValueError, match="bursty loss"):
        tables.render_faults(results)


def test_the_target_estimation_table():
    def stats(mean, std, worst):
        return {"mean": mean, "std": std, "worst": worst}

    chaser = {"held": stats(1.0, 0.0, 1.0), "coverage": stats(0.93, 0.021, 0.91), "above": stats(0.02, 0.01, 0.03),
              "median_nees": stats(6.1, 0.05, 6.2)}
    results = [{"links": links, "episodes": 20, "band": [5.08, 7.0], "blocks": [{}, {}, {}], "chasers": [chaser] * 3,
                "last_quarter_distance": stats(0.391, 0.02, 0.42), "repairs": 0} for links in ("fault-free", "20 % loss")]
    table = tables.render_target_estimation(results)
    row = ["100 ± 0 / 100 ± 0 / 100 ± 0", "93 ± 2 / 93 ± 2 / 93 ± 2", "91 / 91 / 91",
           "6.10 ± 0.05 / 6.10 ± 0.05 / 6.10 ± 0.05", "0.39 ± 0.02 (worst 0.42)", "0"]
    assert rows(table) == [["fault-free", *row], ["20 % loss", *row]]
    assert "3 seed blocks of 20 episodes" in table and "(5.08..7.00)" in table


def test_the_throughput_table():
    table = rows(tables.render_throughput(throughput_results()))
    assert len(table) == len(tables.THROUGHPUT_ROWS)
    assert table[0][1:] == ["12,000", "2,500", "4.80x (4.80x)", ">= 2x, met"]
    assert table[4][1:] == ["60,000", "240,000", "0.25x (0.25x)", ">= 2x, **not met**"]
    assert table[5][4] == ""  # no target
    without_vmas = rows(tables.render_throughput(throughput_results(vmas=False)))
    assert without_vmas[3][2:4] == ["n/a", "n/a"]


def test_the_throughput_table_gives_the_threaded_step_beside_a_busy_core():
    data = throughput_results()
    data["contention"] = {"target": 1.2, "modes": {
        "measurement": {"serial_ms": 4.0, "threaded_ms": 3.0, "ratio": 0.75, "met": True},
        "estimate": {"serial_ms": 100.0, "threaded_ms": 130.0, "ratio": 1.3, "met": False}}}
    table = rows(tables.render_throughput(data))
    assert len(table) == len(tables.THROUGHPUT_ROWS) + 2
    assert table[-2][1:] == ["3.0", "4.0", "0.75x", "<= 1.2x, met"]
    assert table[-1][1:] == ["130.0", "100.0", "1.30x", "<= 1.2x, **not met**"]
    data["contention"]["modes"]["estimate"]["ratio"] = 0.5
    with pytest.raises(ValueError, match="estimate"):
        tables.render_throughput(data)


def test_the_throughput_table_refuses_a_ratio_it_does_not_recompute():
    data = throughput_results()
    data["ratios"]["parallel_estimate_vs_mpe2"]["ratio"] *= 2
    with pytest.raises(ValueError, match="parallel_estimate_vs_mpe2"):
        tables.render_throughput(data)


# ---------------------------------------------------------------------------------------------
# marked blocks and stamps
# ---------------------------------------------------------------------------------------------
PAGE = "# Page\n\ntext\n\n<!-- table:faults -->\n| a |\n|---|\n| 1 |\n<!-- /table:faults -->\n\nafter\n"


def test_replacing_a_block_is_idempotent_and_touches_nothing_else():
    once = tables.replace_block(PAGE, "faults", "| b |\n|---|\n| 2 |\n\n*stamp*", "page.md")
    assert once == PAGE.replace("| a |\n|---|\n| 1 |", "| b |\n|---|\n| 2 |\n\n*stamp*")
    assert tables.replace_block(once, "faults", "| b |\n|---|\n| 2 |\n\n*stamp*\n", "page.md") == once


@pytest.mark.parametrize("page, message", [
    ("text\n", "page.md has no block of table 'faults'"),
    ("<!-- table:faults -->\n| a |\n", "page.md: table 'faults' is never closed"),
    ("| a |\n<!-- /table:faults -->\n", r"page.md: <!-- /table:faults --> closes no open table"),
    ("<!-- table:rl -->\n<!-- table:faults -->\n<!-- /table:faults -->\n<!-- /table:rl -->\n",
     "page.md: table 'faults' opens inside table 'rl'"),
    ("<!-- table:faults -->\n<!-- /table:rl -->\n", r"closes table 'faults'"),
    (PAGE + PAGE, "page.md: table 'faults' is marked twice"),
])
def test_missing_or_unbalanced_markers_are_refused_naming_the_table(page, message):
    with pytest.raises(ValueError, match=message):
        tables.replace_block(page, "faults", "x", "page.md")


def test_every_marked_table_in_the_readme_and_docs_carries_a_stamp():
    blocks = {(page, name): page.read_text()[start:end] for page in MARKED_PAGES
              for name, (start, end) in tables.marked_blocks(page.read_text(), str(page)).items()}
    expected = {(ROOT / file, name) for m in tables.MEASUREMENTS.values() for name, files in m.blocks.items()
                for file in files}
    assert expected <= set(blocks), f"blocks the measurements write that have no markers: {expected - set(blocks)}"
    unstamped = [f"{page.relative_to(ROOT)}: {name}" for (page, name), content in blocks.items()
                 if tables.stamp_of(content) is None]
    assert not unstamped, "marked tables without a stamp line:\n" + "\n".join(unstamped)


def test_stamps_are_recognised():
    stamp = tables.Stamp("python benchmarks/tables.py faults", "abc1234+dirty", "2026-12-22", 2, 0.314, 9.84, False)
    assert stamp.line() == ("*Measured by `python benchmarks/tables.py faults` at commit abc1234+dirty (2026-12-22), "
                            "2 cores, load 0.31 at start, 9.8 min.*")
    quick = tables.Stamp("python benchmarks/tables.py faults --quick", "abc1234", "2026-12-22", 1, 0.3, 1.0, True)
    assert quick.line().startswith("*Quick run, not a measurement:") and "1 core," in quick.line()
    for line in (stamp.line(), quick.line(), tables.before_the_tool("faults")):
        assert tables.stamp_of(f"| a |\n|---|\n\n{line}\n") == line
    assert tables.stamp_of("| a |\n|---|\n| 1 |\n") is None
    assert tables.stamp_of("| a |\n\n*Measured by hand.*\n") is None


def test_the_commit_is_dirty_only_when_code_differs(tmp_path):
    def git(*args: str) -> None:
        subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=tmp_path, check=True,
                       capture_output=True)

    git("init", "-q")
    (tmp_path / "code.py").write_text("x = 1\n")
    (tmp_path / "README.md").write_text("# r\n")
    git("add", ".")
    git("commit", "-q", "-m", "c")
    clean = tables.commit(tmp_path)
    assert "+dirty" not in clean and len(clean) >= 4
    (tmp_path / "README.md").write_text("# r, with a new table\n")
    (tmp_path / "untracked.txt").write_text("out\n")
    assert tables.commit(tmp_path) == clean
    (tmp_path / "code.py").write_text("x = 2\n")
    assert tables.commit(tmp_path) == clean + "+dirty"


# ---------------------------------------------------------------------------------------------
# the command line
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("argv, message", [
    (["nope"], "TABLE must be one of rl, reproduce, estimation, faults, throughput, team-size or all, got nope"),
    (["rl", "--variant", "--seed 3"], r"--variant '--seed 3': --seed is set by tables.py itself"),
    (["rl", "--seeds", "0,x"], "--seeds must be comma-separated integers"),
    (["rl", "--algos", "dqn"], "--algo"),
    (["faults", "--quick", "--write"], "--quick --write would put quick tables into this repository's own files"),
    (["reproduce", "--runs", "0"], "--runs"),
])
def test_bad_arguments_are_refused_before_anything_runs(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        tables.main([*argv, "--out", str(tmp_path / "out")])
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_an_existing_output_is_refused_and_only_ours_is_replaced(tmp_path, capsys):
    (tmp_path / "faults").mkdir()
    with pytest.raises(SystemExit):
        tables.main(["faults", "--out", str(tmp_path)])
    assert "give --overwrite to replace it" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        tables.main(["faults", "--out", str(tmp_path), "--overwrite"])
    assert "was not written by tables.py" in capsys.readouterr().err


def test_write_checks_every_file_before_measuring(tmp_path, capsys):
    root = copy_of_the_docs(tmp_path)
    page = root / "docs" / "throughput.md"
    page.write_text(page.read_text().replace("<!-- /table:throughput -->", ""))
    with pytest.raises(SystemExit):
        tables.main(["throughput", "--write", "--root", str(root), "--out", str(tmp_path / "out")])
    assert "table 'throughput' is never closed" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def copy_of_the_docs(tmp_path: pathlib.Path) -> pathlib.Path:
    root = tmp_path / "copy"
    (root / "docs").mkdir(parents=True)
    shutil.copy(ROOT / "README.md", root / "README.md")
    for page in (ROOT / "docs").glob("*.md"):
        shutil.copy(page, root / "docs" / page.name)
    return root


def outside_blocks(text: str) -> str:
    """``text`` with every marked block's content left out."""
    spans = sorted(tables.marked_blocks(text, "page").values())
    starts, ends = [0] + [e for _, e in spans], [s for s, _ in spans] + [len(text)]
    return "".join(text[a:b] for a, b in zip(starts, ends))


def quick_run(tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch, table: str, *extra: str) -> pathlib.Path:
    """``tables.py TABLE --quick --write`` into a copy of the README and docs/: each block the
    measurement writes now holds a quick stamp, and nothing outside the blocks changed."""
    monkeypatch.setenv("NUMBA_NUM_THREADS", "1")  # the test workers share two cores
    root = copy_of_the_docs(tmp_path)
    assert tables.main([table, "--quick", "--write", "--root", str(root), "--out", str(tmp_path / "out"), *extra]) == 0
    measurement = tables.MEASUREMENTS[table]
    for name, files in measurement.blocks.items():
        for file in files:
            before, after = (ROOT / file).read_text(), (root / file).read_text()
            start, end = tables.marked_blocks(after, file)[name]
            stamp = tables.stamp_of(after[start:end])
            assert stamp and stamp.startswith(f"*Quick run, not a measurement: `python benchmarks/tables.py {table}")
            assert outside_blocks(after) == outside_blocks(before)
    assert (tmp_path / "out" / table / "tables.md").is_file()
    return root


def test_rl_quick_trains_evaluates_and_writes_its_table(tmp_path, monkeypatch):
    root = quick_run(tmp_path, monkeypatch, "rl", "--seeds", "0")
    text = (root / "README.md").read_text()
    start, end = tables.marked_blocks(text, "README.md")["rl"]
    names = [row[0] for row in rows(text[start:end])]
    assert names[:2] == ["random", "scripted"] and names[2].startswith("PPO (")
    assert (tmp_path / "out" / "rl" / "heldout" / "ppo-v0-s0.json").is_file()
    scripted = rows(text[start:end])[1]
    assert scripted[-3] == "--"  # the second block's references fly the default task, not the quick 40 steps

    # a quick run flies 40-step episodes: the references rl --from flies are the default task's
    assert tables.main(["rl", "--quick", "--from", str(tmp_path / "out"), "--out", str(tmp_path / "x")]) == 1


def test_rl_from_evaluates_earlier_runs_again_without_training(tmp_path, monkeypatch):
    """A change that moves the evaluation (the references, the metrics) but not the training:
    the models of earlier runs are evaluated again, on both blocks, and keep their training time."""
    monkeypatch.setenv("NUMBA_NUM_THREADS", "1")
    logdir = tmp_path / "run"
    budget = ["--timesteps", "1", "--n-envs", "2", "--eval-episodes", "2", "--val-episodes", "1"]
    subprocess.run([sys.executable, "train.py", "--logdir", str(logdir), "--no-progress-bar", *budget], cwd=ROOT,
                   check=True, capture_output=True)
    assert tables.main(["rl", "--quick", "--from", str(logdir), "--out", str(tmp_path / "again")]) == 0
    table = (tmp_path / "again" / "rl" / "tables.md").read_text()
    random, scripted, ppo = rows(table)
    assert ppo[0].startswith("PPO, `" + " ".join(budget) + "`") and ppo[1] == "1"
    trained = json.loads((logdir / "results.json").read_text())
    assert ppo[9] == f"{trained['train_seconds'] / 60:.1f}"  # train (min), from the run's results.json
    assert scripted[-3] != "--" and ppo[-3] != "--"  # both blocks
    assert "tables.py rl --from" in table
    with pytest.raises(SystemExit):  # --from and a training option together
        tables.main(["rl", "--from", str(logdir), "--seeds", "1", "--out", str(tmp_path / "x")])
    with pytest.raises(SystemExit):  # nothing there
        tables.main(["rl", "--from", str(tmp_path / "nothing"), "--out", str(tmp_path / "y")])


@pytest.mark.slow
@pytest.mark.parametrize("table", ["estimation", "faults", "reproduce", "throughput"])
def test_every_other_table_quick_end_to_end(table, tmp_path, monkeypatch):
    quick_run(tmp_path, monkeypatch, table)


def test_the_help_lists_every_table(capsys):
    with pytest.raises(SystemExit):
        tables.main(["--help"])
    out = capsys.readouterr().out
    assert all(f"  {name} " in out for name in tables.MEASUREMENTS)
