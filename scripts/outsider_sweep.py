#!/usr/bin/env python
"""Outsider sweep: use mjnav the way a stranger would, and check that it fails well.

The reliability contract (README, "Agent contract, enforced", and the issue "Nothing
crashes, hangs, lies or loses work") says that every bad input ends a command with
ONE line on stderr (``mjnav <cmd>: error: ...``) and exit status 2: never a Python
traceback, never a hang, never exit 0 while doing something wrong, and no hidden
temporary file (``.NAME.XXXX.partial.mp4``, ``.last.pt.XXXX``) left behind.

This script (the runner; the catalog is ``scripts/outsider_cases/``) runs outsider
cases, each as its own subprocess in its own temporary directory (the working
directory of the case, also on ``PYTHONPATH`` so that plug-in agents written there
import), and classifies every result:

* ``error`` cases must exit 2 (137 for an agent that SIGKILLs itself, as README says)
  with exactly one non-empty stderr line and no traceback (a stderr line without the
  expected fragment is only a warning);
* ``ok`` cases must exit 0 (and leave the files they name);
* a case that runs past its timeout is a HANG; hidden files left in the case's
  directory are ``leftover-temp``; processes of the case still alive after it exited
  are ``orphan-process``.

CLI cases run ``python -m mjnav.cli ...``; Python API cases run ``python -c CODE``,
where a ``MjnavError`` (the one error type for bad input) becomes one stderr line and
exit 2, and any other exception is left to print its traceback. Cases are cheap:
``--tier low-v1``, one episode, 50 perf steps, 160x120 top-view videos, two-episode
training runs of 20 steps. Read-only-directory cases are skipped when running as root,
which ignores permissions. Nothing is written outside the sweep's temporary folder
but Ray's own session files (the episode-set cases always pass ``--dir``; no case can
publish weights).

Run from the repository root with the project's environment active::

    python scripts/outsider_sweep.py --jobs 2              # everything (about 23 min on 2 cores)
    python scripts/outsider_sweep.py --only render-plugin  # the cases whose id contains the text
    python scripts/outsider_sweep.py --only train-out,perf-json  # several, comma-separated
    python scripts/outsider_sweep.py --list                # ids and expectations, nothing run
    python scripts/outsider_sweep.py --json sweep.json     # also write every result as JSON

It prints a progress line per case, then a markdown table of the failures and the
counts per category. Exit status: 1 if any case failed, else 0.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path


from outsider_cases import catalog
from outsider_cases.kit import CATEGORIES, IS_ROOT, TEMPLATE_RUN, Case


# --------------------------------------------------------------------------- running and judging

def hidden_files(root: Path) -> set:
    """Paths (relative to ``root``) of files and folders whose name starts with a dot."""
    found = set()
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            if name.startswith("."):
                found.add(os.path.relpath(os.path.join(dirpath, name), root))
    return found


def alive_in_group(pgid: int) -> bool:
    """Whether a live (not zombie) process of process group ``pgid`` remains."""
    proc = Path("/proc")
    if not proc.is_dir():
        try:
            os.killpg(pgid, 0)
            return True
        except (ProcessLookupError, PermissionError):
            return False
    for entry in proc.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if len(fields) > 2 and fields[2] == str(pgid) and fields[0] not in ("Z", "X"):
            return True
    return False


def kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def make_unwritable_writable(root: Path) -> None:
    for dirpath, dirnames, _ in os.walk(root):
        for name in dirnames:
            try:
                os.chmod(os.path.join(dirpath, name), 0o755)
            except OSError:
                pass


def run_case(case: Case, root: Path) -> dict:
    """Run one case in its own directory and return its result (see :func:`judge`)."""
    result = {"id": case.id, "expect": case.expect, "unsure": case.unsure, "rc": None, "wall_s": 0.0,
              "stdout_tail": "", "stderr": "", "status": "", "category": "", "detail": "", "warning": ""}
    if case.needs_non_root and IS_ROOT:
        result.update(status="SKIP", detail="root ignores permissions")
        return result
    tmp = root / case.id
    tmp.mkdir()
    try:
        if case.setup is not None:
            case.setup(tmp)
    except Exception as e:  # a broken setup is reported, not raised
        result.update(status="FAIL", category="setup-error", detail=f"{type(e).__name__}: {e}"[:200])
        return result
    before = hidden_files(tmp)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(tmp), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    for key, value in case.env.items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value.replace("{tmp}", str(tmp))
    if case.code is not None:
        cmd = [sys.executable, "-c", case.code]
    else:
        cmd = [sys.executable, "-m", "mjnav.cli", *[a.replace("{tmp}", str(tmp)) for a in case.argv]]
    result["command"] = cmd if case.code is None else [sys.executable, "-c", "<api case>"]
    started = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=tmp, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, errors="replace", start_new_session=True)
    timed_out = False
    try:
        stdout, stderr = proc.communicate(timeout=case.timeout)
    except subprocess.TimeoutExpired:
        timed_out = True
        kill_group(proc.pid)
        stdout, stderr = proc.communicate()
    result["wall_s"] = round(time.monotonic() - started, 1)
    orphans = False
    if not timed_out:
        for _ in range(4):  # workers may take a moment to follow their parent
            orphans = alive_in_group(proc.pid)
            if not orphans:
                break
            time.sleep(0.5)
        if orphans:
            kill_group(proc.pid)
    leftovers = sorted(hidden_files(tmp) - before) if case.check_temp else []
    missing = [p for p in case.outputs if not list(tmp.glob(p))]
    result.update(rc=None if timed_out else proc.returncode, stdout_tail=stdout[-2000:], stderr=stderr[-4000:],
                  leftovers=leftovers, missing_outputs=missing, orphans=orphans)
    result.update(judge(case, result["rc"], stderr, timed_out, leftovers, missing, orphans))
    return result


def stderr_lines(stderr: str) -> list:
    return [line for line in stderr.splitlines() if line.strip()]


def judge(case: Case, rc, stderr: str, timed_out: bool, leftovers: list, missing: list, orphans: bool) -> dict:
    """PASS or FAIL with a category and a one-line detail."""
    lines = stderr_lines(stderr)
    first = lines[0] if lines else "(no stderr)"
    traceback = "Traceback" in stderr
    detail = f"Traceback... {lines[-1]}" if traceback and lines else first
    if len(lines) > 1 and not traceback:
        detail = f"{len(lines)} lines: {first} ... {lines[-1]}"
    category = ""
    if timed_out:
        category, detail = "hang", f"no exit after {case.timeout:g} s; last stderr: {lines[-1] if lines else '-'}"
    elif traceback:
        category = "traceback"
    elif case.expect == "ok":
        if rc != 0:
            category = "wrong-exit"
        elif missing:
            category, detail = "missing-output", f"exit 0 but no {', '.join(missing)}"
    elif rc == 0:
        category = "exit-0-but-should-fail"
        detail = f"exit 0; {first}" if lines else "exit 0, nothing on stderr"
    elif rc != case.status:
        category = "wrong-exit"
    elif len(lines) != 1:
        category = "multi-line"
    if leftovers:
        if category:
            detail += f" (and left {', '.join(leftovers)})"
        else:
            category, detail = "leftover-temp", f"left {', '.join(leftovers)}"
    if not category and orphans:
        category, detail = "orphan-process", "processes of the case outlived it"
    warning = ""
    if (not category and case.expect == "error" and case.fragment and lines
            and case.fragment.lower() not in lines[0].lower()):
        warning = f"error line lacks {case.fragment!r}"
    usage = bool(lines) and lines[0].startswith("usage:")
    return {"status": "FAIL" if category else "PASS", "category": category, "detail": detail[:300],
            "warning": warning, "argparse_usage": usage and category == "multi-line"}


def shell_line(case: Case) -> str:
    """How to reproduce a CLI case by hand (from a directory prepared like the case's)."""
    if case.code is not None:
        return f"python scripts/outsider_sweep.py --only {case.id}"
    env = " ".join(f"-u {k}" if v is None else f'{k}="$PWD"' if v == "{tmp}" else f"{k}={shlex.quote(v)}"
                   for k, v in case.env.items())
    return (f"env {env} " if env else "") + "mjnav " + " ".join(shlex.quote(a) for a in case.argv)


def md(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def summarize(results: list, cases: dict) -> str:
    failures = [r for r in results if r["status"] == "FAIL"]
    passed = sum(r["status"] == "PASS" for r in results)
    skipped = sum(r["status"] == "SKIP" for r in results)
    out = [""]
    if failures:
        out += ["## Failures", "", "| id | expected | rc | stderr (first line, or Traceback's last) | wall s |",
                "|---|---|---|---|---|"]
        for r in sorted(failures, key=lambda r: (CATEGORIES.index(r["category"]), r["id"])):
            rc = "hang" if r["category"] == "hang" else r["rc"]
            out.append(f"| {r['id']} | {r['expect']} | {rc} | {r['category']}: {md(r['detail'][:160])} | "
                       f"{r['wall_s']} |")
        out.append("")
    warned = [r for r in results if r["warning"]]
    if warned:
        out += ["## Passed with a warning", ""] + [f"- {r['id']}: {r['warning']}: {md(r['detail'][:120])}"
                                                  for r in warned] + [""]
    unsure = [r for r in results if r["unsure"]]
    if unsure:
        out += ["## Expectations that are a judgement call", ""]
        out += [f"- {r['id']} ({r['expect']}, {r['status']}): {r['unsure']}" for r in unsure] + [""]
    out += ["## Counts", "", f"- cases: {len(results)}, passed: {passed}, failed: {len(failures)}, "
                             f"skipped: {skipped}"]
    for category in CATEGORIES:
        n = sum(r["category"] == category for r in failures)
        if n:
            usage = sum(r.get("argparse_usage", False) for r in failures if r["category"] == category)
            note = f" ({usage} of them argparse usage messages)" if usage else ""
            out.append(f"- {category}: {n}{note}")
    return "\n".join(out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="Run mjnav's outsider cases and report the failures.")
    parser.add_argument("--jobs", type=int, default=2, help="cases run at once (default 2)")
    parser.add_argument("--only", default=None, metavar="SUBSTR",
                        help="run the cases whose id contains SUBSTR (or one of several, comma-separated)")
    parser.add_argument("--json", default=None, metavar="PATH", help="write every result to this JSON file")
    parser.add_argument("--list", action="store_true", help="list the cases and exit")
    parser.add_argument("--keep", action="store_true", help="keep the cases' directories (their path is printed)")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error("--jobs must be >= 1")
    cases = catalog()
    if args.only:
        wanted = [w for w in args.only.split(",") if w]
        cases = [c for c in cases if any(w in c.id for w in wanted)]
    if args.list:
        for c in cases:
            print(f"{c.id:<50} {c.expect:<5} {shell_line(c) if c.code is None else '(python -c)'}")
        print(f"{len(cases)} cases")
        return 0
    if not cases:
        print(f"outsider_sweep: no case id contains {args.only!r}", file=sys.stderr)
        return 2
    root = Path(tempfile.mkdtemp(prefix="mjnav-sweep-"))
    TEMPLATE_RUN.root = root
    by_id = {c.id: c for c in cases}
    print(f"outsider_sweep: {len(cases)} cases, {args.jobs} at a time, in {root}"
          + (" (as root: read-only cases skipped)" if IS_ROOT else ""), flush=True)
    results = []
    started = time.monotonic()
    try:
        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            futures = {pool.submit(run_case, c, root): c for c in cases}
            for done, future in enumerate(as_completed(futures), 1):
                r = future.result()
                results.append(r)
                extra = f"{r['category']}: {r['detail'][:90]}" if r["status"] == "FAIL" else (
                    r["detail"] or r["warning"])
                print(f"[{done:3d}/{len(cases)}] {r['status']:4s} {r['id']:<48} rc={str(r['rc']):>4} "
                      f"{r['wall_s']:6.1f}s  {extra}", flush=True)
    finally:
        if not args.keep:
            make_unwritable_writable(root)
            shutil.rmtree(root, ignore_errors=True)
    results.sort(key=lambda r: list(by_id).index(r["id"]))
    for r in results:
        r["reproduce"] = shell_line(by_id[r["id"]])
    print(summarize(results, by_id))
    print(f"\nwall time {time.monotonic() - started:.0f} s" + (f"; directories kept in {root}" if args.keep else ""))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1) + "\n")
        print(f"results: {args.json}")
    return 1 if any(r["status"] == "FAIL" for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
