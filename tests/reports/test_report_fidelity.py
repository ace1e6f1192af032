"""The report shows the perceptual measures of the run and of every baseline (phone_window included)."""

from __future__ import annotations

from avdb.reports.render import render_report


def test_index_shows_perceptual_measures_and_phone_window(built_store, tmp_path):
    from avdb.evaluate.run import evaluate_run

    store, _ = built_store
    res = evaluate_run(store, "paper")
    p = res["splits"]["test"]["perceptual"]
    assert set(p) >= {"bilabial_closure", "lag_frames"} and -5 <= p["lag_frames"] <= 5
    assert "phone_window" in res["baselines"] and "perceptual" in res["baselines"]["phone_window"]["test"]
    html = render_report(store, tmp_path / "rep", run="paper").read_text(encoding="utf-8")
    section = html.split("Lips as animators judge them")[1].split("</table>")[0]
    assert "phone_window" in section and "closure test" in section
    c = res["splits"]["test"]["perceptual"]["bilabial_closure"]
    assert c is None or f"{100 * c:.1f} %" in section


def test_index_defines_and_shows_every_issue_25_measure(built_store, tmp_path):
    """Labiodental contact, rounding, interpenetration, silence motion and jitter: one line of
    definition each, and the run's figure in the table."""
    from avdb.evaluate.perceptual import DEFINITIONS
    from avdb.evaluate.run import evaluate_run

    store, _ = built_store
    res = evaluate_run(store, "paper")
    html = render_report(store, tmp_path / "rep", run="paper").read_text(encoding="utf-8")
    section = html.split("Lips as animators judge them")[1].split("</table>")[0]
    for k in ("labiodental_contact", "rounding", "interpenetration", "silence_stillness", "jitter"):
        assert f"<em>{k}</em>" in section and DEFINITIONS[k].split()[0] in section
    p = res["splits"]["test"]["perceptual"]
    assert "interpen. test" in section and f"{100 * p['interpenetration']:.1f} %" in section
    assert f"{p['jitter']:.2f}×" in section
