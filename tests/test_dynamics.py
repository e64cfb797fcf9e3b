"""The dynamics card: autograd Jacobians, the QR (Benettin) Lyapunov spectrum against
published values, the Kaplan-Yorke dimension, regime labels, the written card and its typed
reader."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from pidm_bench.data.api import load_test_set
from pidm_bench.execution.dynamics import write_dynamics_cards
from pidm_bench.render.dynamics import render_card
from pidm_bench.science import dynamics
from pidm_bench.science.dynamics import (
    SpectrumSettings,
    flow_jacobian,
    jacobian,
    kaplan_yorke_dimension,
    lyapunov_spectrum,
    regime,
)
from pidm_bench.science.integrators import dp5_step
from pidm_bench.store.dynamics_card import CardError, canonical_starts, load_card, parse_card
from pidm_bench.systems import get_system

LORENZ = get_system("lorenz63")
ROSSLER = get_system("rossler")


def lorenz_jacobian(x: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
    """The Lorenz-63 Jacobian written out by hand."""
    sigma, rho, beta = p[..., 0], p[..., 1], p[..., 2]
    u, v, w = x[..., 0], x[..., 1], x[..., 2]
    zero, one = torch.zeros_like(u), torch.ones_like(u)
    rows = [
        torch.stack([-sigma * one, sigma * one, zero], -1),
        torch.stack([rho - w, -one, -u], -1),
        torch.stack([v, u, -beta * one], -1),
    ]
    return torch.stack(rows, -2)


def lorenz96_40(x, p):
    """Lorenz-96 with as many variables as ``x`` has (here 40), for the published N = 40 value."""
    return (torch.roll(x, -1, -1) - torch.roll(x, 2, -1)) * torch.roll(x, 1, -1) - x + p[..., 0:1]


def _canonical(system, settings, n):
    return canonical_starts(system, settings)[:n], np.tile(system.canonical_params, (n, 1))


def test_autograd_jacobian_equals_hand_written_lorenz63():
    rng = np.random.default_rng(0)
    x = torch.tensor(rng.normal(0, 15, size=(4, 7, 3)))
    p = torch.tensor(rng.uniform(1, 30, size=(4, 7, 3)))
    assert torch.max(torch.abs(jacobian(LORENZ.vector_field, x, p) - lorenz_jacobian(x, p))) < 1e-12


def test_flow_jacobian_is_dp5_on_the_tangent_equation():
    """Differentiating the DP5 step equals DP5 on (x, V) with dV/dt = J(x) V."""
    rng = np.random.default_rng(1)
    x = torch.tensor(rng.normal(0, 10, size=(5, 3)))
    p = torch.tensor(LORENZ.canonical_params).expand(5, 3)

    def augmented(z, q):
        state, frame = z[..., :3], z[..., 3:].reshape(*z.shape[:-1], 3, 3)
        tangent = lorenz_jacobian(state, q) @ frame
        return torch.cat([LORENZ.vector_field(state, q), tangent.flatten(-2)], -1)

    z = torch.cat([x, torch.eye(3, dtype=x.dtype).expand(5, 3, 3).flatten(-2)], -1)
    for _ in range(3):
        z = dp5_step(augmented, z, p, 0.02)
    x3, m = flow_jacobian(LORENZ.vector_field, x, p, 0.02, 3)
    assert torch.max(torch.abs(x3 - z[:, :3])) < 1e-12
    assert torch.max(torch.abs(m - z[:, 3:].reshape(5, 3, 3))) < 1e-11


def test_lorenz63_exponents_sum_to_the_trace():
    """Liouville: over any time the exponents sum to the trace -(sigma + 1 + beta) exactly;
    the DP5 flow map reproduces it to O(h^6)."""
    settings = SpectrumSettings(h=0.01, transient=0.0, duration=2.0, qr_every=5)
    x0, p = _canonical(LORENZ, settings, 2)
    sums = lyapunov_spectrum(LORENZ.vector_field, x0, p, settings).exponents.sum(axis=1)
    np.testing.assert_allclose(sums, -(10 + 1 + 8 / 3), atol=1e-8)


def test_lorenz63_spectrum_and_kaplan_yorke_at_canonical_parameters():
    # 8 starts x 100 time units: standard error ~0.003 on each exponent (about 10 s)
    settings = SpectrumSettings(h=0.02, transient=10.0, duration=100.0, qr_every=5)
    spectrum = lyapunov_spectrum(LORENZ.vector_field, *_canonical(LORENZ, settings, 8), settings)
    mean = spectrum.exponents.mean(axis=0)
    assert abs(mean[0] - 0.906) < 0.03
    assert abs(mean[1]) < 0.01
    assert abs(mean[2] + 14.57) < 0.03
    assert abs(kaplan_yorke_dimension(mean) - 2.06) < 0.01
    assert set(spectrum.regimes()) == {"chaotic"}


def test_rossler_largest_exponent_at_canonical_parameters():
    # lambda_1 = 0.071 converges slowly: 16 orbits of 250 time units (about 10 s)
    settings = SpectrumSettings(h=0.05, transient=50.0, duration=250.0, qr_every=4)
    spectrum = lyapunov_spectrum(ROSSLER.vector_field, *_canonical(ROSSLER, settings, 16), settings)
    mean = spectrum.exponents.mean(axis=0)
    assert abs(mean[0] - 0.071) < 0.01
    assert abs(mean[1]) < 0.005
    assert abs(mean[2] + 5.39) < 0.05


def test_lorenz96_with_40_variables_largest_exponent():
    # one orbit's lambda_1 over 40 time units scatters by ~0.08; 16 orbits: s.e. ~0.02 (about 7 s)
    settings = SpectrumSettings(h=0.025, transient=5.0, duration=40.0, qr_every=5)
    rng = np.random.default_rng(2)
    x = torch.tensor(8.0 + rng.normal(0, 0.5, size=(16, 40)))
    forcing = torch.full((16, 1), 8.0, dtype=torch.float64)
    for _ in range(400):  # onto the attractor
        x = dp5_step(lorenz96_40, x, forcing, settings.h)
    spectrum = lyapunov_spectrum(lorenz96_40, x.numpy(), forcing.numpy(), settings)
    assert abs(spectrum.exponents[:, 0].mean() - 1.7) < 0.08
    np.testing.assert_allclose(spectrum.exponents.sum(axis=1), -40.0, atol=1e-3)  # trace -N


def test_label_fixed_point():
    settings = SpectrumSettings(h=0.02, transient=20.0, duration=25.0, qr_every=5)
    x0, _ = _canonical(LORENZ, settings, 2)
    p = np.array([[10.0, 10.0, 8 / 3], [10.0, 0.5, 8 / 3]])  # a stable focus C+-, the origin
    spectrum = lyapunov_spectrum(LORENZ.vector_field, x0, p, settings)
    assert spectrum.regimes() == ["fixed_point", "fixed_point"]


def test_label_periodic():
    settings = SpectrumSettings(h=0.05, transient=50.0, duration=200.0, qr_every=4)
    x0, _ = _canonical(ROSSLER, settings, 1)
    spectrum = lyapunov_spectrum(ROSSLER.vector_field, x0, np.array([[0.2, 0.2, 2.5]]), settings)  # period 1
    assert spectrum.regimes() == ["periodic"]
    assert spectrum.exponents[0, 1] < -spectrum.tolerance


def test_regime_and_kaplan_yorke_rules():
    exact = np.zeros(4)
    assert regime(np.array([0.3, 0.1, 0.0, -2.0]), exact, 0.02) == "hyperchaotic"
    assert regime(np.array([0.3, 0.1, 0.0, -2.0]), np.array([0.01, 0.06, 0, 0]), 0.02) == "chaotic"
    assert regime(np.array([0.01, -0.5]), exact[:2], 0.02) == "periodic"
    assert regime(np.array([-0.05, -0.5]), exact[:2], 0.02) == "fixed_point"
    assert regime(np.array([np.nan, np.nan]), exact[:2], 0.02) == "unbounded"
    assert kaplan_yorke_dimension(np.array([0.906, 0.0, -14.57])) == pytest.approx(2 + 0.906 / 14.57)
    assert kaplan_yorke_dimension(np.array([-0.1, -1.0])) == 0.0
    assert kaplan_yorke_dimension(np.array([0.5, 0.1])) == 2.0
    assert kaplan_yorke_dimension(np.array([-1e-4, -0.3]), tolerance=1e-3) == 1.0  # a limit cycle


def test_an_escaping_orbit_is_unbounded_and_leaves_the_others_alone():
    settings = SpectrumSettings(h=0.01, transient=0.0, duration=3.0, qr_every=5, blocks=3)
    spectrum = lyapunov_spectrum(
        lambda x, p: -p * x * x, np.array([[-1.0], [1.0]]), np.ones((2, 1)), settings, bound=1e6
    )
    # dx/dt = -x^2 from x = -1 blows up at t = 1; from x = 1 it decays like 1 / (1 + t)
    assert spectrum.regimes()[0] == "unbounded"
    assert 0.9 < spectrum.escape_time[0] < 1.2 and np.isnan(spectrum.escape_time[1])
    # log|dx(3)/dx(0)| / 3 = -2 log(4) / 3 for the decaying orbit
    assert spectrum.exponents[1, 0] == pytest.approx(-2 * np.log(4) / 3, abs=1e-6)


def test_written_card(tmp_path, monkeypatch):
    # a short integration: this checks the card's content, not the science
    monkeypatch.setitem(dynamics.SETTINGS, "lorenz63", SpectrumSettings(0.02, 2.0, 4.0, 5, blocks=4))
    paths = write_dynamics_cards(tmp_path, ["lorenz63"])
    assert [p.name for p in paths] == ["lorenz63.json", "lorenz63.md"]
    card = json.loads(paths[0].read_text())
    for split in ("id", "ood"):
        entry = card["splits"][split]
        assert entry["sha256"] == load_test_set("lorenz63", split).sha256
        assert len(entry["trials"]) == 30 and sum(entry["label_counts"].values()) == 30
        assert set(card["labels"][split]) == {str(i) for i in range(30)}
        trial = entry["trials"][0]
        assert len(trial["exponents"]) == 3 and trial["stiffness"]["radius_max"] > 0
    assert len(card["canonical"]["exponents"]) == 3 and card["literature"]["exponents"][0] == 0.906
    text = paths[1].read_text()
    assert "0.906" in text and "| id |" in text and "| ood |" in text
    assert render_card(load_card(paths[0])) == text  # the Markdown is the typed card's


COMMITTED = sorted((Path(__file__).resolve().parents[1] / "leaderboard" / "dynamics").glob("*.json"))


@pytest.mark.parametrize("path", COMMITTED, ids=lambda p: p.stem)
def test_committed_cards_read_back_as_written(path):
    card = load_card(path)
    assert card.to_json() == path.read_text()
    assert render_card(card) == path.with_suffix(".md").read_text()


def test_a_malformed_card_is_one_line_naming_the_file_and_the_fix(tmp_path):
    text = COMMITTED[0].read_text()
    path = tmp_path / "dynamics" / COMMITTED[0].name
    bad = json.loads(text)
    bad["splits"]["id"]["trials"][3]["label"] = "strange"
    for broken in (json.dumps(bad), text[:-40], json.dumps({**bad, "extra": 1})):
        with pytest.raises(CardError) as error:
            parse_card(broken, path)
        message = str(error.value)
        assert "\n" not in message and message.startswith(f"{path}: ")
        assert f"pidm-bench dynamics --system {path.stem} --out {tmp_path}" in message
    with pytest.raises(CardError, match="splits.id.trials.3.label"):
        parse_card(json.dumps(bad), path)
