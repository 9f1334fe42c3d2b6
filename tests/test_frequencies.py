import math
import subprocess
import sys

import pytest

from app.engine import fault_frequencies
from app.scenario import lookup_bearing


def agrees(computed: float, published: float, digits: int = 4) -> bool:
    """Agreement within one unit of the ``digits``-th significant digit of ``published``.

    Published tables round, and the CWRU ones were computed from inch values, so one unit in the
    last digit is what they support.
    """
    unit = 10.0 ** (math.floor(math.log10(abs(published))) - digits + 1)
    return abs(computed - published) <= unit


@pytest.mark.parametrize(
    "designation, expected",
    [
        ("paper", {"bpfo": 3.5913, "bpfi": 5.4087, "bsf": 2.3751, "ftf": 0.3990}),
        ("6205", {"bpfo": 3.5848, "bpfi": 5.4152, "bsf": 2.3567, "edf": 4.7135, "ftf": 0.39828}),
        ("6203", {"bpfo": 3.0530, "bpfi": 4.9469, "edf": 3.9874, "ftf": 0.3817}),
    ],
)
def test_catalog_orders_match_published_values(designation, expected):
    b = lookup_bearing(designation)
    orders = fault_frequencies(b.n_balls, b.ball_diameter, b.pitch_diameter, 1.0, b.contact_angle_deg)
    for name, value in expected.items():
        assert agrees(getattr(orders, name), value), name


def test_mfpt_orders_match_the_published_values():
    b = lookup_bearing("mfpt")
    orders = fault_frequencies(b.n_balls, b.ball_diameter, b.pitch_diameter, 1.0)
    # MFPT publishes 4 significant digits, except 3 for the FTF.
    for name, value in {"bpfo": 3.245, "bpfi": 4.755, "bsf": 2.555}.items():
        assert agrees(getattr(orders, name), value), name
    assert agrees(orders.ftf, 0.406, digits=3)


def test_frequencies_scale_with_speed_and_contact_angle_lowers_bpfi():
    f10 = fault_frequencies(9, 0.00794, 0.03932, 10.0)
    f30 = fault_frequencies(9, 0.00794, 0.03932, 30.0)
    assert f30.bpfo == pytest.approx(3 * f10.bpfo)
    tilted = fault_frequencies(9, 0.00794, 0.03932, 10.0, contact_angle_deg=15)
    assert tilted.bpfi < f10.bpfi and tilted.bpfo > f10.bpfo
    assert tilted.bpfo + tilted.bpfi == pytest.approx(9 * 10.0)


def test_cli_frequencies_prints_the_table_and_json():
    out = subprocess.run([sys.executable, "-m", "app.cli", "frequencies", "--bearing", "6205",
                          "--speed-hz", "29.95"], capture_output=True, text=True, check=True).stdout
    bpfo_line = next(line for line in out.splitlines() if line.startswith("BPFO"))
    assert float(bpfo_line.split()[1]) == pytest.approx(3.584775 * 29.95, rel=1e-5)
    bad = subprocess.run([sys.executable, "-m", "app.cli", "frequencies", "--bearing", "nope",
                          "--speed-hz", "10"], capture_output=True, text=True)
    assert bad.returncode == 2
    assert "unknown bearing designation 'nope'" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
