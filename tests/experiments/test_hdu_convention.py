"""Paper 002's Fig. 13 reads with compression negative (issue 17): its 'valley' difference is the
one at the largest compression, where the stiffening load (eq. 4-5) differs most from the
constant one."""
import pytest

from hydroleg.ssp.experiments import RunContext, hdu as H

P = H._PAPER_VARIABLE_LOAD


def _as_metrics(peak, valley, key=""):
    m = {}
    for f, pk, vl in zip((1, 3, 5), peak, valley):
        m[f"sine{f}hz_peak_difference{key}_mm"], m[f"sine{f}hz_valley_difference{key}_mm"] = pk, vl
    return m


def test_trend_count_recognises_the_papers_figures_and_their_swap():
    pk = [P[f"sine{f}hz_peak_difference_mm"] for f in (1, 3, 5)]
    vl = [P[f"sine{f}hz_valley_difference_mm"] for f in (1, 3, 5)]
    assert H._sine_trend_matches(_as_metrics(pk, vl), "", "") == 4.0
    assert H._sine_trend_matches(_as_metrics(vl, pk), "", "") == 0.0


@pytest.fixture(scope="module")
def sines():
    m, s = {}, {}
    for f in (1, 3, 5):
        H._sine_cases(RunContext(), f, "", {"hdu.emulated_load": False}, "hdu.x_piston", 1e-3, "gauss-seidel", m, s)
    return m


def test_difference_is_largest_at_the_largest_compression(sines):
    """x_piston > 0 is compression; at 1 Hz (quasi-static) the extremes' differences are near the
    static roots of K0 x + M x^4 = F at 1500 N and 500 N."""
    big = sines["sine1hz_peak_difference_mm"]
    small = sines["sine1hz_valley_difference_mm"]
    assert big == pytest.approx(1.5 - H.static_displacement(1500.0) * 1e3, rel=0.1)
    assert small < 0.1 and big > 5 * small
    for f in (1, 3, 5):   # the compression-negative reading is the swap
        assert sines[f"sine{f}hz_peak_difference_compression_negative_mm"] == sines[f"sine{f}hz_valley_difference_mm"]


def test_only_the_compression_negative_reading_matches_the_paper(sines):
    assert H._sine_trend_matches(sines, "", "_compression_negative") == 4.0
    assert H._sine_trend_matches(sines, "", "") == 0.0
