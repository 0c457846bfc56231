"""Record (or re-record) one shipped agent's golden episodes in tests/data/golden_episodes.json.

    python scripts/record_golden.py --agent dqn-paper --note "issue 21: dqn-paper row shipped (paper-s0)"

Runs ``tests.test_episode_records.replay`` for the agent on every golden tier, replaces
that agent's entries (or appends them, after the others, for a new agent), leaves
every other entry as it is, and appends the note to the file's ``about``. Use it only
when the agent's shipped weights change; the golden file is what the bit-for-bit test
demands.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.test_episode_records import GOLDEN_VERSION, replay  # noqa: E402

GOLDEN_PATH = ROOT / "tests" / "data" / "golden_episodes.json"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agent", required=True)
    parser.add_argument("--note", required=True, help="appended to the file's 'about'")
    args = parser.parse_args()
    golden = json.loads(GOLDEN_PATH.read_text())
    n = golden["episodes_per_tier"]
    for tier in sorted(golden["tiers"]):
        records = replay(f"{tier}-{GOLDEN_VERSION}", n, agents=(args.agent,))
        old = golden["tiers"][tier]
        kept = [r for r in old if r["agent"] != args.agent]
        first = next((i for i, r in enumerate(old) if r["agent"] == args.agent), len(kept))
        golden["tiers"][tier] = kept[:first] + records + kept[first:]
        print(f"{tier}: {len(records)} records of {args.agent}: "
              + ", ".join(f"{r['outcome']} {r['steps']}" for r in records))
    golden["about"] = golden["about"].rstrip() + " " + args.note.strip()
    GOLDEN_PATH.write_text(json.dumps(golden, indent=1) + "\n")


if __name__ == "__main__":
    main()
