"""``make regenerate-model``: every artefact under ``generated/``, atomically.

Stages, each logged with its wall time: parameters → equations of motion →
design → CasADi export → C → compile check → manifest. Everything is written to a
temporary directory beside the target and swapped in only when every stage
succeeded, so a failure leaves the target exactly as it was. The output depends on
nothing but the inputs (parameters, design options) and the pinned tool versions:
a second run changes no byte.

Only a folder that regeneration wrote itself is ever replaced: it carries the
marker file ``.twr-symbolic-generated`` and holds nothing its manifest does not
list. A new or empty folder is fine; every other target (a file, a checkout, the
current or the home folder, a folder with other files) is refused before anything
runs. SIGINT and SIGTERM remove the staging folder; they are held back during the
swap itself, and whatever a hard kill leaves half-done is finished by the next run.

Layout of the output directory::

    manifest.json          parameters, default gains, tool versions, input hash, files,
                           and the hash of its own content
    .twr-symbolic-generated  the marker: this folder is regeneration's to replace
    casadi/<name>.casadi   each function, serialized (``casadi.Function.load``)
    c/twr_generated.c      all functions, CasADi's code generator
    c/twr_generated.h      their declarations, each with its documentation
    c/twr_defaults.h       parameter vector and default gains as C initializers
    README.md              what is here and how to use it
    __init__.py            lets the wheel ship these files as ``twr_symbolic._generated``
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import shutil
import signal
import sys
import tempfile
import time
from collections.abc import Callable, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from .. import cache, compiler, layout, log_format, parameters
from ..design import estimators
from ..errors import InputError, terminate_raises
from ..hardware import Hardware
from ..model.mechanics import FORMS, derive
from . import c, drive, export, single_precision
from .request import DesignOptions, Request, request, stale_because

__all__ = ["RegenerationError", "RegenerationResult", "regenerate"]

_DO_NOT_EDIT = layout.DO_NOT_EDIT


@dataclass
class RegenerationResult:
    """Where the artefacts went and how long each stage took [s]."""

    directory: Path
    files: list[str]
    stage_seconds: dict[str, float] = field(default_factory=dict)
    regenerated: bool = True


def regenerate(
    params_source: str | os.PathLike | parameters.Parameters | None = None,
    out: str | os.PathLike | None = None,
    options: DesignOptions | Mapping | None = None,
    *,
    if_stale: bool = False,
    compile_check: bool = True,
    log: Callable[[str], None] | None = None,
    hardware: Hardware | None = None,
) -> RegenerationResult:
    """Derive, design, export and write every artefact into ``out``, atomically.

    Parameters
    ----------
    params_source
        Preset name or TOML file (as :func:`twr_symbolic.parameters.load`), or
        ``None``: the robot ``out`` holds (else the default preset), see :func:`request`.
    out
        Target directory (default: ``$TWR_SYMBOLIC_GENERATED``, else ./generated): new,
        empty, or one that regeneration wrote (it carries the marker file and lists
        every file in its manifest). It is replaced only when every stage succeeded;
        any other existing target is refused.
    options
        Design options (default gains, LQR weights, flat-output normalization), or a
        mapping of those to change over the ones ``out`` records.
    if_stale
        Do nothing when ``out`` already holds these artefacts (same robot, options,
        tools and toolkit: the manifest's ``input_hash``).
    compile_check
        Compile the C with the strict flags before accepting it.
    log
        Receives one line per stage (default: standard error).
    hardware
        The robot's sample period, supply and sensors (default: a robot file's tables,
        else those ``out`` records for its robot, else the defaults).

    Raises
    ------
    RegenerationError
        ``out`` is not a folder regeneration may replace (the message says why).
    twr_symbolic.parameters.ParameterError, twr_symbolic.errors.DesignError
        Bad parameters or design options.
    twr_symbolic.compiler.CompileError
        The generated C does not compile cleanly.
    """
    log = log or (lambda line: print(line, file=sys.stderr))
    out = _target(layout.default_folder() if out is None else out)
    wanted = request(params_source, options, out, hardware)
    result = RegenerationResult(directory=out, files=[])
    if if_stale:
        reason = stale_because(wanted, out)
        if reason is None:
            result.files = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
            result.regenerated = False
            log(f"regenerate: {out} is current for {wanted.describe()}; nothing to do")
            return result
        log(f"regenerate: {reason}: regenerating")

    @contextmanager
    def stage(name: str):
        start = time.perf_counter()
        yield
        result.stage_seconds[name] = elapsed = time.perf_counter() - start
        log(f"regenerate: {name:<22} {elapsed:7.2f} s")

    with terminate_raises():
        _recover(out, log)
        _check_replaceable(out)
        staging = _staging(out)
        try:
            with stage("parameters"):
                params = wanted.params
                robot = wanted.hardware.mounted(params)  # the IMU checked to lie in the body
            with stage("equations of motion"):
                for form in FORMS:
                    derive(form)
            with stage("design"):
                design = wanted.design()
                estimator_constants = _estimator_constants(params, robot)
            with stage("export (CasADi)"):
                functions = export.all_functions(design)
                (staging / "casadi").mkdir()
                for name, (function, _) in functions.items():
                    function.save(str(staging / "casadi" / f"{name}.casadi"))
            with stage("C code"):
                sources = c.c_sources(functions)
                c.check_calls(
                    {name: f for name, (f, _) in functions.items()}, sources[f"{c.C_NAME}.h"]
                )
                for filename, text in sources.items():
                    _write_text(staging / "c" / filename, text)
                _write_text(staging / "c" / c.LAYOUT_HEADER, _layout_header(functions))
                _write_text(
                    staging / "c" / "twr_defaults.h",
                    _defaults_header(wanted, robot, design, estimator_constants),
                )
            if compile_check:
                with stage("C compile check"):
                    _compile_check(staging / "c")
            with stage("manifest"):
                _write_text(staging / "README.md", _readme(functions))
                _write_text(staging / "__init__.py", f'"""{_DO_NOT_EDIT}"""\n')
                _write_text(staging / layout.MARKER, layout.MARKER_TEXT)
                manifest = _manifest(wanted, robot, design, estimator_constants, functions, staging)
                _write_text(staging / "manifest.json", _json(manifest))
            _check_replaceable(out)  # again: the target may have changed meanwhile
            _swap(staging, out)
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            raise
    result.files = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    log(f"regenerate: wrote {len(result.files)} files to {out} for {wanted.describe()}")
    return result


def _compile_check(c_dir: Path) -> None:
    """Compile the generated C with the strict flags: into the compile cache, where the
    runtime's first build of the library finds the object, or, if that cache cannot be
    used, into a temporary folder (the runtime reports the cache when it needs it)."""
    source = c_dir / f"{compiler.C_NAME}.c"
    try:
        cache.compiled_object(source, [c_dir])
    except cache.CacheError:
        with tempfile.TemporaryDirectory() as build:
            compiler.compile_c([source], Path(build) / "check.o", object_only=True,
                               extra_flags=[f"-I{c_dir}"])  # fmt: skip


class RegenerationError(InputError):
    """A target folder that regeneration must not (or cannot) replace."""


def _target(out: str | os.PathLike) -> Path:
    """``out`` resolved, or a :class:`RegenerationError` for a place never to replace."""
    if not str(out).strip():
        raise RegenerationError("the output folder is empty ('--out \"\"'): name a folder")
    target = Path(out).resolve()
    cwd, home = Path.cwd().resolve(), Path.home().resolve()
    if target == cwd or target in cwd.parents:
        raise RegenerationError(
            f"refusing to replace {target}: it is the current folder or one of its parents"
        )
    if target == home or target in home.parents:
        raise RegenerationError(
            f"refusing to replace {target}: it is your home folder or one of its parents"
        )
    for parent in target.parents:
        if parent.exists() and not parent.is_dir():
            raise RegenerationError(f"cannot write {target}: {parent} is a file, not a folder")
    return target


def _check_replaceable(out: Path) -> None:
    """Raise unless ``out`` is absent, an empty folder, or regeneration's own output."""
    if not out.exists() and not out.is_symlink():
        return
    if not out.is_dir():
        raise RegenerationError(f"refusing to replace {out}: it is a file, not a folder")
    if (out / ".git").exists():
        raise RegenerationError(f"refusing to replace {out}: it is a version-control checkout")
    if not any(out.iterdir()):
        return
    if not layout.is_generated(out):
        raise RegenerationError(
            f"refusing to replace {out}: it was not written by twr-symbolic regenerate "
            f"(no {layout.MARKER} marker); choose a new or empty folder"
        )
    foreign = layout.foreign_files(out)
    if foreign:
        raise RegenerationError(
            f"refusing to replace {out}: it holds {len(foreign)} file(s) regeneration did not "
            f"write (e.g. {foreign[0]}); move them away first"
        )


def _sibling(out: Path, what: str) -> Path:
    return out.with_name(f".{out.name}.{what}")


def _staging(out: Path) -> Path:
    """A fresh staging folder beside ``out``, named after this process."""
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(
            tempfile.mkdtemp(prefix=f".{out.name}.staging-{os.getpid()}-", dir=out.parent)
        )
    except OSError as exc:
        raise RegenerationError(f"cannot write into {out.parent}: {exc.strerror}") from None
    staging.chmod(0o755)  # mkdtemp's 0700 would end up on the swapped-in folder
    return staging


def _recover(out: Path, log: Callable[[str], None]) -> None:
    """Finish what an interrupted regeneration left beside ``out``.

    A crash between the two renames of :func:`_swap` leaves ``out`` missing and the
    previous tree under ``.<name>.previous``: it is put back. A previous tree left
    after a completed swap is removed, and so are the staging folders of processes
    that no longer run.
    """
    previous = _sibling(out, "previous")
    if previous.is_dir() and not previous.is_symlink():
        if not layout.is_generated(previous):
            raise RegenerationError(
                f"{previous} is in the way and was not written by twr-symbolic; move it away"
            )
        if out.exists():
            shutil.rmtree(previous)
            log(f"regenerate: removed {previous.name}, left by an interrupted regeneration")
        else:
            os.replace(previous, out)
            log(f"regenerate: restored {out} from {previous.name} (an interrupted regeneration)")
    for staging in out.parent.glob(f".{out.name}.staging-*"):
        pid = staging.name.removeprefix(f".{out.name}.staging-").split("-")[0]
        if pid.isdigit() and not _running(int(pid)) and staging.is_dir():
            shutil.rmtree(staging, ignore_errors=True)
            log(f"regenerate: removed {staging.name}, left by an interrupted regeneration")


def _running(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's process
    return True


def _write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(text.encode())  # bytes: no platform newline translation


_DEFERRED = {signal.SIGINT, signal.SIGTERM}


def _swap(staging: Path, out: Path) -> None:
    """Replace ``out`` by ``staging``: two renames, with SIGINT and SIGTERM held meanwhile.

    Only a hard kill between the renames can leave ``out`` missing; the next
    regeneration then restores the previous tree (:func:`_recover`).
    """
    previous = _sibling(out, "previous")
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, _DEFERRED)
    try:
        had_old = out.exists()
        if had_old:
            os.replace(out, previous)
        try:
            os.replace(staging, out)
        except BaseException:
            if had_old:
                os.replace(previous, out)
            raise
        if had_old:
            shutil.rmtree(previous)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)


def _layout_header(functions) -> str:
    """twr_layout.h, with the largest k of the generated lumped pairs and each
    estimator's state and constants."""
    sources = {layout.lumped_source(name) for name in functions} - {None}
    max_lumped = max(functions[name].function.nnz_out(0) for name in sources)
    steps = {e: functions[layout.estimator_functions(e)[1]].function for e in layout.ESTIMATORS[1:]}
    sizes = {e: (f.nnz_in(0), f.nnz_in(4)) for e, f in steps.items()}
    return c.layout_header(layout.PARAMETERS, max_lumped, sizes)


def _defaults_header(wanted: Request, hardware: Hardware, design, estimator_constants) -> str:
    mounted = hardware.sensors
    height, forward = mounted.imu_height, mounted.imu_forward
    robot = f"{wanted.label} ({wanted.params.digest()})"
    return c.defaults_header(
        wanted.params.as_dict(),
        {
            "LQR_PITCH_K": _floats(design.lqr_pitch.K.ravel()),
            "LQR_YAW_K": _floats(design.lqr_yaw.K.ravel()),
            "BACKSTEPPING_PITCH_C": _floats(design.pitch_gains),
            "BACKSTEPPING_YAW_C": _floats(design.yaw_gains),
            **{f"{name.upper()}_E": _floats(e) for name, e in estimator_constants.items()},
            "SENSOR_MOUNT": [height, forward],
            "DRIVE_SETTINGS": drive.drive_settings(design, hardware.sample_period),
        },
        (wanted.label, wanted.params.digest()),
        {
            "LOG_FORMAT": f"# {log_format.FORMAT}",
            "LOG_PARAMETERS": log_format.metadata_line("parameters", robot),
            "LOG_SENSORS": json.dumps(log_format.sensors_metadata(mounted)),
            "LOG_COLUMNS": log_format.COLUMN_LINE,
        },
        {
            "SAMPLE_PERIOD": (
                "The robot's control loop period [s]: what the sampled designs and the "
                "estimators' constants are for.",
                single_precision.constant(hardware.sample_period),
            ),
            "V_MAX": (
                "The robot's supply: the largest voltage a motor is driven with [V].",
                single_precision.constant(hardware.v_max),
            ),
            "ENCODER_COUNTS": (
                "The robot's encoders: counts per wheel revolution.",
                f"{mounted.encoder_counts}L",
            ),
            "PWM_STEPS": (
                "The robot's motor driver: its duty steps from 0 to full (0: continuous) ...",
                f"{hardware.driver.pwm_steps}L",
            ),
            "DEADBAND": (
                "... and its deadband, the smallest duty that turns a wheel (the controller "
                "library's deadband to make up for).",
                single_precision.constant(hardware.driver.deadband),
            ),
            "INTERNAL_RESISTANCE": (
                "... and the supply's series resistance [ohm], through which it sags under "
                "the motors' current (0: none; the simulated robot's).",
                single_precision.constant(hardware.driver.internal_resistance),
            ),
            "ESTIMATOR_DEFAULTS(X)": (
                "The estimators after NONE, in enumeration order: X(NAME, their constants e "
                "as an initializer).",
                " ".join(
                    f"X({name.upper()}, TWR_{name.upper()}_E)" for name in estimator_constants
                ),
            ),
            "LOG_ROW(TIME, INPUT, COUNT, IMU)": (
                "A log row's columns in order: TIME(), INPUT(TWR_INPUT_*), COUNT(field) and "
                "IMU(field) of twr_log_record's readings.",
                log_format.c_row_macro(),
            ),
        },
    )


def _json(data: dict) -> str:
    """Indented JSON with each list of numbers or names on one line (readable diffs)."""
    text = json.dumps(data, indent=2)

    def one_line(match: re.Match) -> str:
        return "[" + ", ".join(item.strip() for item in match.group(1).split(",")) + "]"

    return re.sub(r"\[\s+([^\[\]{}]*?)\s+\]", one_line, text) + "\n"


def _floats(values) -> list:
    return np.asarray(values, dtype=float).tolist()


def _signature(function: ca.Function) -> dict:
    def slots(n, name, size):
        return [{"name": name(i), "size": int(size(i))} for i in range(n)]

    return {
        "inputs": slots(function.n_in(), function.name_in, function.nnz_in),
        "outputs": slots(function.n_out(), function.name_out, function.nnz_out),
        "instructions": int(function.n_instructions()),
    }


def _estimator_constants(params, hardware: Hardware) -> dict[str, np.ndarray]:
    """e of each generated estimator for the design robot, its sensors and sample period."""
    return {
        name: estimators.design_constants(
            name, params, hardware.sensors, sample_period=hardware.sample_period
        )
        for name in layout.ESTIMATORS
        if name != "none"
    }


def _manifest(
    wanted: Request, hardware: Hardware, design, estimator_constants, functions, staging: Path
) -> dict:
    inputs = wanted.inputs()
    gains = {
        "lqr": (design.lqr_pitch.K.ravel(), design.lqr_yaw.K.ravel()),
        "backstepping": (design.pitch_gains, design.yaw_gains),
    }
    defaults = {
        law: {layout.GAIN_SLOT[controller]: _floats(values)}
        for controller in layout.CONTROLLERS
        for law, values in zip(layout.LAWS[controller], gains[controller])
    }
    for estimator, e in estimator_constants.items():
        for name in layout.estimator_functions(estimator):
            defaults[name] = {"e": _floats(e)}
    defaults[layout.DRIVE_FUNCTION] = {
        "settings": drive.drive_settings(design, hardware.sample_period)
    }
    linear = design.linear
    files = {
        str(p.relative_to(staging)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(staging.rglob("*"))
        if p.is_file()
    }
    manifest = {
        "note": _DO_NOT_EDIT,
        "parameter_source": wanted.label,
        "parameter_hash": wanted.params.digest(),
        "parameter_order": list(layout.PARAMETERS),
        **inputs,
        "input_hash": wanted.input_hash(),
        "default_inputs": defaults,
        "sensors": {
            **dataclasses.asdict(wanted.hardware.sensors),
            "mount": [hardware.sensors.imu_height, hardware.sensors.imu_forward],
            "sample_period": hardware.sample_period,
        },
        "linear_model": {
            key: _floats(getattr(linear, key)) for key in ("pitch_A", "pitch_B", "yaw_A", "yaw_B")
        },
        "layout": layout.manifest_section(layout.PARAMETERS),
        "functions": {
            name: {"doc": doc, **_signature(function)}
            for name, (function, doc) in functions.items()
        },
        "files": files,
    }
    return {**manifest, "manifest_hash": layout.manifest_digest(manifest)}


def _readme(functions) -> str:
    rows = "\n".join(
        f"| `{str(function).removesuffix(' SXFunction')}` | {doc} |"
        for function, doc in functions.values()
    )
    return f"""# generated/

{_DO_NOT_EDIT}

The CasADi functions and C code of twr-symbolic for the parameters and design
options recorded in `manifest.json`.

- `casadi/<name>.casadi`: `casadi.Function.load(path)`, or
  `twr_symbolic.generated.load(name)`.
- `c/twr_generated.c`, `c/twr_generated.h`: plain C99 from CasADi's code generator,
  no allocation; `twr_symbolic.generated.load(name, backend="c")` compiles it once
  and loads it with `casadi.external`. Build it into firmware with
  `cc -std=c99 -pedantic -Wall -Wextra -Werror -c twr_generated.c`
  (add `-Dcasadi_real=float` for single precision).

| function | documentation |
|---|---|
{rows}
"""
