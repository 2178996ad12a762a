"""``make firmware``: static libraries and headers a firmware project takes as they are."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest
from helpers import ARM_INSTALL, loop_readings, require_program

from twr_symbolic import firmware, generated
from twr_symbolic.runtime.cloop import runtime_sources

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
  config.encoder_counts = 360;
  config.v_max = TWR_DEFAULT_V_MAX;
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
    out, report = built
    for target in ("cortex-m4f", "host"):
        assert (out / target / "libtwr_controller.a").stat().st_size > 0
        assert f"{target}: {out / target / 'libtwr_controller.a'}" in report
    for header in ("twr_controller.h", "twr_generated.h", "twr_layout.h", "twr_defaults.h"):
        assert (out / "include" / header).is_file()
    rows = dict(
        (line.split("|")[1].strip(" `"), line.split("|")[2:4])
        for line in report.splitlines()
        if line.startswith("| `twr_controller_step`")
    )
    code, frame = (int(cell) for cell in rows["twr_controller_step"])
    assert code > 0 and 0 < frame <= 512


@pytest.mark.slow
def test_a_program_links_the_host_library_as_it_is(built, tmp_path):
    """A firmware-like main in single precision against the library and its headers: an
    upright robot at rest, tilted 0.1 rad by its accelerometer, gets the estimate 0.1."""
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


# --- the emulated Cortex-M4F -------------------------------------------------------------

C_TESTS = Path(__file__).resolve().parent / "c"
QEMU = [
    "-machine", "mps2-an386", "-cpu", "cortex-m4", "-nographic", "-monitor", "none",
    "-serial", "none", "-chardev", "stdio,id=con,signal=off",
    "-semihosting-config", "enable=on,target=native,chardev=con",
]  # fmt: skip
FLOAT = ["-std=c99", "-O2", "-Dcasadi_real=float", "-ffp-contract=off"]


def _array(values) -> str:
    return "{" + ", ".join(f"(casadi_real){float(v).hex()}" for v in values) + "}"


def _replay_data(n: int) -> str:
    """The design and n samples of a closed-loop run's readings (Kalman filter,
    backstepping, released upright but moving), as C initializers; exact (hexadecimal)
    literals. Upright at rest the initial tilt, atan2(−0, g) = 0, is exact in every C
    library (newlib's and glibc's atan2f may differ by an ulp elsewhere)."""
    from twr_symbolic import layout, runtime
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
        "#define REPLAY_ENCODER_COUNTS 360",
        f"#define REPLAY_P {_array(generated.parameter_vector(generated.robot()))}",
        f"#define REPLAY_PITCH_GAINS {_array(pitch)}",
        f"#define REPLAY_YAW_GAINS {_array(yaw)}",
        f"#define REPLAY_E {_array(e)}",
        f"#define REPLAY_AT_REST {_array(imu0)}",
        f"#define REPLAY_AT_REST_ENC_L {float(enc_l).hex()}",
        f"#define REPLAY_AT_REST_ENC_R {float(enc_r).hex()}",
        f"#define REPLAY_COUNTS {{{counts}}}",
        f"#define REPLAY_IMU {{{imu}}}",
        "",
    ])  # fmt: skip


@pytest.mark.slow
def test_the_controller_library_on_an_emulated_cortex_m4f_is_the_hosts_float_build(tmp_path):
    """1 000 samples of recorded readings through the library: the image for QEMU's
    mps2-an386 (Cortex-M4F, hard float) prints the host's float build's voltages bit
    for bit."""
    cc = require_program("arm-none-eabi-gcc", ARM_INSTALL)
    qemu = require_program("qemu-system-arm", ARM_INSTALL)
    (tmp_path / "replay_data.h").write_text(_replay_data(1000))
    c_dir, runtime_c = generated.artefacts() / "c", runtime_sources()
    include = [f"-I{tmp_path}", f"-I{c_dir}", f"-I{runtime_c}", f"-I{C_TESTS / 'mps2'}"]
    sources = [str(C_TESTS / "replay.c"), str(runtime_c / "twr_controller.c"),
               str(c_dir / "twr_generated.c")]  # fmt: skip
    host = tmp_path / "replay_host"
    subprocess.run(["gcc", *FLOAT, *include, *sources, "-lm", "-o", str(host)], check=True)
    image = tmp_path / "replay.elf"
    subprocess.run(
        [cc, *firmware.TARGETS[0].flags, *FLOAT, *include, "-nostartfiles",
         "-T", str(C_TESTS / "mps2" / "mps2_an386.ld"), "-Wl,--gc-sections",
         "-ffunction-sections", "-fdata-sections",
         str(C_TESTS / "mps2" / "startup.c"), str(C_TESTS / "mps2" / "semihost.c"), *sources,
         "-lm", "-o", str(image)],
        check=True,
    )  # fmt: skip
    on_host = subprocess.run([str(host)], capture_output=True, text=True, check=True).stdout
    on_target = subprocess.run([qemu, *QEMU, "-kernel", str(image)], capture_output=True,
                               text=True, timeout=120, check=True).stdout  # fmt: skip
    lines = on_host.splitlines()
    assert len(lines) == 1000 and all(line[0] in "01" for line in lines)
    assert on_target == on_host
