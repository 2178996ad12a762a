"""``make firmware``: static libraries and headers a firmware project takes as they are."""

from __future__ import annotations

import functools
import hashlib
import json
import re
import struct
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest
from helpers import ARM_INSTALL, loop_readings, require_program, shared_folder

from twr_symbolic import firmware, generated, layout, log_format
from twr_symbolic.identification import identify
from twr_symbolic.runtime import log as logs
from twr_symbolic.runtime.cloop import library_sources, runtime_sources
from twr_symbolic.sensor_settings import SensorSettings

PROGRAM = r"""
#include <stdio.h>
#include "twr_controller.h"
#include "twr_defaults.h"

int main(void) {
  static const casadi_real p[TWR_N_PARAMETERS] = TWR_PARAMETERS;
  static const casadi_real pitch[TWR_N_PITCH_GAINS] = TWR_LQR_PITCH_K;
  static const casadi_real yaw[TWR_N_YAW_GAINS] = TWR_LQR_YAW_K;
  static const casadi_real e[] = KALMAN_E;
  const casadi_real at_rest[3] = {0, (casadi_real)-0.98, (casadi_real)9.76};
  const casadi_real yd[TWR_N_PITCH_REFERENCE] = {0}, phid[TWR_N_YAW_REFERENCE] = {0};
  twr_controller c;
  twr_controller_config config;
  twr_measurement m;
  casadi_real v[TWR_N_INPUTS];
  int status;
  config.controller = TWR_LQR;
  config.estimator = TWR_ESTIMATOR_KALMAN;
  config.p = p;
  config.pitch_gains = pitch;
  config.yaw_gains = yaw;
  config.estimator_constants = e;
  config.sample_period = TWR_SAMPLE_PERIOD;
  config.encoder_counts = TWR_ENCODER_COUNTS;
  config.v_max = TWR_V_MAX;
  config.deadband = 0;
  config.estimator = TWR_ESTIMATOR_EKF; /* not linked: refused */
  if (twr_controller_init(&c, &config) != TWR_BAD_CONFIG) return 5;
  config.estimator = TWR_ESTIMATOR_KALMAN;
  if (twr_controller_init(&c, &config) != TWR_OK) return 3;
  if (twr_controller_start(&c, at_rest, 0, 0) != TWR_OK) return 4;
  m.enc_l = m.enc_r = 0;
  m.gyro_y = 0;
  m.acc_x = at_rest[1];
  m.acc_z = at_rest[2];
  status = twr_controller_step(&c, &m, yd, phid, v);
  printf("%d %.9g %.9g %.9g\n", status, (double)v[0], (double)v[1],
         (double)twr_controller_estimate(&c)[TWR_X_PSI]);
  return 0;
}
"""


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    require_program("arm-none-eabi-gcc", ARM_INSTALL)
    out = tmp_path_factory.mktemp("firmware")
    report = firmware.build(out, generated.artefacts() / "c", runtime_sources())
    return out, report


@pytest.mark.slow
def test_make_firmware_builds_both_targets_and_reports_sizes(built):
    """Both libraries and the headers; on the Cortex-M4F the controller with its Kalman
    filter fits the goals: a product image in 8 KB of flash, a step in 512 B of stack;
    and the worst-case stack holds at least the step's own frame and its deepest callee's."""
    out, report = built
    for target in ("cortex-m4f", "host"):
        assert (out / target / "libtwr_controller.a").stat().st_size > 0
        assert f"{target}: {out / target / 'libtwr_controller.a'}" in report
    for header in ("twr_controller.h", "twr_generated.h", "twr_layout.h", "twr_defaults.h"):
        assert (out / "include" / header).is_file()
    arm = report.split("host:")[0]
    rows = {
        line.split("|")[1].strip(" `"): [int(cell) for cell in line.split("|")[2:5]]
        for line in arm.splitlines()
        if line.startswith("| `")
    }
    code, frame, worst = rows["twr_controller_step"]
    assert code > 0 and frame > 0 and worst <= 512
    # Its deepest chain holds its own frame and the deeper of the laws' and the filter's
    # (through the library's calls, whose own frames the table does not list).
    assert frame + max(rows["twr_controller_act"][2], rows["twr_kalman_step"][2]) <= worst
    assert "twr_ekf_step" not in rows and "twr_complementary_step" not in rows
    flash = int(re.search(r"C library: (\d+) B of flash", arm).group(1))
    assert 2000 < flash <= 8192
    # The record holds the Kalman filter's state, not the EKF's; the constants stay in flash.
    ram = int(
        re.search(r"B of flash \(code, constants, initial data\), (\d+) B of RAM", arm).group(1)
    )
    assert ram <= 512
    nm = subprocess.run(["arm-none-eabi-nm", str(out / "cortex-m4f" / "twr_firmware_example.elf")],
                        capture_output=True, text=True, check=True).stdout  # fmt: skip
    assert "twr_kalman_step" in nm and "twr_ekf" not in nm and "twr_plant" not in nm


def test_the_firmware_names_the_estimators_it_can_link(tmp_path, capsys):
    assert firmware.link_flags(["kalman"]) == ["-DTWR_LINK_COMPLEMENTARY=0", "-DTWR_LINK_EKF=0"]
    with pytest.raises(firmware.InputError, match="got pid"):
        firmware.link_flags(["kalman", "pid"])
    assert firmware.main(["--out", str(tmp_path / "out"), "--estimators", "kalman,pid"]) == 2
    err = capsys.readouterr().err
    assert err == (
        "twr-symbolic firmware: error: the firmware links one or more of complementary, "
        "kalman, ekf; got pid\n"
    )
    assert not (tmp_path / "out").exists()  # nothing half-written


@pytest.mark.slow
def test_a_program_links_the_host_library_as_it_is(built, tmp_path):
    """A firmware-like main in single precision against the library and its headers: an
    upright robot at rest, tilted 0.1 rad by its accelerometer, gets the estimate 0.1;
    the EKF, which the library does not link, is refused."""
    out, _ = built
    e = generated.manifest()["default_inputs"]["twr_kalman_step"]["e"]
    main = tmp_path / "main.c"
    constants = ", ".join(f"(casadi_real){v!r}" for v in e)
    main.write_text(f"#define KALMAN_E {{{constants}}}\n" + PROGRAM)
    exe = tmp_path / "main"
    subprocess.run(
        ["gcc", "-std=c99", "-O2", "-Dcasadi_real=float", f"-I{out / 'include'}", str(main),
         str(out / "host" / "libtwr_controller.a"), "-lm", "-o", str(exe)],
        check=True,
    )  # fmt: skip
    status, v_l, v_r, psi = subprocess.run([str(exe)], capture_output=True, text=True,
                                           check=True).stdout.split()  # fmt: skip
    assert int(status) in (0, 1)
    assert float(psi) == pytest.approx(np.arctan2(0.98, 9.76), abs=2e-3)
    assert float(v_l) == pytest.approx(float(v_r)) and abs(float(v_l)) > 0.1  # it pushes


def test_a_missing_cross_compiler_is_named(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(firmware.InputError, match="arm-none-eabi-gcc is not installed: apt-get"):
        firmware.build(tmp_path / "out", generated.artefacts() / "c", runtime_sources())
    assert not (tmp_path / "out").exists()


# --- the emulated Cortex-M4F -------------------------------------------------------------

C_TESTS = Path(__file__).resolve().parent / "c"
QEMU = [
    "-machine", "mps2-an386", "-cpu", "cortex-m4", "-nographic", "-monitor", "none",
    "-serial", "none", "-chardev", "stdio,id=con,signal=off",
    "-semihosting-config", "enable=on,target=native,chardev=con",
]  # fmt: skip


def _array(values) -> str:
    return "{" + ", ".join(f"(casadi_real){float(v).hex()}" for v in values) + "}"


def _replay_data(n: int) -> str:
    """The design and n samples of a closed-loop run's readings (Kalman filter,
    backstepping, released upright but moving), as C initializers; exact (hexadecimal)
    literals. Upright at rest the initial tilt, atan2(−0, g) = 0, is exact in every C
    library (newlib's and glibc's atan2f may differ by an ulp elsewhere)."""
    from twr_symbolic import runtime
    from twr_symbolic.runtime import cloop

    settings = runtime.LoopSettings(
        controller="backstepping", estimator="kalman", sensors=runtime.Sensors(seed=9)
    )
    x0 = [0.0, 0.0, 2.0, 0.5, 0.0, 1.0]  # rolling, pitching and turning
    run = cloop.run(x0, np.zeros((n, 5)), np.zeros((n, 3)), settings,
                    generated.robot(), runtime.controller_gains("backstepping"))  # fmt: skip
    assert run.status == "ok"
    (imu0, enc_l, enc_r), rows = loop_readings(run, settings, n)
    pitch, yaw = runtime.controller_gains("backstepping")
    e = generated.manifest()["default_inputs"]["twr_kalman_step"]["e"]
    counts = ", ".join(f"{{{int(a)}, {int(b)}}}" for (a, b), _ in rows)
    imu = ", ".join(_array(reading) for _, reading in rows)
    return "\n".join([
        f"#define REPLAY_N {n}",
        f"#define REPLAY_CONTROLLER {layout.CONTROLLERS.index('backstepping')}",
        f"#define REPLAY_ESTIMATOR {layout.ESTIMATORS.index('kalman')}",
        "#define REPLAY_ENCODER_COUNTS TWR_ENCODER_COUNTS",
        f"#define REPLAY_P {_array(generated.parameter_vector(generated.robot()))}",
        f"#define REPLAY_PITCH_GAINS {_array(pitch)}",
        f"#define REPLAY_YAW_GAINS {_array(yaw)}",
        f"#define REPLAY_E {_array(e)}",
        f"#define REPLAY_AT_REST {_array(imu0)}",
        f"#define REPLAY_AT_REST_ENC_L {int(enc_l)}L",
        f"#define REPLAY_AT_REST_ENC_R {int(enc_r)}L",
        f"#define REPLAY_COUNTS {{{counts}}}",
        f"#define REPLAY_IMU {{{imu}}}",
        "",
    ])  # fmt: skip


def _programs(
    tmp_path, program: str, extra_sources=(), real="float", flags=(), directory=None, image=True,
    program_flags=(),
):  # fmt: skip
    """``program`` (in tests/c, with ``<stem>_data.h`` in tmp_path) built for the host in
    ``real`` and, in float and with ``image``, as an image for the emulated target: (host,
    image or None); with the generated C of ``directory`` (default: the generated folder).
    ``program_flags`` apply to the program's own source only."""
    c_dir, runtime_c = generated.artefacts(directory) / "c", runtime_sources()
    include = [f"-I{tmp_path}", f"-I{c_dir}", f"-I{runtime_c}", f"-I{C_TESTS}",
               f"-I{C_TESTS / 'mps2'}"]  # fmt: skip
    sources = [str(runtime_c / "twr_controller.c"), *map(str, extra_sources)]
    common = ["-std=c99", "-O2", f"-Dcasadi_real={real}", "-ffp-contract=off", *flags, *include]
    variant = hashlib.sha256(" ".join([*flags, *program_flags]).encode()).hexdigest()[:8]
    host = tmp_path / f"{Path(program).stem}_{real}_{variant}"
    main = [*program_flags, str(C_TESTS / program)]
    generated_c = _generated_object("gcc", c_dir, tuple(common))
    subprocess.run(["gcc", *common, *main, *sources, generated_c, "-lm", "-o", str(host)],
                   check=True)  # fmt: skip
    if real != "float" or not image:
        return host, None
    cc = require_program("arm-none-eabi-gcc", ARM_INSTALL)
    image = tmp_path / f"{Path(program).stem}.elf"
    arm = [*firmware.TARGETS[0].flags, *common, "-ffunction-sections", "-fdata-sections"]
    subprocess.run(
        [cc, *arm, "-nostartfiles", "-T", str(C_TESTS / "mps2" / "mps2_an386.ld"),
         "-Wl,--gc-sections", str(C_TESTS / "mps2" / "startup.c"),
         str(C_TESTS / "mps2" / "semihost.c"), *main, *sources,
         _generated_object(cc, c_dir, tuple(arm)), "-lm", "-o", str(image)],
        check=True,
    )  # fmt: skip
    return host, image


_OBJECTS = tempfile.TemporaryDirectory(prefix="twr-test-objects-")  # removed at exit


@functools.cache
def _generated_object(cc: str, c_dir: Path, flags: tuple[str, ...]) -> str:
    """The generated C of ``c_dir`` compiled (``-c``) with ``flags``, once a process for
    each content of that folder (the slowest part of every build)."""
    digest = hashlib.sha256(" ".join([cc, *flags]).encode())
    for path in sorted(c_dir.iterdir()):
        digest.update(path.name.encode() + path.read_bytes())
    out = Path(_OBJECTS.name) / f"{digest.hexdigest()}.o"
    subprocess.run([cc, *flags, "-c", str(c_dir / "twr_generated.c"), "-o", str(out)],
                   check=True)  # fmt: skip
    return str(out)


def _output(program, emulated=False) -> str:
    if not emulated:
        return subprocess.run([str(program)], capture_output=True, text=True,
                              check=True).stdout  # fmt: skip
    qemu = require_program("qemu-system-arm", ARM_INSTALL)
    return subprocess.run([qemu, *QEMU, "-kernel", str(program)], capture_output=True,
                          text=True, timeout=300, check=True).stdout  # fmt: skip


@pytest.mark.slow
def test_the_controller_library_on_an_emulated_cortex_m4f_is_the_hosts_float_build(tmp_path):
    """1 000 samples of recorded readings through the library: the image for QEMU's
    mps2-an386 (Cortex-M4F, hard float) prints the host's float build's voltages bit
    for bit."""
    require_program("qemu-system-arm", ARM_INSTALL)
    (tmp_path / "replay_data.h").write_text(_replay_data(1000))
    host, image = _programs(tmp_path, "replay.c")
    on_host, on_target = _output(host), _output(image, emulated=True)
    lines = on_host.splitlines()
    assert len(lines) == 1000 and all(line[0] in "01" for line in lines)
    assert on_target == on_host


@pytest.mark.slow
def test_a_float_build_reads_a_counter_at_a_hundred_million_as_one_at_zero(tmp_path):
    """The same 1 000 samples with the encoders' counter 10^8 counts on (277 778 turns of
    360: a robot that has driven 70 km, or a counter that starts anywhere), and wrapping
    past LONG_MAX: the wheel angles are whole counts from the nearest whole turn, so the
    float build's voltages are the same bits as at 0, and within 1e-3 V of the double
    build's."""
    (tmp_path / "replay_data.h").write_text(_replay_data(1000))
    # LONG_MAX is 7 more than a multiple of 360 (a 64-bit host): the counts wrap past it.
    near_wrap = "(LONG_MAX-LONG_MAX%360L)"

    def voltages(real, offset):
        host, _ = _programs(tmp_path, "replay.c", real=real, image=False,
                            program_flags=[f"-DREPLAY_OFFSET={offset}"])  # fmt: skip
        lines = _output(host).splitlines()
        assert len(lines) == 1000 and all(line[0] in "01" for line in lines)
        return lines, np.array([_values(line[2:], 8 if real == "float" else 16) for line in lines])

    (at_zero, _), (far, single), (wrapped, _) = (
        voltages("float", offset) for offset in ("0L", "100000080L", near_wrap)
    )
    assert far == at_zero and wrapped == at_zero
    _, double = voltages("double", "100000080L")
    assert np.abs(single - double).max() < 1e-3


def _long_drive(tmp_path, real: str, counts: int, rebase: bool):
    """tests/c/long_drive.c's voltages (every 1000th sample) and the whole turns moved: a
    robot rolling at 0.5 m/s for ``counts`` encoder counts."""
    flags = [f"-DDRIVE_COUNTS={counts}L", f"-DREBASE={int(rebase)}"]
    host, _ = _programs(tmp_path, "long_drive.c", real=real, image=False, program_flags=flags)
    return subprocess.Popen([str(host)], stdout=subprocess.PIPE, text=True)


def _drive_output(process) -> tuple[np.ndarray, int]:
    out, _ = process.communicate(timeout=600)
    assert process.returncode == 0, process.returncode
    *rows, last = out.splitlines()
    voltages = np.array([[float(word) for word in row.split()[1:]] for row in rows])
    return voltages, int(last.split()[1])


@pytest.mark.slow
def test_a_float_build_driven_for_a_hundred_million_counts_stays_with_the_double_build(tmp_path):
    """10^8 counts (277 776 wheel turns of 360, 70 km at 0.5 m/s: 1.3 * 10^8 samples) of
    the Kalman filter and backstepping, the origin rebased by whole turns with the
    references: the float build's voltages stay within 1e-3 V of the double build's over
    the whole drive. Never rebased, a float build is 0.1 V off within 10^6 counts."""
    far = 100_000_002
    runs = [_long_drive(tmp_path, real, far, True) for real in ("float", "double")]
    (single, turns), (double, turns_double) = (_drive_output(run) for run in runs)
    assert turns == turns_double
    assert 0 <= far / 360 - turns < layout.REBASE_TURNS + 1  # the wheels near the origin
    assert len(single) == len(double) == (far // 3 * 4 + 999) // 1000
    assert np.abs(single - double).max() < 1e-3
    stale = [_long_drive(tmp_path, real, 1_000_002, False) for real in ("float", "double")]
    (single, _), (double, _) = (_drive_output(run) for run in stale)
    assert np.abs(single - double).max() > 0.1


def _closed_loop_data(n: int, x0, encoder_counts: int, directory=None) -> str:
    """A backstepping robot on the Kalman filter with the default (noisy, biased)
    sensors: the design (of ``directory``), the robot and the noise rows, as exact C
    initializers."""
    from twr_symbolic import runtime
    from twr_symbolic.runtime import loop

    robot = generated.hardware(directory)  # the loop at the robot's period, supply, driver
    settings = runtime.LoopSettings(
        controller="backstepping", estimator="kalman", sample_period=robot.sample_period,
        v_max=robot.v_max, driver=robot.driver, sensors=runtime.Sensors(seed=3, imu=robot.sensors),
    )  # fmt: skip
    p = generated.parameter_vector(generated.robot(directory), directory)
    chosen, noise, mount, bias = loop.estimated_inputs(settings, p, n, directory)
    pitch, yaw = runtime.controller_gains("backstepping", directory)
    rows = ", ".join(_array(row) for row in noise)
    return "\n".join([
        f"#define LOOP_N {n}",
        f"#define LOOP_CONTROLLER {layout.CONTROLLERS.index('backstepping')}",
        f"#define LOOP_ESTIMATOR {layout.ESTIMATORS.index('kalman')}",
        f"#define LOOP_ENCODER_COUNTS {encoder_counts}",
        f"#define LOOP_SAMPLE_PERIOD ((casadi_real){settings.sample_period.hex()})",
        f"#define LOOP_SUBSTEPS {settings.substeps}",
        f"#define LOOP_V_MAX ((casadi_real){float(settings.v_max).hex()})",
        f"#define LOOP_PWM_STEPS {settings.driver.pwm_steps}L",
        f"#define LOOP_DEADBAND ((casadi_real){float(settings.driver.deadband).hex()})",
        "#define LOOP_INTERNAL_RESISTANCE "
        f"((casadi_real){float(settings.driver.internal_resistance).hex()})",
        f"#define LOOP_P {_array(p)}",
        f"#define LOOP_PITCH_GAINS {_array(pitch)}",
        f"#define LOOP_YAW_GAINS {_array(yaw)}",
        f"#define LOOP_E {_array(chosen.constants)}",
        f"#define LOOP_MOUNT {_array(mount)}",
        f"#define LOOP_SENSOR_BIAS {_array(bias)}",
        f"#define LOOP_X0 {_array(x0)}",
        f"#define LOOP_NOISE {{{rows}}}",
        "",
    ])  # fmt: skip


def _values(line: str, size: int) -> np.ndarray:
    code = ">f" if size == 8 else ">d"
    return np.array([struct.unpack(code, bytes.fromhex(word))[0] for word in line.split()])


def _closed_loops(tmp_path, encoder_counts: int, directory=None):
    """The closed loop's output lines in float on the host and on the emulated target,
    and its rows (every 10th sample: state, voltages) in float and in double."""
    x0 = [0.0, 0.25, 0.0, 0.0, 0.0, 0.0]
    data = _closed_loop_data(3000, x0, encoder_counts, directory)
    (tmp_path / "closed_loop_data.h").write_text(data)
    portable = ["-DTWR_MATH(name)=twr_##name##f", "-include", "portable_math.h"]
    extra = [path for path in library_sources() if path.name != "twr_controller.c"]
    host, image = _programs(tmp_path, "closed_loop.c", [*extra, C_TESTS / "portable_math.c"],
                            flags=portable, directory=directory)  # fmt: skip
    double, _ = _programs(tmp_path, "closed_loop.c", extra, real="double", directory=directory)
    on_host, on_target = _output(host), _output(image, emulated=True)
    single = np.array([_values(line, 8) for line in on_host.splitlines()[:-1]])
    exact = np.array([_values(line, 16) for line in _output(double).splitlines()[:-1]])
    assert abs(exact[0, 1] - 0.25) < 1e-15 and abs(exact[-1, 1]) < 0.01  # it balanced
    return on_host, on_target, single, exact


@pytest.fixture(scope="module")
def fine_encoders(tmp_path_factory):
    """The paper robot designed for encoders of 2^22 counts (the library refuses a design
    for other encoders than the robot's): its generated folder."""
    from twr_symbolic.codegen.regenerate import regenerate
    from twr_symbolic.hardware import Hardware
    from twr_symbolic.sensor_settings import SensorSettings

    def build(folder):
        robot = Hardware(sensors=SensorSettings(encoder_counts=1 << 22))
        regenerate("paper", folder / "generated", hardware=robot, log=lambda line: None)

    return shared_folder(tmp_path_factory, "fine_encoders", build) / "generated"


@pytest.mark.slow
def test_the_hobby_robots_closed_loop_on_an_emulated_cortex_m4f_is_the_hosts(
    tmp_path, hobby_generated
):
    """The controller library at the hobby robot's 500 Hz, 7.4 V, 360 counts, on the
    simulated robot through its 8-bit PWM and deadband: the emulated target prints the
    host's float bits, and both balance as the double build does."""
    require_program("qemu-system-arm", ARM_INSTALL)
    on_host, on_target, single, exact = _closed_loops(tmp_path, 360, hobby_generated)
    assert on_target == on_host
    assert np.abs(single[:, -2:]).max() <= np.float32(7.4) and abs(single[-1, 1]) < 0.01
    # Float against double: a rounding that flips an encoder count or a PWM step moves the
    # run (as with 360 counts below), the tilt by at most about a degree.
    assert np.abs(single[:, 1] - exact[:, 1]).max() < 0.02


@pytest.mark.slow
@pytest.mark.parametrize("encoder_counts", [360, 1 << 22])
def test_the_whole_closed_loop_on_an_emulated_cortex_m4f_is_the_hosts_float_build(
    tmp_path, encoder_counts, request
):
    """3 s of the controller library (Kalman filter, backstepping) on the simulated
    robot (exact plant, RK4, noisy biased sensors) in float, from a 0.25 rad tilt: the
    emulated Cortex-M4F prints the host's bits (every 10th sample's state and voltages,
    and the last state), with the plant's sines from portable_math.c (the C libraries'
    sinf differ by an ulp). Against the double loop: with fine encoders (2^22 counts, and
    the Kalman filter designed for them, which trusts them the more) float stays within
    3e-4 rad of tilt and 0.02 V; with 360 counts a rounding that flips one count (17 mrad
    of wheel angle) moves the run by more, still within 0.6 deg."""
    require_program("qemu-system-arm", ARM_INSTALL)
    directory = None if encoder_counts == 360 else request.getfixturevalue("fine_encoders")
    on_host, on_target, single, exact = _closed_loops(tmp_path, encoder_counts, directory)
    assert len(on_host.splitlines()) == 301
    assert on_target == on_host
    deviation = np.abs(single - exact).max(axis=0)
    # [theta, psi, theta_dot, psi_dot, phi, phi_dot, X, Y, v_l, v_r]
    if encoder_counts == 360:
        tolerance = [0.05, 0.01, 0.5, 0.2, 1e-6, 1e-6, 2e-3, 1e-6, 0.3, 0.3]
    else:
        tolerance = [1e-3, 3e-4, 2e-2, 1e-2, 1e-6, 1e-6, 5e-5, 1e-6, 2e-2, 2e-2]
    assert np.all(deviation <= tolerance), deviation


def _example_log(tmp_path: Path, *flags: str) -> tuple[str, str]:
    """The log the example firmware (LOG=1, with ``flags``) sends on the simulated board:
    from its host float build and from its image on the emulated target."""
    require_program("qemu-system-arm", ARM_INSTALL)
    example = runtime_sources() / "twr_firmware_example.c"
    flags = ["-DLOG=1", *flags, '-DBOARD="simulated_board.h"', "-DTWR_MATH(name)=twr_##name##f",
             "-include", "portable_math.h"]  # fmt: skip
    extra = [runtime_sources() / name for name in ("twr_log.c", "twr_sample.c")]
    host, image = _programs(tmp_path, example, [*extra, C_TESTS / "portable_math.c"],
                            flags=flags)  # fmt: skip
    return _output(host), _output(image, emulated=True)


@pytest.mark.slow
def test_the_firmware_example_writes_a_log_that_identify_fits(tmp_path):
    """The example firmware with its log (LOG=1) on a simulated board (the design robot
    released from a 0.2 rad tilt, ideal sensors), on the host in float and as an image
    for the emulated target: both send the same log over their serial line, it reads as
    a log, and the fit from a guess with the pitch inertia 30 % off finds it again."""
    on_host, on_target = _example_log(tmp_path)
    assert on_target == on_host
    path = tmp_path / "firmware.csv"
    path.write_text(on_target)
    log = logs.read(path)
    robot = generated.robot()
    assert log.n == 3000 and log.source == "twr_firmware_example"
    assert log.parameters == f"{robot.label} ({robot.digest()})"
    # Released at the tilt: the wheels at −0.2 rad from the body, no rate yet.
    np.testing.assert_array_equal(log.counts[0], round(-0.2 / (2 * np.pi / 360)))
    assert log.imu[0, 0] == 0.0
    guess = robot.replace(J_psi=1.3 * robot.J_psi)
    _, result, _ = identify.identify(path, guess, free=("J_psi",))
    assert abs(result.estimate[0] / robot.J_psi - 1) < 0.005


@pytest.mark.slow
def test_the_firmware_example_drives_as_its_remote_says_on_the_emulated_target(tmp_path):
    """DRIVE=1 with the stand-in remote at 0.2 m/s and 0.5 rad/s: the emulated target's
    log is the host's float build's, and over its last second the wheels roll at the
    speed (the mean of the encoders) and turn at the yaw rate (their difference)."""
    on_host, on_target = _example_log(
        tmp_path, "-DDRIVE=1", "-DREMOTE_SPEED=0.2", "-DREMOTE_YAW_RATE=0.5", "-DBOARD_SAMPLES=4000"
    )
    assert on_target == on_host
    path = tmp_path / "driving.csv"
    path.write_text(on_target)
    log = logs.read(path)
    robot = generated.robot()
    angle = log.counts * (2 * np.pi / log.encoder_counts)  # each wheel relative to the body
    last = log.t >= log.t[-1] - 1.0
    rates = np.polyfit(log.t[last], angle[last], 1)[0]  # the body upright: θ̇_l, θ̇_r
    assert rates.mean() * robot.R == pytest.approx(0.2, rel=0.02)
    assert (rates[1] - rates[0]) * robot.R / robot.W == pytest.approx(0.5, rel=0.02)


def test_the_log_writer_refuses_what_does_not_fit_and_marks_what_is_not_a_number(tmp_path):
    """twr_log.h's edges: a row too long for its buffer, or a sample period that does not
    divide a second into whole microseconds, gives −1 and an empty string; a value that
    is not a number, or beyond 1e9, is written as nan or inf, which the reader refuses
    by name; the sensors given and the source are written as JSON; times are exact
    (sample 123 456 789 of 1 ms); the widest row fits TWR_LOG_ROW_MAX (checked with
    AddressSanitizer)."""
    program = tmp_path / "log_edges"
    c_dir, runtime_c = generated.artefacts() / "c", runtime_sources()
    subprocess.run(["gcc", "-std=c99", "-O2", "-fsanitize=address,undefined",
                    "-fno-sanitize-recover=all", "-Dcasadi_real=double", f"-I{c_dir}",
                    f"-I{runtime_c}", str(C_TESTS / "log_edges.c"), str(runtime_c / "twr_log.c"),
                    "-lm", "-o", str(program)], check=True)  # fmt: skip
    lines = _output(program).splitlines()
    row = "123456.789000,-1.234568,8.000000,-2147483647,42,nan,inf,-0.000000"
    assert lines[:7] == [f"{len(row) + 1}|{row}", "-1||", "-1||", "-1", "-1",
                         '# sensors = {"gyro_noise_density": 1}',
                         '# source = "a \\"b\\" \\\\ c\\u000a"']  # fmt: skip
    assert json.loads(lines[6].partition("=")[2]) == 'a "b" \\ c\n'
    assert lines[7] == log_format.COLUMN_LINE
    widest, limit = (int(v) for v in lines[8].split("<"))
    assert widest < limit
    good = logs.write(tmp_path / "good.csv", logs.Log(
        t=np.arange(600) * 0.001, v=np.zeros((600, 2)), counts=np.zeros((600, 2), int),
        imu=np.zeros((600, 3)), sample_period=0.001, encoder_counts=360, v_max=8.0,
        sensors=SensorSettings()))  # fmt: skip
    text = good.read_text().splitlines()
    text[20] = "0.012000,0.0,0.0,0,0,nan,inf,0.0"
    good.write_text("\n".join(text) + "\n")
    with pytest.raises(
        logs.LogError, match=r"sample 13 \(t = 0.012000\): gyro_y, acc_x not finite"
    ):
        logs.read(good)
