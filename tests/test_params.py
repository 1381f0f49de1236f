"""Tests of gsh_dolfinx.params: validation, TOML I/O and the default set's plausibility."""

from __future__ import annotations

import dataclasses
import math

import pytest

from gsh_dolfinx import params, theory
from gsh_dolfinx.params import ParameterError, Parameters


def approx(expected, rel=None, abs=0.0):
    """pytest.approx without its default absolute tolerance 1e-12: many values here are smaller."""
    return pytest.approx(expected, rel=rel, abs=abs)


def _error(fn, *args, **kwargs) -> str:
    with pytest.raises(ParameterError) as info:
        fn(*args, **kwargs)
    message = str(info.value)
    assert "\n" not in message, message          # one line
    return message


def test_default_set_is_valid_and_frozen():
    p = Parameters()
    assert Parameters(**p.to_dict()) == p
    assert set(p.to_dict()) == set(params.names())
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.B0 = 1.0
    # every default lies in its declared range
    for name in params.names():
        m = params.metadata(name)
        v = getattr(p, name)
        assert (v > m["lo"] if m["lo_open"] else v >= m["lo"]), name
        assert (v < m["hi"] if m["hi_open"] else v <= m["hi"]), name


# (changes, parameter named in the message, allowed range quoted in the message)
BAD_VALUES = [
    (dict(B0=math.nan), "B0", "0 < B0"),
    (dict(B0=math.inf), "B0", "0 < B0"),
    (dict(B0=-math.inf), "B0", "0 < B0"),
    (dict(B0=-1.0), "B0", "0 < B0"),
    (dict(lam=0.0), "lam", "0 < lam"),                      # open bound
    (dict(gamma0=-1e-3), "gamma0", "0 <= gamma0"),
    (dict(eta1=-0.15), "eta1", "0 <= eta1"),
    (dict(a=0.0), "a", "0 < a <= 10"),
    (dict(Delta_reg=1e-5), "Delta_reg", "0 < Delta_reg <= 1e-06"),
    (dict(C_over_B=11.0), "C_over_B", "-10 <= C_over_B <= 10"),
    (dict(n_eta1=-6.0), "n_eta1", "-5 <= n_eta1 <= 5"),
    (dict(alpha_bar=1.0), "alpha_bar", "0 <= alpha_bar < 1"),
    (dict(alpha_bar=1.5), "alpha_bar", "0 <= alpha_bar < 1"),
    (dict(alpha_bar=-0.1), "alpha_bar", "0 <= alpha_bar < 1"),
    (dict(rho_cp="dense"), "rho_cp", "0 < rho_cp"),         # wrong type: string
    (dict(B0=True), "B0", "0 < B0"),                        # wrong type: bool
    (dict(B0=None), "B0", "0 < B0"),
    (dict(rho_lp=1600.0), "rho_lp", "rho_lp < rho_cp"),     # rho_lp = rho_cp
    (dict(rho_lp=1700.0), "rho_lp", "rho_lp < rho_cp"),
    (dict(rho_ref=1300.0), "rho_ref", "rho_lp < rho_ref < rho_cp"),
    (dict(rho_ref=1360.0), "rho_ref", "rho_lp < rho_ref < rho_cp"),
    (dict(rho_ref=1600.0), "rho_ref", "rho_lp < rho_ref < rho_cp"),
    (dict(rho_ref=1650.0), "rho_ref", "rho_lp < rho_ref < rho_cp"),
]


@pytest.mark.parametrize("changes, name, allowed", BAD_VALUES)
def test_bad_value_is_rejected_with_name_and_range(changes, name, allowed):
    for build in (lambda: Parameters().replace(**changes), lambda: Parameters(**changes)):
        message = _error(build)
        assert f"'{name}'" in message
        assert allowed in message, message


def _Lambda1_limit(p):
    # eq. 3b-5: Lambda1/alpha1_bar < sqrt(2B/A), Lambda1 = lambda1 sqrt(eta1/gamma1)
    return p.lam1 * math.sqrt(p.eta1 / p.gamma1) / math.sqrt(2.0 * p.B_over_A)


def test_critical_state_outside_coulomb_yield_is_rejected():
    p = Parameters()
    threshold = _Lambda1_limit(p)                            # 123.2 for the defaults
    assert p.alpha1_bar > threshold
    message = _error(p.replace, alpha1_bar=0.99 * threshold)
    assert "'alpha1_bar'" in message and "3b-5" in message
    assert "allowed alpha1_bar >" in message and f"{threshold:.6g}" in message
    assert p.replace(alpha1_bar=1.01 * threshold).alpha1_bar == 1.01 * threshold
    # the same bound reached through another parameter (faster compressional relaxation)
    q = p.replace(alpha1_bar=130.0)
    _error(q.replace, lam1=q.lam1 * 1.1)


def test_unknown_name_is_rejected():
    message = _error(Parameters().replace, lambda_=1.0)
    assert "'lambda_'" in message and "known:" in message
    message = _error(Parameters.from_mapping, {"B_0": 1e9})
    assert "'B_0'" in message


def test_from_mapping_accepts_numeric_strings_and_rejects_others():
    p = Parameters.from_mapping({"B0": "2e9", "a": 0.2, "rho_ref": 1450})
    assert (p.B0, p.a, p.rho_ref) == (2e9, 0.2, 1450.0)
    for bad in ("stiff", True, None, [1.0], "nan", "inf"):
        message = _error(Parameters.from_mapping, {"B0": bad})
        assert "'B0'" in message


@pytest.mark.parametrize("bad", ["stiff", True])
def test_from_mapping_wrong_type_message_gives_allowed_range(bad):
    message = _error(Parameters.from_mapping, {"B0": bad})
    assert "0 < B0" in message


def test_toml_round_trip(tmp_path):
    sets = [Parameters(),
            Parameters().replace(n_gamma1=-0.5, n_eta1=-1.5, C_over_B=0.05, D1=1.0, D2=2.0, D3=2.0,
                                 B_over_A=1.0 / 0.6, Delta_reg=3e-13, rho_ref=1411.1111111111111,
                                 B0=2)]
    for k, p in enumerate(sets):
        path = tmp_path / f"p{k}.toml"
        path.write_text(p.to_toml())
        q = Parameters.from_toml(path)
        assert q == p
        assert all(getattr(q, n) == getattr(p, n) for n in params.names())   # bit-exact floats


def test_toml_partial_file_and_bare_table(tmp_path):
    path = tmp_path / "partial.toml"
    path.write_text("[material]\nB0 = 2.0e9\nn_eta1 = -1.5\n")
    assert Parameters.from_toml(path) == Parameters().replace(B0=2e9, n_eta1=-1.5)
    bare = tmp_path / "bare.toml"
    bare.write_text("a = 0.2\n")
    assert Parameters.from_toml(bare) == Parameters().replace(a=0.2)


@pytest.mark.parametrize("text, name", [
    ("[material]\nB0 = = 3\n", None),                # corrupt
    ("[material\nB0 = 3\n", None),                   # corrupt
    ("[material]\nalpha_bar = 1.0\n", "alpha_bar"),  # valid TOML, bad value
    ("[material]\nB0 = 'stiff'\n", "B0"),
    ("[material]\nrho_lp = 1700.0\n", "rho_lp"),
    ("[material]\nfoo = 1.0\n", "foo"),
])
def test_bad_toml_file_is_rejected(tmp_path, text, name):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    message = _error(Parameters.from_toml, path)
    assert (str(path) in message) if name is None else (f"'{name}'" in message)


def test_missing_toml_file_is_rejected(tmp_path):
    path = tmp_path / "nowhere.toml"
    message = _error(Parameters.from_toml, path)
    assert str(path) in message and "does not exist" in message


def test_markdown_table_lists_every_parameter():
    table = params.markdown_table()
    lines = table.strip().splitlines()
    assert len(lines) == 2 + len(params.names())
    for name, line in zip(params.names(), lines[2:]):
        assert line.startswith(f"| `{name}` |")


# ---------------------------------------------------------------- plausibility (issue)
# Independent numpy forms of the few closed forms used, from GSH_MODEL.md.
def _B(rho, p):
    rho_bar = (20 * p.rho_lp - 11 * p.rho_cp) / 9
    return p.B0 * ((rho - rho_bar) / (p.rho_cp - rho)) ** 0.15


@pytest.mark.parametrize("P", [1e4, 1e5])
def test_default_shear_wave_speed_is_that_of_glass_beads(P):
    p = Parameters()
    rho = p.rho_ref
    Delta0 = (P / _B(rho, p)) ** (2 / 3)                       # P = B Delta^1.5 (isotropic)
    c_qs = math.sqrt(_B(rho, p) / p.B_over_A * math.sqrt(Delta0) / rho)
    assert 100.0 <= c_qs <= 300.0
    assert theory.quasi_static_shear_speed(theory.isotropic_compression(P, rho, p), rho, p) == \
        approx(c_qs, rel=1e-12)


def test_default_critical_strain_time_and_ratios():
    p = Parameters()
    rho = p.rho_ref
    # hypoplastic shear rate v_s = 1/s: critical elastic shear strain ~ 1e-3 (factor 2)
    u_c = theory.critical_state(1.0, rho, p).u_s
    assert 0.5e-3 <= u_c <= 2e-3
    assert 0.7 <= 1.0 - p.alpha_bar <= 0.8
    tau_T = rho * p.b0 * (1 - rho / p.rho_cp) ** p.a / p.gamma1      # rho b / gamma1 at rho_ref
    assert 0.5e-3 <= tau_T <= 2e-3
    assert p.B_over_A == approx(5.0 / 3.0, rel=1e-15)
    assert p.rho_lp == approx(0.85 * p.rho_cp, rel=1e-15)
    # paper: Lambda ~ 3.3 Lambda1
    assert p.lam / p.lam1 == approx(3.3, rel=0.05)
