"""``make firmware``: static libraries and headers a firmware project takes as they are."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
from helpers import ARM_INSTALL, require_program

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
