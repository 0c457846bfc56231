"""``mjnav report``: tables equal their JSON, merges refuse what does not compare, seeds
use across_seeds, markdown blocks regenerate and are checked (the repository's too)."""

from __future__ import annotations

import copy
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from mjnav.cli import main
from mjnav.errors import MjnavError
from mjnav.eval import report_blocks
from mjnav.eval.metrics import across_seeds
from mjnav.eval.report_markdown import report

ROOT = Path(__file__).resolve().parent.parent
BENCH = {t: ROOT / "results" / "issue20" / f"bench-{t}-v2.json" for t in ("low", "medium", "high")}
HELDOUT = {v: ROOT / "results" / "issue21" / f"heldout_dqn-paper_{v}.json" for v in ("v1", "v2")}
VALIDATION = ROOT / "results" / "issue21" / "astar_validation_v2.json"


def load(path) -> dict:
    return json.loads(Path(path).read_text())


def dump(path: Path, doc: dict) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc))
    return str(path)


def tables(text: str) -> list[list[list[str]]]:
    """Every markdown table of ``text`` as rows of cells (header first, the --- line dropped)."""
    out, current = [], None
    for line in text.splitlines():
        if line.startswith("|"):
            cells = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
            if not all(set(c) <= {"-"} for c in cells):
                current = current if current is not None else []
                current.append(cells)
        elif current is not None:
            out.append(current)
            current = None
    return out + ([current] if current else [])


def numbers(cell: str) -> list[float]:
    return [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?", cell)]


def test_tiers_table_equals_the_json():
    doc = load(BENCH["high"])
    model, text = report([str(BENCH["high"])])
    (table,) = tables(text)
    assert table[0] == ["Agent", "SR % [95 % CI]", "SPL [95 % CI]", "Collisions", "Tip-overs", "Stuck",
                        "Timeouts", "Source"]
    metrics = doc["tiers"]["high"]["agents"]
    assert [r[0].removesuffix(" †") for r in table[1:]] == list(metrics)  # the privileged row is last already
    for row in table[1:]:
        m = metrics[row[0].removesuffix(" †")]
        assert numbers(row[1]) == pytest.approx([m["success_rate"], *m["success_rate_ci95"]], abs=0.05)
        assert numbers(row[2]) == pytest.approx([m["spl"], *m["spl_ci95"]], abs=0.005)
        assert [int(c) for c in row[3:7]] == [m["collisions"], m["tipovers"], m["stuck"], m["timeouts"]]
        assert row[7] == "[1]"
    assert "astar-oracle †" in text and "† Privileged: astar-oracle sees every mover" in text
    (tier,) = model["tiers"]
    assert {r["agent"]: r["success_rate"] for r in tier["rows"]} == {a: m["success_rate"] for a, m in metrics.items()}
    assert model["sources"] == [{"file": str(BENCH["high"]), "mjnav_version": "0.1.0", "machine": "AMD EPYC, x86_64"}]
    assert report([str(BENCH["high"])])[1] == text  # deterministic


def test_leaderboard_merges_files_into_one_table_per_version():
    files = [str(BENCH[t]) for t in ("high", "low", "medium")] + [str(HELDOUT["v1"]), str(HELDOUT["v2"])]
    model, text = report(files, "leaderboard")
    assert [v["tier_version"] for v in model["versions"]] == ["v2", "v1"]
    v2, v1 = tables(text)
    assert v2[0] == ["Agent", "low-v2", "medium-v2", "high-v2", "Source"]
    assert [r[0] for r in v2[1:]] == ["astar", "qlearning", "reactive", "dqn", "dqn-paper", "astar-oracle †"]
    for row in v2[1:]:
        agent = row[0].removesuffix(" †")
        for cell, tier in zip(row[1:4], ("low", "medium", "high")):
            doc = load(HELDOUT["v2"] if agent == "dqn-paper" else BENCH[tier])
            m = doc["tiers"][tier]["agents"][agent]
            assert numbers(cell) == pytest.approx([m["success_rate"], m["spl"]], abs=0.005)
    assert v2[1][4] == "[1], [2], [3]" and v2[5][4] == "[5]"
    assert v1[1][0] == "dqn-paper" and v1[1][4] == "[4]"
    for i, f in enumerate(files, 1):
        assert f"- [{i}] `{f}`: mjnav 0.1.0, AMD EPYC, x86_64" in text


def _renamed(doc: dict, agent: str, new: str) -> dict:
    doc = copy.deepcopy(doc)
    for t in doc["tiers"].values():
        t["agents"] = {new: t["agents"][agent]}
    doc["agents"], doc["privileged_agents"] = [new], {}
    doc["records"] = [{**r, "agent": new} for r in doc["records"] if r["agent"] == agent]
    return doc


@pytest.mark.parametrize("change", ["episode_set", "episodes", "seeds"])
def test_leaderboard_refuses_different_episode_sets(tmp_path, change):
    doc = _renamed(load(BENCH["high"]), "astar", "mine")
    if change == "episode_set":
        doc["tiers"]["high"]["episode_set"] = "high-v2-custom"
    elif change == "episodes":
        doc["tiers"]["high"]["episodes"] = 50
        doc["records"] = doc["records"][:50]
    else:
        doc["records"][7]["world_seed"] += 1
    other = dump(tmp_path / "other.json", doc)
    with pytest.raises(MjnavError, match="give different episode sets for tier high-v2") as e:
        report([str(BENCH["high"]), other], "leaderboard")
    assert "\n" not in str(e.value)
    report([str(BENCH["high"]), dump(tmp_path / "same.json", _renamed(load(BENCH["high"]), "astar", "mine"))],
           "leaderboard")  # the same episodes merge


def test_leaderboard_refuses_one_agent_given_twice():
    with pytest.raises(MjnavError, match="agent 'astar' on tier high-v2 is in both"):
        report([str(BENCH["high"]), str(ROOT / "results" / "issue20" / "bench-high-v2-other-kernels.json")],
               "leaderboard")


def _seed_files(tmp_path, values) -> list[str]:
    base = _renamed(load(HELDOUT["v1"]), "dqn-paper", "dqn-paper")
    files = []
    for seed, (sr, spl) in enumerate(values):
        agent = f"dqn@runs/x/planner-demo-s{seed}/checkpoint/best.pt"
        doc = _renamed(base, "dqn-paper", agent)
        for t in doc["tiers"].values():
            t["agents"][agent].update(success_rate=sr, spl=spl)
        files.append(dump(tmp_path / f"seed{seed}.json", doc))
    return files


def test_seeds_interval_is_across_seeds(tmp_path):
    values = [(80.0, 0.70), (71.0, 0.61), (86.0, 0.77)]
    files = _seed_files(tmp_path, values)
    model, text = report(list(reversed(files)), "seeds")
    (v1,) = model["versions"]
    (family,) = v1["families"]
    assert family["family"] == "planner-demo" and [r["seed"] for r in family["runs"]] == [0, 1, 2]
    sr, spl = across_seeds([v[0] for v in values]), across_seeds([v[1] for v in values])
    for cell in family["cells"].values():
        assert cell["seeds"] == 3
        assert (cell["success_rate"]["mean"], cell["success_rate"]["low"], cell["success_rate"]["high"]) == sr
        assert (cell["spl"]["mean"], cell["spl"]["low"], cell["spl"]["high"]) == spl
    means, per_seed = tables(text)
    assert means[1][0] == "planner-demo (seeds 0, 1, 2)"
    assert numbers(means[1][1]) == pytest.approx([*sr, *spl], abs=0.05)
    assert [r[0] for r in per_seed[1:]] == [f"planner-demo-s{s}" for s in range(3)]
    grouped, grouped_text = report([], "seeds", {"mine": files[:2]})
    assert grouped["versions"][0]["families"][0]["cells"]["low-v1"]["success_rate"]["mean"] == pytest.approx(75.5)
    assert [r[0] for r in tables(grouped_text)[1][1:]] == ["mine-s0", "mine-s1"]  # a group's runs carry its name


def test_seeds_need_a_family(tmp_path):
    with pytest.raises(MjnavError, match="cannot tell the training seed .*--group NAME=FILE"):
        report([str(HELDOUT["v1"])], "seeds")
    with pytest.raises(MjnavError, match="holds 5 agents"):
        report([str(BENCH["low"])], "seeds", {"g": [str(BENCH["low"])]})


def _repo(tmp_path) -> Path:
    (tmp_path / ".git").mkdir()
    (tmp_path / "results").mkdir()
    for t in ("low", "high"):
        (tmp_path / "results" / BENCH[t].name).write_bytes(BENCH[t].read_bytes())
    md = tmp_path / "docs" / "results.md"
    md.parent.mkdir()
    md.write_text("# Results\n\n```\n<!-- mjnav report: results/missing.json -->\n```\n\n"
                  "<!-- mjnav report: results/bench-low-v2.json results/bench-high-v2.json --table leaderboard -->\n"
                  "<!-- /mjnav report -->\n\nText after.\n")
    return md


def test_check_passes_after_update_and_fails_after_a_hand_edit(tmp_path, capsys):
    md = _repo(tmp_path)
    assert main(["report", "--check", str(md)]) == 1  # the empty block is stale
    assert main(["report", "--update", str(md)]) == 0
    text = md.read_text()
    assert text.startswith("# Results\n\n```\n<!-- mjnav report: results/missing.json -->\n```\n") and \
        text.endswith("<!-- /mjnav report -->\n\nText after.\n")
    assert "| astar | 88.0 / 0.78 | 68.0 / 0.63 | [1], [2] |" in text
    assert "`results/bench-low-v2.json`" in text and str(tmp_path) not in text  # paths as the marker gives them
    capsys.readouterr()
    assert main(["report", "--check", str(md)]) == 0
    assert "1 mjnav report block, up to date" in capsys.readouterr().out
    assert main(["report", "--update", str(md)]) == 0 and md.read_text() == text  # idempotent
    md.write_text(text.replace("88.0 / 0.78", "88.0 / 0.79"))
    capsys.readouterr()
    assert main(["report", "--check", str(md)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"{md}:7: block <!-- mjnav report: results/bench-low-v2.json")


@pytest.mark.parametrize("marker", ["results/missing.json", "results/bench-low-v2.json --plot x.png",
                                    "results/bench-low-v2.json --table best"])
def test_check_fails_on_a_block_it_cannot_make(tmp_path, capsys, marker):
    md = _repo(tmp_path)
    md.write_text(f"Intro\n\n<!-- mjnav report: {marker} -->\n<!-- /mjnav report -->\n")
    assert main(["report", "--check", str(md)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"mjnav report: error: {md}:3: ")


def _bad_inputs(tmp_path) -> dict:
    good = str(BENCH["low"])
    not_mjnav = dump(tmp_path / "other.json", {"tiers": {}, "name": "x"})
    broken = load(BENCH["low"])
    broken["tiers"]["low"]["agents"]["astar"]["spl"] = "high"
    unclosed = tmp_path / "unclosed.md"
    unclosed.write_text("<!-- mjnav report: x.json -->\ntext\n")
    malformed = tmp_path / "malformed.md"
    malformed.write_text("<!-- mjnav report x.json -->\n")
    (tmp_path / "trunc.json").write_text(BENCH["low"].read_text()[:500])
    return {
        "missing": ([str(tmp_path / "none.json")], "does not exist"),
        "directory": ([str(tmp_path)], "is a directory"),
        "not json": ([str(ROOT / "README.md")], "is not JSON"),
        "truncated": ([str(tmp_path / "trunc.json")], "is not JSON"),
        "array": ([dump(tmp_path / "list.json", [1, 2])], "not an mjnav bench result"),
        "not mjnav": ([not_mjnav], "not an mjnav bench result"),
        "bad metric": ([dump(tmp_path / "broken.json", broken)], "spl is not in"),
        "validation export": ([str(VALIDATION)], "training validation export"),
        "upto elsewhere": ([good, "--upto", "5"], "--upto only applies to --table validation"),
        "twice": ([good, good], "given twice"),
        "bad table": ([good, "--table", "best"], "unknown --table"),
        "group without seeds": ([good, "--group", f"a={good}"], "--group only applies to --table seeds"),
        "bad group": (["--table", "seeds", "--group", "nofiles"], "--group needs NAME=FILE"),
        "no files": ([], "no result file given"),
        "files with update": ([good, "--update", str(unclosed)], "do not go with --update"),
        "update and check": (["--update", str(unclosed), "--check", str(unclosed)], "not both"),
        "unclosed": (["--check", str(unclosed)], "unclosed.md:1: the mjnav report block is never closed"),
        "malformed": (["--update", str(malformed)], "malformed.md:1: malformed marker"),
        "missing md": (["--check", str(tmp_path / "none.md")], "does not exist"),
        "validation missing": (["--table", "validation", str(tmp_path / "none.json")], "does not exist"),
        "validation not json": (["--table", "validation", str(ROOT / "README.md")], "is not JSON"),
        "validation directory": (["--table", "validation", str(tmp_path)], "is a directory"),
    }


BAD_INPUTS = ("missing", "directory", "not json", "truncated", "array", "not mjnav", "bad metric",
              "validation export", "upto elsewhere", "twice", "bad table", "group without seeds", "bad group", "no files",
              "files with update", "update and check", "unclosed", "malformed", "missing md",
              "validation missing", "validation not json", "validation directory")


@pytest.mark.parametrize("case", BAD_INPUTS)
def test_bad_inputs_are_one_line_errors(tmp_path, capsys, case):
    cases = _bad_inputs(tmp_path)
    assert set(cases) == set(BAD_INPUTS)
    argv, fragment = cases[case]
    assert main(["report", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mjnav report: error: ") and fragment in err, err


def test_json_and_plot(tmp_path, capsys):
    out, png = tmp_path / "lb.json", tmp_path / "lb.png"
    files = [str(BENCH["low"]), str(BENCH["high"])]
    assert main(["report", *files, "--table", "leaderboard", "--json", str(out), "--plot", str(png)]) == 0
    assert json.loads(out.read_text()) == json.loads(json.dumps(report(files, "leaderboard")[0]))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert capsys.readouterr().out == report(files, "leaderboard")[1]


def test_the_parser_loads_nothing_heavy():
    code = ("import sys, argparse, mjnav.commands.report as r; r.add_parser(argparse.ArgumentParser()"
            ".add_subparsers()); print(sorted(m for m in ('numpy', 'scipy', 'torch', 'matplotlib', 'mujoco') "
            "if m in sys.modules))")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout == "[]\n"


def test_the_description_names_every_table():
    """``mjnav report --help`` (and the generated CLI reference) describes each --table choice."""
    import argparse

    from mjnav.cli import build_parser
    from mjnav.eval.report_args import TABLES

    (sub,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    description = sub.choices["report"].description
    assert [t for t in TABLES if f"--table {t}" not in description] == []


def test_the_repository_markdown_agrees_with_its_results():
    """Every ``mjnav report`` block of README.md and docs/**/*.md is what its JSON gives now."""
    paths = [p for p in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))] if p.is_file()]
    stale, _summary = report_blocks.check(paths)
    assert stale == [], "\n".join(stale)


# --table validation: training runs on the validation sets (the ablation's table).
ISSUE21 = ROOT / "results" / "issue21"


def test_validation_table_is_each_runs_best_check(tmp_path):
    export = json.loads((ISSUE21 / "validation_planner-demo-s0.json").read_text())
    files = [str(ISSUE21 / "astar_validation_v1.json"), str(ISSUE21 / "validation_planner-demo-s0.json")]
    model, text = report(files, "validation")
    (version,) = model["versions"]
    reference, run = version["rows"]
    assert reference["kind"] == "reference" and run["name"] == "planner-demo-s0"

    def mean_spl(check):
        return sum(t["spl"] for t in check["tiers"].values()) / 3

    best = max(export["validation_checks"], key=mean_spl)
    assert run["episode"] == best["episode"] and run["mean_spl"] == pytest.approx(mean_spl(best))
    cells = [f"{100 * best['tiers'][f'{t}-v1']['success_rate']:.0f} / {best['tiers'][f'{t}-v1']['spl']:.2f}"
             for t in ("low", "medium", "high")]
    assert f"| planner-demo-s0 | {best['episode']} (" in text and " | ".join(cells) in text
    early = [c for c in export["validation_checks"] if c["episode"] <= 500]
    model, _ = report(files, "validation", upto=500)
    assert model["versions"][0]["rows"][1]["episode"] == max(early, key=mean_spl)["episode"]
    assert model["versions"][0]["rows"][1]["checks"] == len(early)


def test_validation_table_refuses_bench_results_and_bad_options():
    with pytest.raises(MjnavError, match="neither a run's validation export"):
        report([str(HELDOUT["v1"])], "validation")
    with pytest.raises(MjnavError, match="--upto only applies"):
        report([str(HELDOUT["v1"])], "tiers", upto=10)
    with pytest.raises(MjnavError, match="no validation check"):
        report([str(ISSUE21 / "validation_planner-s0.json")], "validation", upto=10)
