"""Waves in prestressed media (issue "Scenes across GSH's regimes"): acoustic tensor and GSH transient.

Independent references written here in numpy from GSH_MODEL.md / 2b-2, never from the code
under test: the closed-form Hessian of w = sqrt(D)(2B D^2/5 + A u_s^2),
    K = w_DD d(x)d - 2 w_Ds (d(x)u* + u*(x)d) + 2 w_s (I_sym - d(x)d/3),
    w_DD = 3/2 B sqrt(D) - A u_s^2 / (4 D^1.5),  w_Ds = A/(2 sqrt(D)),  w_s = A sqrt(D),
(d = identity), from which, for an isotropic prestress, c_S^2 = A sqrt(D)/rho and
c_P^2 = (3/2 B + 4/3 A) sqrt(D)/rho, so c ~ D^(1/4) ~ P^(1/6) with P = B D^1.5.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from mpi4py import MPI

from gsh_dolfinx import acoustics as ac
from gsh_dolfinx.params import Parameters
from gsh_dolfinx.validation import ParameterError

I3 = np.eye(3)
P_DEFAULT = Parameters()


def np_B(rho, p):
    return p.B0 * ((rho - (20 * p.rho_lp - 11 * p.rho_cp) / 9) / (p.rho_cp - rho)) ** 0.15   # 2b-4


def np_hessian(u, rho, p):
    """Closed-form d^2 w/du du of 2b-2 on symmetric tensors (C = D = 0)."""
    B = np_B(rho, p)
    A = B / p.B_over_A
    D = -np.trace(u)
    us = u + D / 3 * I3
    s = np.sum(us * us)
    w_DD = 1.5 * B * math.sqrt(D) - A * s / (4 * D**1.5)
    w_Ds = A / (2 * math.sqrt(D))
    w_s = A * math.sqrt(D)
    dd = np.einsum("ij,kl->ijkl", I3, I3)
    I_sym = 0.5 * (np.einsum("ik,jl->ijkl", I3, I3) + np.einsum("il,jk->ijkl", I3, I3))
    return (w_DD * dd - 2 * w_Ds * (np.einsum("ij,kl->ijkl", I3, us) + np.einsum("ij,kl->ijkl", us, I3))
            + 2 * w_s * (I_sym - dd / 3))


def np_stress(u, rho, p):
    """pi of 2b-2a."""
    B = np_B(rho, p)
    A = B / p.B_over_A
    D = -np.trace(u)
    us = u + D / 3 * I3
    return math.sqrt(D) * (B * D + A * np.sum(us * us) / (2 * D)) * I3 - 2 * A * math.sqrt(D) * us


# ---------------------------------------------------------------- (a) acoustic tensor, no mesh

@pytest.mark.parametrize("P", [1e3, 5e4, 1e6])
def test_isotropic_speeds_closed_form(P):
    """c_S^2 = A sqrt(D)/rho, c_P^2 = (3/2 B + 4/3 A) sqrt(D)/rho, P = B D^1.5, to 1e-10.

    The UFL Hessian and the closed form agree to round-off (~1e-15); the contact regularisation
    changes D by delta^2/(4 D^2) ~ 1e-17; 1e-10 leaves room for both and catches any wrong factor.
    """
    p, rho = P_DEFAULT, P_DEFAULT.rho_ref
    u0 = ac.prestrain_for_stress(P * I3, rho, p)
    D = -np.trace(u0)
    B = np_B(rho, p)
    A = B / p.B_over_A
    assert B * D**1.5 == pytest.approx(P, rel=1e-12)
    assert np.abs(u0 + D / 3 * I3).max() < 1e-12 * D          # isotropic strain
    n = np.array([1.0, 2.0, -0.5])
    c, e = ac.wave_speeds(ac.energy_point(p).stiffness(u0, rho), n, rho)
    assert c[0] ** 2 == pytest.approx((1.5 * B + 4 / 3 * A) * math.sqrt(D) / rho, rel=1e-10)
    assert c[1] ** 2 == pytest.approx(A * math.sqrt(D) / rho, rel=1e-10)
    assert c[2] ** 2 == pytest.approx(A * math.sqrt(D) / rho, rel=1e-10)
    assert abs(e[:, 0] @ n) / np.linalg.norm(n) == pytest.approx(1.0, rel=1e-10)   # longitudinal P


def test_speeds_scale_as_P_to_the_one_sixth():
    """d ln c / d ln P = 1/6 for both waves over P = 1e3..1e6 Pa, to 1e-6 (exact for w ~ D^2.5)."""
    from gsh_dolfinx.scenes.waves import isotropic_speeds
    iso = isotropic_speeds(np.geomspace(1e3, 1e6, 7), P_DEFAULT)
    assert iso["slope_P"] == pytest.approx(1 / 6, abs=1e-6)
    assert iso["slope_S"] == pytest.approx(1 / 6, abs=1e-6)
    c_S = np.array(iso["c_S"])
    assert c_S[-1] / c_S[0] == pytest.approx(1e3 ** (1 / 6), rel=1e-10)
    assert iso["c_S_closed_form_max_rel_error"] < 1e-10


@pytest.mark.parametrize("K0", [0.5, 2.0])
def test_uniaxial_acoustic_tensor_against_closed_form_hessian(K0):
    """Prestrain solves pi(u0) = sigma (2b-2a), and all three c^2 agree with the numpy Hessian, to 1e-10."""
    p, rho = P_DEFAULT, P_DEFAULT.rho_ref
    sigma = ac.axial_stress_tensor([0.0, 0.0, 1.0], 1e5, K0 * 1e5)
    u0 = ac.prestrain_for_stress(sigma, rho, p)
    assert np_stress(u0, rho, p) == pytest.approx(sigma, rel=1e-10, abs=1e-10 * 1e5)
    K_ufl = ac.energy_point(p).stiffness(u0, rho)
    K_np = np_hessian(u0, rho, p)
    for theta in np.radians([0.0, 20.0, 45.0, 70.0, 90.0]):
        n = np.array([np.sin(theta), 0.0, np.cos(theta)])
        c2_np = np.linalg.eigvalsh(np.einsum("imkl,m,l->ik", K_np, n, n) / rho)[::-1]
        c, _ = ac.wave_speeds(K_ufl, n, rho)
        assert c**2 == pytest.approx(c2_np, rel=1e-10)


def test_stress_induced_anisotropy():
    """Quasi-P is fastest along the larger principal stress; the SH wave keeps c^2 = A sqrt(D)/rho."""
    p, rho = P_DEFAULT, P_DEFAULT.rho_ref
    angles = np.array([0.0, 30.0, 60.0, 90.0])
    for K0, faster_along_axis in ((0.5, True), (2.0, False)):
        sigma = ac.axial_stress_tensor([0.0, 0.0, 1.0], 1e5, K0 * 1e5)
        u0 = ac.prestrain_for_stress(sigma, rho, p)
        c = ac.speeds_against_angle(u0, angles, rho, p)
        assert (c[0, 0] > c[-1, 0]) == faster_along_axis
        assert np.all(np.diff(c[:, 0]) < 0) == faster_along_axis       # monotonic in between
        # SH (polarised normal to the axis-n plane): u*(e, n) = 0 and e.n = 0 leave only w_s.
        A = np_B(rho, p) / p.B_over_A
        c_sh = math.sqrt(A * math.sqrt(-np.trace(u0)) / rho)
        assert np.min(np.abs(c[:, 1:] - c_sh), axis=1) == pytest.approx(0.0, abs=1e-10 * c_sh)


def test_rotated_prestress_gives_the_same_speeds():
    """Axis z with n at theta from it, and n = x with the axis rotated by theta: equal to round-off."""
    from gsh_dolfinx.scenes.waves import Options, axis_at, uniaxial_prestrain
    p, rho, opts = P_DEFAULT, P_DEFAULT.rho_ref, Options()
    u_z = uniaxial_prestrain(np.array([0.0, 0.0, 1.0]), opts, p)
    for theta in (15.0, 50.0):
        u_rot = uniaxial_prestrain(axis_at(theta), opts, p)
        c_rot, _ = ac.wave_speeds(ac.energy_point(p).stiffness(u_rot, rho), np.array([1.0, 0.0, 0.0]), rho)
        assert c_rot == pytest.approx(ac.speeds_against_angle(u_z, np.array([theta]), rho, p)[0], rel=1e-12)


def test_bad_input_is_rejected():
    from gsh_dolfinx.scenes.waves import Options, uniaxial_prestrain
    with pytest.raises(ParameterError, match="angles"):
        Options(angles="30,95")
    with pytest.raises(ParameterError, match="pressure_max"):
        Options(pressure_min=1e5, pressure_max=1e4)
    with pytest.raises(ParameterError, match="lateral_ratio"):         # outside Coulomb yield (K0 < 0.29)
        uniaxial_prestrain(np.array([0.0, 0.0, 1.0]), Options(lateral_ratio=0.1), P_DEFAULT)
    with pytest.raises(ParameterError, match="wave normal"):
        ac.unit(np.zeros(3))
    with pytest.raises(ParameterError, match="mean prestress"):
        ac.prestrain_for_stress(-1e4 * I3, P_DEFAULT.rho_ref, P_DEFAULT)


# ---------------------------------------------------------------- (b) GSH transient against (a)

def transient(theta, cells, comm=MPI.COMM_WORLD):
    from gsh_dolfinx.scenes.waves import Options, transient_speeds
    return transient_speeds(theta, Options(cells=cells), P_DEFAULT, comm=comm)


def test_transient_speeds_match_acoustic_tensor():
    """Quasi-P and both quasi-S measured in the GSH run agree with the acoustic tensor to 1e-4.

    The run is excited along generic directions and its speeds and polarisations are read off
    the one-step map of the modal velocity, so nothing of the acoustic tensor enters the fit.

    CN's phase error is removed exactly, so the difference is the P2/DG1 spatial error of mode
    q = pi/L, ~ (q h)^4: 3e-6 at 12 cells, 30x below the tolerance; a wrong stiffness, density
    or polarisation coupling shows at 1e-3 or more. The error must also fall as h^4.
    """
    for theta in (30.0, 60.0, 90.0):
        r = transient(theta, cells=12)
        assert max(r["rel_difference"]) < 1e-4, r
        # polarisations measured from the run (excited along generic directions): ~1e-7 at 12 cells
        assert max(r["polarisation_error"]) < 1e-5, r
    coarse, fine = transient(45.0, cells=6), transient(45.0, cells=12)
    order = np.log2(np.array(coarse["rel_difference"]) / np.array(fine["rel_difference"]))
    assert order == pytest.approx([4.0, 4.0, 4.0], abs=0.3)


@pytest.mark.slow
@pytest.mark.parametrize("degree, cells", [(1, (8, 16, 32)), (2, (6, 12, 24)), (3, (4, 8, 16))])
def test_frequency_error_falls_as_h_to_the_2k(degree, cells):
    """P_k velocity / DG_(k-1) strain: the mode's frequency error falls as h^(2k) (measured 2.00, 4.00, 6.05)."""
    from gsh_dolfinx.scenes.waves import Options, transient_speeds
    errors = [max(transient_speeds(45.0, Options(cells=n, degree=degree), P_DEFAULT)["rel_difference"])
              for n in cells]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert orders == pytest.approx(2 * degree, abs=0.2)


def test_scene_writes_summary_plot_and_fields(tmp_path):
    from gsh_dolfinx.runner import run_scene
    s = run_scene("waves", {"angles": "45", "cells": "8"}, out=tmp_path, log=lambda *a, **k: None)
    stored = json.loads((tmp_path / "summary.json").read_text())
    assert stored["status"] == "finished"
    assert stored["max_rel_difference"] == pytest.approx(s["max_rel_difference"]) and s["max_rel_difference"] < 1e-4
    assert stored["anisotropy_P"] > 1.0                      # K0 = 0.5: faster along the axis
    assert (tmp_path / "waves.png").stat().st_size > 0
    assert {"theta_45/v.xdmf", "theta_45/strain.xdmf", "theta_45/stress.xdmf"} <= set(stored["fields"])
    assert (tmp_path / "theta_45" / "v.h5").exists()


# ---------------------------------------------------------------- (c) 1 rank against 2 ranks

@pytest.mark.mpi
def test_transient_speeds_same_on_one_and_two_ranks():
    """The measured speeds on all ranks equal a serial run of the same mesh to 1e-10 (round-off ~1e-13)."""
    parallel = transient(45.0, cells=10, comm=MPI.COMM_WORLD)
    serial = transient(45.0, cells=10, comm=MPI.COMM_SELF)
    assert parallel["steps"] == serial["steps"]
    assert parallel["c_transient"] == pytest.approx(serial["c_transient"], rel=1e-10)
