"""``mjnav report --table validation``: training runs compared on the validation sets,
the table that choices (presets, ablations, a run's ``best.pt``) are made from.

Its inputs are not bench results: each run's validation export (written by
``python scripts/issue21_curves.py export``: the run's name, its config and every
validation check with SR and SPL per tier) and, optionally, a reference agent's scores
on the same validation episodes (``scripts/issue21_curves.py reference``: the agent,
``split: validation``, SR and SPL per tier). A run's row is its best check by mean SPL
over the tiers, which is what its ``best.pt`` holds, with the number of checks and the
mean SPL over all of them (how steady the run is). Optional ``--upto EPISODE`` keeps
only the checks at or before that episode, so runs of different lengths are compared
on one budget.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from mjnav.errors import MjnavError
from mjnav.io import read_text

TIER_NAMES = ("low", "medium", "high")


def _tier_name(key: str) -> str:
    return key.split("-")[0]  # low-v1 -> low; low -> low


def _version(tiers: dict) -> str:
    versions = {k.split("-")[1] if "-" in k else "v2" for k in tiers}  # a bare name is the newest version
    if len(versions) != 1:
        raise MjnavError(f"checks mix tier versions {sorted(versions)}")
    return versions.pop()


def _scores(tiers: dict, shown: str) -> dict:
    out = {}
    for key, value in tiers.items():
        try:
            sr, spl = float(value["success_rate"]), float(value["spl"])
        except (KeyError, TypeError, ValueError):
            raise MjnavError(f"{shown}: tier {key!r} has no numeric success_rate and spl") from None
        if not (math.isfinite(sr) and math.isfinite(spl) and 0 <= sr <= 1 and 0 <= spl <= 1):
            raise MjnavError(f"{shown}: tier {key!r} has success_rate {sr} or spl {spl} outside [0, 1]")
        out[_tier_name(key)] = {"success_rate": sr, "spl": spl}
    if sorted(out) != sorted(TIER_NAMES):
        raise MjnavError(f"{shown}: needs the tiers {', '.join(TIER_NAMES)}, has {', '.join(sorted(out))}")
    return out


def _mean_spl(scores: dict) -> float:
    return sum(v["spl"] for v in scores.values()) / len(scores)


def load_row(path: Path, shown: str, upto: "int | None") -> dict:
    """One row of the table from a run's validation export or a reference file."""
    text = read_text(path, shown, "result")
    try:
        doc = json.loads(text)
    except (ValueError, RecursionError) as e:
        raise MjnavError(f"result file {shown!r} is not JSON ({e})") from None
    if not isinstance(doc, dict):
        raise MjnavError(f"{shown} is not a validation export or reference (not a JSON object)")
    if isinstance(doc.get("validation_checks"), list):
        checks = [c for c in doc["validation_checks"] if upto is None or int(c.get("episode", 0)) <= upto]
        if not checks:
            raise MjnavError(f"{shown}: no validation check" + (f" at or before episode {upto}" if upto else ""))
        scored = [(c, _scores(c.get("tiers", {}), shown)) for c in checks]
        best, scores = max(scored, key=lambda cs: _mean_spl(cs[1]))
        return {"name": str(doc.get("run", Path(shown).stem)), "kind": "run", "file": shown,
                "version": _version(best["tiers"]), "episode": int(best["episode"]), "frames": best.get("frames"),
                "checks": len(checks), "steady_spl": sum(_mean_spl(s) for _, s in scored) / len(scored),
                "tiers": scores, "mean_spl": _mean_spl(scores), "tier": doc.get("config", {}).get("tier")}
    if doc.get("split") == "validation" and isinstance(doc.get("tiers"), dict):
        scores = _scores(doc["tiers"], shown)
        version = doc.get("tier_version") or ("v1" if "v1" in Path(shown).stem else "v2")
        return {"name": f"{doc.get('agent', '?')} (reference)", "kind": "reference", "file": shown,
                "version": version, "episodes_per_tier": doc.get("episodes_per_tier"), "tiers": scores,
                "mean_spl": _mean_spl(scores)}
    raise MjnavError(f"{shown} is neither a run's validation export (validation_checks) nor a validation "
                     "reference (split: validation); bench results go with --table tiers, leaderboard or seeds")


def build_validation(paths, shown, upto: "int | None" = None) -> dict:
    """The model: one table per tier version, reference rows first, then the runs in the order given."""
    rows = [load_row(p, s, upto) for p, s in zip(paths, shown)]
    versions = {}
    for row in rows:
        versions.setdefault(row["version"], []).append(row)
    out = []
    for version in sorted(versions):
        group = sorted(versions[version], key=lambda r: r["kind"] != "reference")
        out.append({"tier_version": version, "rows": group})
    return {"table": "validation", "upto": upto, "versions": out,
            "sources": [{"file": s} for s in shown]}


def render_validation(model: dict) -> str:
    """Markdown: per tier version, SR % / SPL per tier at each run's best check."""
    lines = []
    for v in model["versions"]:
        budget = f", checks up to episode {model['upto']}" if model.get("upto") else ""
        sizes = {r["episodes_per_tier"] for r in v["rows"] if r.get("episodes_per_tier")}
        size = f" ({sizes.pop()} episodes per tier)" if len(sizes) == 1 else ""
        lines += [f"**Tier version {v['tier_version']}**: validation sets{size}, each run at its "
                  f"best check by mean SPL (what its best.pt holds){budget}", "",
                  "| Run | best check: episode (frames) | low SR % / SPL | medium | high | mean SPL "
                  "| mean SPL over checks |", "|---|---|---|---|---|---|---|"]
        for r in v["rows"]:
            cells = [f"{100 * r['tiers'][t]['success_rate']:.0f} / {r['tiers'][t]['spl']:.2f}" for t in TIER_NAMES]
            if r["kind"] == "run":
                frames = f" ({int(r['frames']) // 1000}k)" if r.get("frames") is not None else ""
                where = f"{r['episode']}{frames}"
                steady = f"{r['steady_spl']:.3f} ({r['checks']})"
            else:
                where, steady = "-", "-"
            lines.append(f"| {r['name']} | {where} | {' | '.join(cells)} | {r['mean_spl']:.3f} | {steady} |")
        lines.append("")
    lines += ["Sources: " + ", ".join(f"`{s['file']}`" for s in model["sources"])]
    return "\n".join(lines) + "\n"
