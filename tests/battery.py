"""The fault battery: bad input of every kind, and how each case ended.

Kinds
    parameters    TOML files: random names, values (any float, huge integers, booleans,
                  strings, arrays), presets, top-level keys and broken syntax
    simulate      ``simulate`` options, each case run on both engines
    robustness    ``robustness`` options
    cli           the command line as a new user meets it: delays, durations, plot and
                  output paths, gains and weights, robots and folders, missing
                  Matplotlib, a closed pipe (a fixed list, cycled)
    targets       ``regenerate --generated`` at folders and files of every sort
    artefacts     tampered generated files (byte flips, swaps, truncation, edited JSON)
    cache         planted or damaged entries of the compile cache
    crashes       SIGTERM, SIGINT and a hard exit at random moments of a regeneration

Outcomes
    accepted        ran, and what it wrote is valid (strict JSON, finite numbers)
    clean           refused with exit 2 and one line naming the culprit
    traceback       anything else that escaped: an exception, a second line, exit 1
    hang            no answer within the time limit
    silently wrong  accepted though it breaks a documented rule, the two engines
                    disagreeing, planted code run, or a file lost

Each case's expectation comes from the documented rules (``parameters.PLAUSIBLE``,
the setting ranges in the docs), not from the code under test.
``python tests/battery.py [--examples N]`` prints the table; ``test_battery.py``
runs a smaller battery and requires no traceback, hang or silently wrong case.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import functools
import importlib.util
import io
import json
import math
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np
from helpers import TALL_ROBOT, interruptible, tree

from twr_symbolic import cli, generated, parameters
from twr_symbolic.runtime import artefacts

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "generated"
OUTCOMES = ("accepted", "clean", "traceback", "hang", "silently wrong")


class Tally:
    """Counts per kind and outcome, with the first few failing cases kept."""

    def __init__(self):
        self.counts: collections.Counter = collections.Counter()
        self.failures: list[tuple[str, str, str]] = []

    def add(self, kind: str, outcome: str, case: str = "") -> str:
        self.counts[kind, outcome] += 1
        if outcome in ("traceback", "hang", "silently wrong") and len(self.failures) < 50:
            self.failures.append((kind, outcome, case[:400]))
        return outcome

    def bad(self) -> int:
        return sum(n for (_, o), n in self.counts.items() if o not in ("accepted", "clean"))

    def table(self) -> str:
        kinds = sorted({k for k, _ in self.counts}, key=KINDS.index)
        lines = [
            "| kind | tried | " + " | ".join(OUTCOMES) + " |",
            "|---|---|" + "---|" * len(OUTCOMES),
        ]
        for kind in kinds:
            row = [self.counts[kind, o] for o in OUTCOMES]
            lines.append(f"| {kind} | {sum(row)} | " + " | ".join(map(str, row)) + " |")
        return "\n".join(lines)


class _Hang(BaseException):
    pass


def run_cli(argv: list[str], timeout: int = 120) -> tuple[str, int | None, str, str]:
    """Run the command line in this process: (how it ended, status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()

    def alarm(_signum, _frame):
        raise _Hang

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(timeout)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                status = cli.main(argv)
            except SystemExit as exc:  # argparse
                status = exc.code
        ended = "returned"
    except _Hang:
        ended, status = "hang", None
    except Exception as exc:
        ended, status = "traceback", None
        err.write(f"{type(exc).__name__}: {exc}")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return ended, status, out.getvalue(), err.getvalue()


def _strict_json(text: str):
    def refuse(constant):
        raise ValueError(f"bare {constant} in JSON")

    return json.loads(text, parse_constant=refuse)


def _refusal(status, err: str, culprits) -> bool:
    """Exit 2 with one line of ours naming a culprit, or argparse's message naming it."""
    lines = err.strip().splitlines()
    if status != 2 or not lines:
        return False
    if ": error: argument " in lines[-1]:  # argparse: the usage, then one line naming it
        return any(c in lines[-1] for c in culprits)
    return (
        len(lines) == 1
        and lines[0].startswith("twr-symbolic: error: ")
        and any(c in lines[0] for c in culprits)
    )


# --- parameter files ----------------------------------------------------------------------


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return (
            "nan"
            if math.isnan(value)
            else ("inf" if value > 0 else "-inf")
            if math.isinf(value)
            else repr(value)
        )
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return "{ a = 1 }"


def random_value(rng: random.Random, name: str):
    """A parameter value: mostly near the preset's, often extreme, sometimes not a number."""
    nominal = parameters.load("paper").as_dict().get(name) or 1e-3
    choice = rng.random()
    if choice < 0.45:
        return nominal * 10 ** rng.uniform(-6, 6) * rng.choice((1, 1, 1, -1))
    if choice < 0.6:
        return nominal * rng.uniform(0.2, 5)
    if choice < 0.8:
        return rng.choice([0.0, -0.0, 1e-300, 5e-324, 1e308, -1e308, math.nan, math.inf,
                           -math.inf, 1e-12, 1e12, 1.0, 0.5, 10.0])  # fmt: skip
    if choice < 0.9:
        return rng.choice([0, 1, -1, 10**400, 2**64 + 1, 3])
    return rng.choice([True, False, "0.7", "", [0.7], {"a": 1}])


def random_parameter_file(rng: random.Random) -> str:
    names = rng.sample(parameters.NAMES, rng.randint(0, 5))
    if rng.random() < 0.1:
        names.append(rng.choice(["mass", "Kt", "j_psi", "G"]))
    body = "".join(f"{n} = {_toml_value(random_value(rng, n))}\n" for n in names if n)
    head = ""
    roll = rng.random()
    if roll < 0.15:
        head = f"preset = {_toml_value(rng.choice(['paper', 'table-i', 'nxt', 3, True]))}\n"
    elif roll < 0.2:
        head = 'units = "SI"\n'
    text = head + ("parameters = 3\n" if rng.random() < 0.03 else "[parameters]\n" + body)
    if rng.random() < 0.05:
        text = text[: rng.randint(0, len(text))] + rng.choice(["[", "=", '"', "]]"])
    return text


def _expected_parameter_culprits(text: str) -> list[str] | None:
    """The documented rules, applied independently: ``None`` if the file is valid,
    else the names an error message may cite."""
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return ["not valid TOML"]
    bad = sorted(set(document) - {"preset", "parameters"})
    preset = document.get("preset", "paper")
    if not isinstance(preset, str) or preset not in parameters.PRESETS:
        bad.append("preset")
    table = document.get("parameters", {})
    if not isinstance(table, dict):
        bad.append("parameters")
        table = {}
    for name, value in table.items():
        if name not in parameters.NAMES:
            bad.append(f"'{name}'")
            continue
        number = isinstance(value, (int, float)) and not isinstance(value, bool)
        if not number or (isinstance(value, int) and abs(value) > 1e308):
            bad.append(f"'{name}'")
            continue
        low, high = parameters.PLAUSIBLE[name]
        zero_ok = name in ("J_m", "K_b", "K_t", "f_m", "f_w")
        if not (math.isfinite(value) and (low <= value <= high or (zero_ok and value == 0))):
            bad.append(f"'{name}'")
    return bad or None


def check_parameter_file(text: str, tally: Tally, folder: Path) -> str:
    path = folder / "robot.toml"
    path.write_text(text)
    ended, status, out, err = run_cli(["report", "--params", str(path), "--json"])
    if ended != "returned":
        return tally.add("parameters", ended, text + err)
    culprits = _expected_parameter_culprits(text)
    if status == 0:
        if culprits is not None:
            return tally.add("parameters", "silently wrong", f"accepted {culprits}: {text}")
        try:
            report = _strict_json(out)
        except ValueError as exc:
            return tally.add("parameters", "silently wrong", f"{exc}: {text}")
        gains = np.array(report["lqr"]["K"] + report["backstepping"]["K_equivalent"])
        ok = np.all(np.isfinite(gains))
        return tally.add("parameters", "accepted" if ok else "silently wrong", text)
    # A valid file may still fail its design: then the message names the file.
    names = culprits if culprits is not None else [str(path)]
    if _refusal(status, err, names):
        return tally.add("parameters", "clean")
    return tally.add("parameters", "traceback", f"{text}\n{err}")


# --- simulate and robustness options ---------------------------------------------------------


def _text(value) -> str:
    return value if isinstance(value, str) else repr(value)


SIMULATE_OPTIONS: dict[str, tuple[Callable[[random.Random], object], Callable, str]] = {
    # option: (draw a value, is it valid per the documented rule, the name errors cite)
    "--psi0": (
        lambda r: r.choice(
            [0.1, -0.3, 1.2, 2.0, -4.0, math.nan, math.inf, 1e308, "x", r.uniform(-3, 3)]
        ),
        lambda v: isinstance(v, float) and math.isfinite(v),
        "psi0",
    ),
    "--duration": (
        lambda r: r.choice(
            [1e-9, 4e-4, 6e-4, 0.05, 0.2, 600.0001, 1e9, -1.0, 0.0, math.nan, math.inf, "1s"]
        ),
        lambda v: isinstance(v, float) and math.isfinite(v) and 1 <= round(v / 1e-3) <= 600_000,
        "duration",
    ),
    "--delay": (
        lambda r: r.choice([0, 1, 5, 63, 64, 5000, -1, 2**64, "1.5"]),
        lambda v: isinstance(v, int) and 0 <= v <= 63,
        "delay",
    ),
    "--gyro-noise": (
        lambda r: r.choice([0.0, 0.02, 1.0, -0.01, math.inf, math.nan, 1e4, "loud"]),
        lambda v: isinstance(v, float) and math.isfinite(v) and 0 <= v <= 1e3,
        "gyro_noise",
    ),
    "--encoder-counts": (
        lambda r: r.choice([0, 1, 360, 2**31 - 1, 2**31, 2**64 + 1, -5, "many"]),
        lambda v: isinstance(v, int) and 0 <= v <= 2**31 - 1,
        "encoder_counts",
    ),
    "--v-max": (
        lambda r: r.choice([8.0, 0.5, 1e6, 0.0, -8.0, math.inf, math.nan]),
        lambda v: isinstance(v, float) and math.isfinite(v) and v > 0,
        "v_max",
    ),
    "--seed": (
        lambda r: r.choice([0, 7, 2**64 - 1, 2**64, -1, "s"]),
        lambda v: isinstance(v, int) and 0 <= v <= 2**64 - 1,
        "seed",
    ),
    "--scenario": (
        lambda r: r.choice(["balance", "sine", "yaw-ramp", "xy", "loop"]),
        lambda v: v in ("balance", "sine", "yaw-ramp", "xy"),
        "--scenario",
    ),
    "--controller": (
        lambda r: r.choice(["lqr", "backstepping", "pid"]),
        lambda v: v in ("lqr", "backstepping"),
        "--controller",
    ),
    "--plant": (
        lambda r: r.choice(["exact", "paper", "linear", "toy"]),
        lambda v: v in ("exact", "paper", "linear"),
        "--plant",
    ),
}


def random_simulate_options(rng: random.Random) -> dict[str, object]:
    chosen = rng.sample(sorted(SIMULATE_OPTIONS), rng.randint(1, 4))
    options = {option: SIMULATE_OPTIONS[option][0](rng) for option in chosen}
    # Valid runs stay short, so the battery runs in minutes.
    duration = options.get("--duration")
    if not isinstance(duration, float) or not 0 < duration <= 0.2:
        if SIMULATE_OPTIONS["--duration"][1](duration) or "--duration" not in options:
            options["--duration"] = rng.choice([0.05, 0.2])
    return options


def _argv(options: dict[str, object]) -> list[str]:
    return [f"{option}={_text(value)}" for option, value in options.items()]


def check_simulate(options: dict[str, object], tally: Tally) -> str:
    wrong = [o for o, v in options.items() if not SIMULATE_OPTIONS[o][1](v)]
    delay, duration = options.get("--delay", 0), options.get("--duration")
    if "--delay" not in wrong and "--duration" not in wrong and isinstance(duration, float):
        if delay >= round(duration / 1e-3):  # the documented rule: below the run's length
            wrong.append("--delay")
    invalid = [SIMULATE_OPTIONS[o][2] for o in wrong] + wrong  # our name, or argparse's
    case = " ".join(_argv(options))
    results = {}
    for engine in ("python", "c"):
        argv = ["simulate", *_argv(options), "--engine", engine, "--json"]
        ended, status, out, err = run_cli(argv)
        if ended != "returned":
            return tally.add("simulate", ended, f"{case} [{engine}] {err}")
        if status == 0:
            if invalid:
                return tally.add("simulate", "silently wrong", f"accepted {invalid}: {case}")
            try:
                summary = _strict_json(out)
            except ValueError as exc:
                return tally.add("simulate", "silently wrong", f"{exc}: {case}")
            results[engine] = (summary["status"], summary["fell_at"], summary["final_state"])
        elif _refusal(status, err, invalid or ["never"]):
            results[engine] = "refused"
        else:
            return tally.add("simulate", "traceback", f"{case} [{engine}]\n{err}")
    python, c = results["python"], results["c"]
    if python == "refused" or c == "refused":
        agree = python == c
    else:
        agree = python[:2] == c[:2] and np.allclose(
            np.array(python[2], dtype=float),
            np.array(c[2], dtype=float),
            rtol=0,
            atol=1e-9,
            equal_nan=True,
        )
    if not agree:
        return tally.add("simulate", "silently wrong", f"engines disagree: {case}: {results}")
    return tally.add("simulate", "clean" if python == "refused" else "accepted")


ROBUSTNESS_OPTIONS = {
    "--runs": (
        lambda r: r.choice([1, 2, 0, -1, 100_001, 10**9, "x", 2.5]),
        lambda v: isinstance(v, int) and 1 <= v <= 100_000,
        "runs",
    ),
    "--mismatch": (
        lambda r: r.choice([0.0, 0.2, 0.99, 1.0, -0.1, math.nan, math.inf]),
        lambda v: isinstance(v, float) and math.isfinite(v) and 0 <= v <= 0.99,
        "mismatch",
    ),
    "--gyro-noise": SIMULATE_OPTIONS["--gyro-noise"],
    "--encoder-counts": SIMULATE_OPTIONS["--encoder-counts"],
    "--delay": SIMULATE_OPTIONS["--delay"],
    "--seed": SIMULATE_OPTIONS["--seed"],
    "--threads": (
        lambda r: r.choice([1, 2, 0, -2, 5000]),
        lambda v: isinstance(v, int) and 1 <= v <= 1024,
        "threads",
    ),
}


def random_robustness_options(rng: random.Random) -> dict[str, object]:
    chosen = rng.sample(sorted(ROBUSTNESS_OPTIONS), rng.randint(1, 3))
    options = {option: ROBUSTNESS_OPTIONS[option][0](rng) for option in chosen}
    if ROBUSTNESS_OPTIONS["--runs"][1](options.get("--runs")) or "--runs" not in options:
        options["--runs"] = rng.choice([1, 2])  # valid studies stay small
    return options


def check_robustness(options: dict[str, object], tally: Tally) -> str:
    wrong = [o for o, v in options.items() if not ROBUSTNESS_OPTIONS[o][1](v)]
    invalid = [ROBUSTNESS_OPTIONS[o][2] for o in wrong] + wrong
    case = " ".join(_argv(options))
    ended, status, out, err = run_cli(["robustness", *_argv(options), "--json"])
    if ended != "returned":
        return tally.add("robustness", ended, f"{case} {err}")
    if status == 0:
        if invalid:
            return tally.add("robustness", "silently wrong", f"accepted {invalid}: {case}")
        try:
            _strict_json(out)
        except ValueError as exc:
            return tally.add("robustness", "silently wrong", f"{exc}: {case}")
        return tally.add("robustness", "accepted")
    if _refusal(status, err, invalid or ["never"]):
        return tally.add("robustness", "clean")
    return tally.add("robustness", "traceback", f"{case}\n{err}")


# --- the command line as a new user meets it ----------------------------------------------------

#: (case, argv, outcome, words): "clean" cases must be refused naming one of the words;
#: "accepted" ones must succeed with each word in their standard error (a warning).
#: ``{tmp}`` and ``{robot}`` stand for a scratch folder and the tall example robot.
CLI_CASES: tuple[tuple[str, list[str], str, tuple[str, ...]], ...] = (
    ("delay of 5000 samples", ["simulate", "--delay", "5000"], "clean", ("delay",)),
    (
        "delay beyond a 1 s run",
        ["simulate", "--delay", "100000", "--duration", "1"],
        "clean",
        ("delay",),
    ),
    (
        "delay as long as the run",
        ["simulate", "--delay", "50", "--duration", "0.05"],
        "clean",
        ("delay",),
    ),
    (
        "delay as long as the run, Python",
        ["simulate", "--delay", "50", "--duration", "0.05", "--engine", "python"],
        "clean",
        ("delay",),
    ),
    ("a run of 1e9 s", ["simulate", "--duration", "1e9"], "clean", ("--max-duration",)),
    (
        "a run beyond its explicit bound",
        ["simulate", "--duration", "2", "--max-duration", "1"],
        "clean",
        ("--max-duration",),
    ),
    ("a bound of zero", ["simulate", "--max-duration", "0"], "clean", ("max_duration",)),
    ("a bound of nan", ["simulate", "--max-duration", "nan"], "clean", ("max_duration",)),
    (
        "a long run within its bound",
        ["simulate", "--duration", "700", "--max-duration", "800", "--engine", "c"],
        "accepted",
        (),
    ),
    ("psi0 nan", ["simulate", "--psi0", "nan"], "clean", ("psi0",)),
    ("psi0 -inf", ["simulate", "--psi0", "-inf"], "clean", ("psi0",)),
    (
        "plot into a missing folder",
        ["simulate", "--plot", "/missing/dir/x.png"],
        "clean",
        ("/missing/dir/x.png",),
    ),
    ("plot into a file", ["simulate", "--plot", "{tmp}/a-file"], "clean", ("a-file",)),
    (
        "robustness plot into /proc",
        ["robustness", "--runs", "1", "--plot", "/proc/x"],
        "clean",
        ("/proc/x",),
    ),
    ("demo into /proc", ["demo", "--out", "/proc/x", "--no-plots"], "clean", ("/proc/x",)),
    ("negative pitch gain", ["simulate", "--pitch-gains", "-1,15,15,15"], "clean", ("c_1",)),
    ("negative yaw gains", ["report", "--yaw-gains", "-20,-20"], "clean", ("c_1",)),
    ("three pitch gains", ["report", "--pitch-gains", "15,15,15"], "clean", ("4 gains",)),
    ("gains nan", ["report", "--pitch-gains", "nan,15,15,15"], "clean", ("c_1",)),
    ("gains not numbers", ["report", "--pitch-gains", "a,b"], "clean", ("--pitch-gains",)),
    ("negative Q", ["report", "--lqr-q", "-1,1,1,1"], "clean", ("Q",)),
    ("three Q weights", ["report", "--lqr-q", "1,1,1"], "clean", ("Q",)),
    ("R of zero", ["report", "--lqr-r", "0"], "clean", ("R",)),
    ("R nan", ["report", "--lqr-r", "nan"], "clean", ("R",)),
    (
        "unknown normalization",
        ["report", "--flat-normalization", "huge"],
        "clean",
        ("--flat-normalization",),
    ),
    (
        "Q of zero: marginal",
        ["report", "--lqr-q", "0,0,0,0"],
        "accepted",
        ("only marginally stable",),
    ),
    (
        "gains of 1e6: saturating",
        ["report", "--pitch-gains", "1e6,1e6,1e6,1e6"],
        "accepted",
        ("saturates both motors",),
    ),
    (
        "another robot's plant",
        ["simulate", "--plant-params", "{robot}"],
        "accepted",
        ("mismatch run",),
    ),
    (
        "a missing plant file",
        ["simulate", "--plant-params", "{tmp}/none.toml"],
        "clean",
        ("none.toml",),
    ),
    ("a missing robot file", ["simulate", "--params", "{tmp}/none.toml"], "clean", ("none.toml",)),
    (
        "a missing generated folder",
        ["simulate", "--generated", "{tmp}/nothing"],
        "clean",
        ("nothing",),
    ),
    (
        "a file as the generated folder",
        ["robustness", "--generated", "{tmp}/a-file"],
        "clean",
        ("a-file",),
    ),
    (
        "a generated folder with a broken manifest",
        ["simulate", "--generated", "{tmp}/broken"],
        "clean",
        ("manifest.json",),
    ),
    ("demo without matplotlib", ["demo", "--out", "{tmp}/demo"], "clean", ("pip install",)),
    (
        "simulate plot without matplotlib",
        ["simulate", "--plot", "{tmp}"],
        "clean",
        ("pip install",),
    ),
)


def _without_matplotlib():
    """``importlib.util.find_spec`` that finds no matplotlib (the CLI's check)."""
    real = importlib.util.find_spec
    return lambda name, *args: None if name == "matplotlib" else real(name, *args)


def check_cli_case(index: int, tally: Tally, tmp: Path) -> str:
    """Run :data:`CLI_CASES` ``[index]`` (cycling) in a scratch folder."""
    case, argv, outcome, words = CLI_CASES[index % len(CLI_CASES)]
    tmp.mkdir(parents=True, exist_ok=True)
    (tmp / "a-file").write_text("not a folder\n")
    if not (tmp / "broken").exists():
        shutil.copytree(COMMITTED, tmp / "broken")
        (tmp / "broken" / "manifest.json").write_text("{")
    argv = [a.format(tmp=tmp, robot=TALL_ROBOT) for a in argv]
    with contextlib.ExitStack() as stack:
        if "matplotlib" in case:
            stack.enter_context(_patched(importlib.util, "find_spec", _without_matplotlib()))
        ended, status, _, err = run_cli(argv, timeout=300)
    if ended != "returned":
        return tally.add("cli", ended, f"{case}: {err}")
    if outcome == "clean":
        if status == 0:
            return tally.add("cli", "silently wrong", f"{case}: accepted")
        if not _refusal(status, err, words):
            return tally.add("cli", "traceback", f"{case}: {status} {err}")
        return tally.add("cli", "clean")
    if status != 0 or not all(w in err for w in words) or "Traceback" in err:
        return tally.add("cli", "traceback", f"{case}: {status} {err}")
    return tally.add("cli", "accepted")


@contextlib.contextmanager
def _patched(owner, name: str, value):
    previous = getattr(owner, name)
    setattr(owner, name, value)
    try:
        yield
    finally:
        setattr(owner, name, previous)


def check_pipe(tally: Tally) -> str:
    """``report | head -3``: the reader goes away, and the command says nothing about it."""
    done = subprocess.run(
        f"{sys.executable} -m twr_symbolic report | head -3", shell=True,
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    if done.stderr or len(done.stdout.splitlines()) != 3:
        return tally.add("cli", "traceback", f"report | head -3: {done.stderr}")
    return tally.add("cli", "clean")


# --- regeneration targets ---------------------------------------------------------------------


def random_target(rng: random.Random, tmp: Path) -> tuple[str, str]:
    """A target for ``--out`` in ``tmp`` (home is ``tmp/users/me``, cwd ``tmp/work``):
    (the path given, what it is). Every one of them must be refused."""
    home, work = tmp / "users" / "me", tmp / "work"
    kind = rng.choice(
        ["empty", "blank", "cwd", "cwd-parent", "home", "home-parent", "checkout", "file",
         "under-file", "foreign", "ours+extra", "ours+nested-extra", "foreign-symlink", "root"]
    )  # fmt: skip
    if kind == "empty":
        return "", kind
    if kind == "blank":
        return "   ", kind
    if kind == "cwd":
        return rng.choice([".", "./", str(work), "../work"]), kind
    if kind == "cwd-parent":
        return rng.choice(["..", str(tmp)]), kind
    if kind == "home":
        return str(home), kind
    if kind == "home-parent":
        return str(home.parent), kind
    if kind == "root":
        return "/", kind
    name = f"t{rng.randrange(10**9)}"
    if kind == "checkout":
        (tmp / name / ".git").mkdir(parents=True)
        (tmp / name / "src.py").write_text("x = 1\n")
        return str(tmp / name), kind
    if kind in ("file", "under-file"):
        (tmp / name).write_text("keep\n")
        return str(tmp / name / ("out" if kind == "under-file" else "")), kind
    if kind == "foreign":
        (tmp / name / "sub").mkdir(parents=True)
        (tmp / name / rng.choice(["thesis.tex", "manifest.json", "data.csv"])).write_text("{}")
        return str(tmp / name), kind
    if kind == "foreign-symlink":
        (tmp / f"{name}-real").mkdir()
        (tmp / f"{name}-real" / "notes.txt").write_text("mine\n")
        (tmp / name).symlink_to(tmp / f"{name}-real")
        return str(tmp / name), kind
    shutil.copytree(COMMITTED, tmp / name)
    where = tmp / name / ("casadi" if kind == "ours+nested-extra" else "")
    (where / rng.choice(["notes.txt", "extra.casadi", "twr_mine.h"])).write_text("mine\n")
    return str(tmp / name), kind


def check_target(rng: random.Random, tally: Tally) -> str:
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        (tmp / "users" / "me").mkdir(parents=True)
        (tmp / "users" / "me" / "notes.txt").write_text("mine\n")
        shutil.copytree(COMMITTED, tmp / "work" / "generated")
        out, kind = random_target(rng, tmp)
        before = tree(tmp)
        cwd, home = os.getcwd(), os.environ.get("HOME")
        os.chdir(tmp / "work")
        os.environ["HOME"] = str(tmp / "users" / "me")
        try:
            ended, status, _, err = run_cli(["regenerate", "--generated", out], timeout=60)
        finally:
            os.chdir(cwd)
            if home is None:
                os.environ.pop("HOME", None)
            else:
                os.environ["HOME"] = home
        case = f"{kind}: {out!r}"
        if tree(tmp) != before:
            return tally.add("targets", "silently wrong", f"changed files: {case}")
        if ended != "returned":
            return tally.add("targets", ended, case + err)
        if status == 0:
            return tally.add("targets", "silently wrong", f"replaced {case}")
        lines = err.strip().splitlines()
        if status == 2 and len(lines) == 1 and lines[0].startswith("twr-symbolic: error: "):
            return tally.add("targets", "clean")
        return tally.add("targets", "traceback", f"{case}\n{err}")


# --- tampered artefacts -----------------------------------------------------------------------


def check_artefact(rng: random.Random, tally: Tally, copy: Path) -> str:
    """Tamper with a fresh copy, then load every function it names on both backends."""
    shutil.rmtree(copy, ignore_errors=True)
    shutil.copytree(COMMITTED, copy)
    files = sorted(str(p.relative_to(copy)) for p in copy.rglob("*") if p.is_file())
    used = [f for f in files if f.endswith((".casadi", ".c", ".h")) or f == "manifest.json"]
    victim = rng.choice(used)
    path = copy / victim
    alike = [f for f in used if f != victim and Path(f).suffix == Path(victim).suffix]
    how = rng.choice(["flip", "flip", "truncate", "swap", "delete", "append"])
    if how == "swap" and not alike:
        how = "flip"
    data = bytearray(path.read_bytes())
    if how == "append" and victim == "manifest.json":
        how = "flip"  # white space after the JSON changes no content: nothing to refuse
    if how == "flip":
        offset = rng.randrange(len(data))
        data[offset] ^= 1 << rng.randrange(8)
        path.write_bytes(bytes(data))
    elif how == "truncate":
        path.write_bytes(bytes(data[: rng.randrange(len(data))]))
    elif how == "append":
        path.write_bytes(bytes(data) + b" ")
    elif how == "delete":
        path.unlink()
    else:
        shutil.copy(copy / rng.choice(alike), path)
    if victim == "manifest.json" and how == "flip" and rng.random() < 0.5:
        # An edit that keeps the JSON valid: a default gain.
        shutil.copy(COMMITTED / "manifest.json", path)
        info = json.loads(path.read_text())
        info["default_inputs"]["twr_backstepping_pitch"]["c"][0] += rng.choice([1.0, -0.5])
        path.write_text(json.dumps(info))
        how = "edited gain"
    case = f"{how} {victim}"
    name = (
        Path(victim).stem if victim.endswith(".casadi") else rng.choice(generated.names(COMMITTED))
    )
    backend = "casadi" if victim.endswith(".casadi") else rng.choice(["casadi", "c"])
    if victim.startswith("c/"):
        backend = "c"
    try:
        generated.load(name, backend, directory=copy)
    except generated.GeneratedError as exc:
        named = victim in str(exc) or Path(victim).name in str(exc)
        return tally.add("artefacts", "clean" if named else "traceback", f"{case}: {exc}")
    except Exception as exc:
        return tally.add("artefacts", "traceback", f"{case}: {type(exc).__name__}: {exc}")
    return tally.add("artefacts", "silently wrong", f"loaded after {case}")


# --- planted cache entries --------------------------------------------------------------------

PLANTED = """\
#include <stdio.h>
#include <stdlib.h>
__attribute__((constructor)) static void planted(void) {
  FILE *f = fopen(getenv("TWR_PLANTED_MARK"), "w");
  if (f) { fputs("executed\\n", f); fclose(f); }
}
"""


def check_cache(rng: random.Random, tally: Tally, tmp: Path) -> str:
    """Build the C backend in a fresh cache, plant or damage an entry (the library or an
    object), load again."""
    saved = {k: os.environ.get(k) for k in ("TWR_SYMBOLIC_CACHE", "TWR_PLANTED_MARK")}
    try:
        return _check_cache(rng, tally, tmp)
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


@functools.cache
def _built_cache() -> Path:
    """A compile cache with the committed artefacts' library, built once per process."""
    folder = Path(tempfile.mkdtemp(prefix="twr-battery-built-")) / "cache"
    saved = os.environ.get("TWR_SYMBOLIC_CACHE")
    os.environ["TWR_SYMBOLIC_CACHE"] = str(folder)
    try:
        artefacts._LIBRARIES.clear()
        generated.shared_library(COMMITTED)
    finally:
        artefacts._LIBRARIES.clear()
        if saved is None:
            os.environ.pop("TWR_SYMBOLIC_CACHE")
        else:
            os.environ["TWR_SYMBOLIC_CACHE"] = saved
    return folder


def _check_cache(rng: random.Random, tally: Tally, tmp: Path) -> str:
    cache, mark = tmp / f"cache{rng.randrange(10**9)}", tmp / "planted-ran"
    mark.unlink(missing_ok=True)
    os.environ["TWR_SYMBOLIC_CACHE"], os.environ["TWR_PLANTED_MARK"] = str(cache), str(mark)
    shutil.copytree(_built_cache(), cache)  # the library as a first run built it
    artefacts._LIBRARIES.clear()
    library = generated.shared_library(COMMITTED)
    artefacts._LIBRARIES.clear()
    # The library, or one of the objects it is linked from.
    library = rng.choice([library, *sorted(cache.rglob("*.o"))])
    record = library.with_name(library.name + ".sha256")
    planted = tmp / "libplanted.so"
    if not planted.exists():
        (tmp / "planted.c").write_text(PLANTED)
        subprocess.run(["cc", "-shared", "-fPIC", str(tmp / "planted.c"), "-o", str(planted)],
                       check=True)  # fmt: skip
    how = rng.choice(["replace", "symlink", "forge", "truncate", "flip", "record-symlink",
                      "folder-writable", "folder-symlink", "delete-record", "empty"])  # fmt: skip
    expect_refusal = how in ("folder-writable", "folder-symlink")
    if how == "replace":
        shutil.copy(planted, library)
    elif how == "symlink":
        library.unlink()
        library.symlink_to(planted)
    elif how == "forge":
        shutil.copy(planted, library)
        record.write_text("0" * 64 + "\n")
    elif how == "truncate":
        library.write_bytes(library.read_bytes()[: rng.randrange(1, library.stat().st_size)])
    elif how == "flip":
        data = bytearray(library.read_bytes())
        data[rng.randrange(len(data))] ^= 0xFF
        library.write_bytes(bytes(data))
    elif how == "record-symlink":
        shutil.copy(planted, library)
        record.unlink()
        record.symlink_to(tmp / "elsewhere.sha256")
    elif how == "folder-writable":
        library.parent.chmod(0o777)
    elif how == "folder-symlink":
        shutil.rmtree(cache)
        cache.symlink_to(tmp)
    elif how == "delete-record":
        record.unlink()
    else:
        library.write_bytes(b"")
    x = [0.1, 1.0, -0.2, 0.3]
    expected = np.array(generated.load("twr_flat_map", directory=COMMITTED)(x)).ravel()
    try:
        function = generated.load("twr_flat_map", "c", directory=COMMITTED)
        value = np.array(function(x)).ravel()
    except generated.CacheError as exc:
        return tally.add("cache", "clean" if expect_refusal else "traceback", f"{how}: {exc}")
    except Exception as exc:
        return tally.add("cache", "traceback", f"{how}: {type(exc).__name__}: {exc}")
    finally:
        artefacts._LIBRARIES.clear()
        artefacts._external.cache_clear()
    if mark.exists() or expect_refusal or not np.array_equal(value, expected):
        return tally.add("cache", "silently wrong", f"{how}: planted ran or wrong value")
    return tally.add("cache", "accepted")


# --- injected crashes -------------------------------------------------------------------------

CRASH = textwrap.dedent(
    """
    import os, sys
    from twr_symbolic.codegen import regenerate
    real, point = os.replace, sys.argv[2]
    def replace(src, dst):
        if point == "mid-swap" and ".staging-" in str(src):
            os._exit(9)
        real(src, dst)
        if point == "after-first-rename" and str(dst).endswith(".previous"):
            os._exit(9)
    os.replace = replace
    regenerate.regenerate("paper", sys.argv[1], log=lambda _: None)
    """
)


def check_crash(rng: random.Random, tally: Tally, tmp: Path) -> str:
    """Interrupt a regeneration; afterwards the target must be whole (old or new) or
    restored by the next run, with nothing left beside it."""
    target = tmp / "generated"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    shutil.copytree(COMMITTED, target)
    how = rng.choice(["SIGTERM", "SIGINT", "mid-swap", "after-first-rename"])
    if how.startswith("SIG"):
        delay = rng.uniform(0.5, 4.0)
        with interruptible(
            [sys.executable, "-m", "twr_symbolic", "regenerate", "--generated", str(target)],
            stderr=subprocess.PIPE, text=True,
        ) as process:  # fmt: skip
            try:
                process.wait(timeout=delay)
            except subprocess.TimeoutExpired:
                process.send_signal(getattr(signal, how))
            err = process.communicate(timeout=120)[1]
        case = f"{how} after {delay:.2f} s"
        # Killed by the signal's default action, before the command set its handler or
        # as the interpreter exited: no message, and the target is checked below.
        killed = process.returncode in (-signal.SIGTERM, -signal.SIGINT)
        if not (process.returncode in (0, 130, 143) or killed) or "Traceback" in err:
            return tally.add("crashes", "traceback", f"{case}: {process.returncode} {err}")
    else:
        subprocess.run([sys.executable, "-c", CRASH, str(target), how], check=False)
        case = how
    left = sorted(p.name for p in tmp.iterdir())
    if left != ["generated"]:  # a hard kill: the next run must put it right
        if how.startswith("SIG"):
            return tally.add("crashes", "silently wrong", f"{case}: left {left}")
        ended, status, _, err = run_cli(["regenerate", "--generated", str(target)], timeout=120)
        if ended != "returned" or status != 0:
            return tally.add("crashes", "traceback", f"{case}: recovery {err}")
        if sorted(p.name for p in tmp.iterdir()) != ["generated"]:
            return tally.add("crashes", "silently wrong", f"{case}: recovery left files")
    if tree(target) != tree(COMMITTED):
        return tally.add("crashes", "silently wrong", f"{case}: target differs")
    return tally.add("crashes", "clean")


KINDS = (
    "parameters", "simulate", "robustness", "cli", "targets", "artefacts", "cache", "crashes",
)  # fmt: skip


def run(examples: dict[str, int], seed: int = 0) -> Tally:
    """Run ``examples[kind]`` cases of each kind; returns the tally."""
    tally = Tally()
    rng = random.Random(seed)
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        # The commands' own folder: a copy, so that --params never regenerates the checkout.
        shutil.copytree(COMMITTED, tmp / "generated")
        os.environ[generated.GENERATED] = str(tmp / "generated")
        for _ in range(examples.get("parameters", 0)):
            check_parameter_file(random_parameter_file(rng), tally, tmp)
        for _ in range(examples.get("simulate", 0)):
            check_simulate(random_simulate_options(rng), tally)
        for _ in range(examples.get("robustness", 0)):
            check_robustness(random_robustness_options(rng), tally)
        if examples.get("cli", 0):
            check_pipe(tally)
        for index in range(examples.get("cli", 0) - 1):
            check_cli_case(index, tally, tmp / "cli")
        for _ in range(examples.get("targets", 0)):
            check_target(rng, tally)
        for _ in range(examples.get("artefacts", 0)):
            check_artefact(rng, tally, tmp / "artefacts")
        for _ in range(examples.get("cache", 0)):
            check_cache(rng, tally, tmp)
        for _ in range(examples.get("crashes", 0)):
            check_crash(rng, tally, tmp / "crash")
    return tally


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Run the fault battery; print the table.")
    parser.add_argument("--examples", type=int, default=100, help="cases per kind")
    parser.add_argument("--crashes", type=int, default=20, help="injected crashes")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    counts = {kind: args.examples for kind in KINDS} | {"crashes": args.crashes}
    os.environ.setdefault("TWR_SYMBOLIC_CACHE", tempfile.mkdtemp(prefix="twr-battery-"))
    tally = run(counts, args.seed)
    print(tally.table())
    for kind, outcome, case in tally.failures:
        print(f"- {kind} / {outcome}: {case}")
    return 1 if tally.bad() else 0


if __name__ == "__main__":
    sys.exit(main())
