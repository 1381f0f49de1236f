"""The telegraph scene against the dispersion relation c^2 q^2 = omega^2 + i omega lambda T_a (ew4).

The scene runs the GSH equations (momentum with the energy-derived stress, shear-strain
relaxation); the telegraph roots come from theory.py. Tolerances: on these small runs
the time-discretisation error of BDF2 is about 0.35 (omega dt)^2 (omega dt = 2 pi/200
here: 3.5e-4 at most) and the spatial error of P2/DG1 with 16 cells is below 1e-6, so
1e-3 has a margin of three while a wrong c, damping or softening shows at 1e-2 or more.
"""

from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from gsh_dolfinx import Parameters
from gsh_dolfinx import theory as th
from gsh_dolfinx.scenes import telegraph as tg

P = Parameters()
SMALL = dict(cells=16, degree=2, steps_per_period=200.0, modes="1,2", periods=1.5, pulse=False)


def run_modes(comm=MPI.COMM_WORLD, **changes) -> list[dict]:
    opts = tg.Options(**{**SMALL, **changes})
    return tg.measure_modes(opts, P, log=lambda *a: None, comm=comm)


@pytest.fixture(scope="module")
def sweep() -> list[dict]:
    # underdamped (1e-3), near-critical with both overdamped roots (2e-2), diffusive (0.2)
    return run_modes(temperatures="1e-3,2e-2,0.2")


def test_dispersion_underdamped_and_overdamped(sweep):
    regimes = {r["regime"] for r in sweep}
    assert regimes == {"propagating", "overdamped"}
    for r in sweep:
        assert r["rel_error"] <= 1e-3, r
    # the measured roots solve the dispersion relation itself, not just a table entry
    Delta0 = th.isotropic_compression(tg.Options().pressure, P.rho_ref, P)
    for r in sweep:
        w = complex(*r["omega_measured"])
        c, lamT = r["c"], th.lam(P.rho_ref, P) * r["T_a"]
        scale = (c * r["q"]) ** 2 + abs(w) ** 2 + abs(w) * lamT     # size of the three terms
        assert abs(c**2 * r["q"] ** 2 - (w**2 + 1j * w * lamT)) <= 3e-3 * scale
    assert Delta0 > 0


def test_diffusive_limit(sweep):
    """For omega << lambda T_a the slow root is the diffusion rate c^2 q^2/(lambda T_a)."""
    for r in (r for r in sweep if r["T_a"] == 0.2):
        rate = -r["omega_measured"][1]
        diffusion = r["c"] ** 2 * r["q"] ** 2 / (th.lam(P.rho_ref, P) * r["T_a"])
        # next order of the slow root: relative correction (c q/(lambda T))^2 < 5e-3 here
        assert rate == pytest.approx(diffusion, rel=1e-2)
        assert abs(r["omega_measured"][0]) < 1e-8 * rate


@pytest.mark.parametrize("integrator, order, tol", [("be", 1, 0.1), ("cn", 2, 0.15), ("bdf2", 2, 0.3)])
def test_error_falls_at_the_order_of_the_scheme(integrator, order, tol):
    """Halving dt divides the frequency error by 2^order.

    BDF2's first step is a backward Euler step; its O(dt^2) contribution to the fitted
    frequency has a different constant, so BDF2 reaches its asymptotic ratio more slowly.
    """
    # 64 cells: the spatial error (~1e-8) stays far below the temporal one, which it could
    # otherwise cancel in part and fake a higher order
    errs = [max(r["rel_error"] for r in run_modes(temperatures="1e-3", steps_per_period=spp,
                                                  integrator=integrator, cells=64))
            for spp in (200.0, 400.0, 800.0)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(orders - order) < tol), (errs, orders)


def test_softening_by_one_minus_alpha():
    """At T_a = T_alpha, alpha = alpha_bar/2: c = (1 - alpha) c_qs, visibly below c_qs."""
    (r,) = run_modes(temperatures=f"{P.T_alpha}", modes="1")
    alpha = th.alpha(P.T_alpha, P.rho_ref, P)
    assert alpha == pytest.approx(P.alpha_bar / 2)
    Delta0 = th.isotropic_compression(tg.Options().pressure, P.rho_ref, P)
    c_qs = th.quasi_static_shear_speed(Delta0, P.rho_ref, P)
    measured_c = r["omega_measured"][0] / r["q"]        # damping lambda T_alpha/2 is 0.04/s: negligible
    assert measured_c == pytest.approx((1 - alpha) * c_qs, rel=1e-3)
    assert abs(measured_c / c_qs - 1) > 100 * 1e-3        # the softening is far above the error


@pytest.mark.mpi
def test_same_numbers_on_one_and_two_ranks():
    """The frequencies of a COMM_WORLD run equal those of a serial run to 1e-9 relative.

    Both solve the same linear system to round-off (MUMPS LU); the fit amplifies the
    difference of the sampled amplitudes (~1e-15) by its conditioning (~1e4 here).
    """
    world = run_modes(temperatures="1e-3,2e-2")
    serial = run_modes(comm=MPI.COMM_SELF, temperatures="1e-3,2e-2")
    for a, b in zip(world, serial):
        wa, wb = complex(*a["omega_measured"]), complex(*b["omega_measured"])
        assert abs(wa - wb) <= 1e-9 * abs(wb)


def test_travelling_pulse(tmp_path):
    """Pulse speed c and decay length 2c/(lambda T_a), on a coarse run."""
    opts = tg.Options(cells=16, pulse_steps=50.0, output_every=10**6)
    r = tg.travelling_pulse(opts, P, tmp_path, log=lambda *a: None)
    # peak tracking on the DG dof grid (h = 2 m/256) over 1.4 m: speed to ~0.5 %; the decay
    # length is fitted over a decay of e^-1.4 of the peak, to a few per cent at this resolution
    assert r["speed_rel_error"] < 1e-2
    assert r["decay_rel_error"] < 5e-2
    assert (tmp_path / "v.xdmf").exists()


def test_self_heating_wave(tmp_path):
    """With T_g solved, the mode's energy obeys dE/dt = -D and its damping grows with amplitude.

    dE/dt = -D holds exactly for the semi-discrete Galerkin system; what remains is
    Crank-Nicolson's O(dt^2) error, relative to the energy lost: 4.7e-3 at 200 steps per
    period and 2.9e-4 at 800 for the worst amplitude (1e-4, which loses the least), so
    about 1.2e-3 at the 400 used here. 2e-3 leaves margin; leaving out the relaxation
    term -lambda T_g pi:u*, which carries nearly all of D, would miss by 100 %.
    """
    opts = tg.Options(cells=16, steps_per_period=1200.0)       # 400 steps per period of the mode
    rows = tg.self_heating(opts, P, tmp_path, log=lambda *a: None)["self_heating"]
    for r in rows:
        assert r["energy_balance_rel_error"] < 2e-3
    weak = rows[0]
    # the weakest wave barely heats: its energy decays at lambda T_a (T_g = T_a), to 1e-3
    assert weak["energy_decay_rate"] == pytest.approx(weak["linear_rate"], rel=1e-3)
    rates = [r["energy_decay_rate"] for r in rows]
    assert all(b > 1.5 * a for a, b in zip(rates[1:], rates[2:]))    # heating: damping grows
    assert rates[-1] > 50 * weak["linear_rate"]
    assert (tmp_path / "self_heating.png").exists()
