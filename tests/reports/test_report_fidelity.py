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
