"""The streaming measurements: a split streamed against offline synthesis of the same audio."""

from __future__ import annotations

from avdb.live.measure import split_quality


def test_a_split_streamed_with_a_long_look_ahead_scores_as_offline(live_store, live_model):
    res = split_quality(live_store, live_model, lookaheads=(40, 300), aligner="corpus", paced=False)
    assert res["front_end"] == "corpus" and res["takes"] >= 2
    off = res["offline"]
    assert off["true"]["cc"] >= off["recognized"]["cc"] - 0.05      # true labels: the ceiling, about
    short, long_ = res["streamed"]
    assert long_["cc"] >= off["recognized"]["cc"] - 0.05             # 300 ms look-ahead: as good as offline
    assert short["cc"] <= long_["cc"] + 0.02                         # 40 ms sees less and does no better


def test_the_sweep_command_keeps_its_table_in_the_store_for_the_report(live_store, capsys, tmp_path):
    import json
    import shutil

    from avdb.live.measure import main
    from avdb.store import open_store
    from avdb.store.live_io import stored_sweep

    live_store.close()                            # a copy: the shared live store stays without a sweep
    db = shutil.copy(live_store.path, tmp_path / "live.duckdb")
    main(["sweep", "--db", str(db), "--lookaheads", "100", "--no-paced"])
    printed = json.loads(capsys.readouterr().out)
    mine = open_store(db)
    with mine.connect() as conn:
        kept = stored_sweep(conn)
    mine.close()
    assert kept == printed and [r["lookahead_ms"] for r in kept["streamed"]] == [100]
    assert kept["streamed"][0]["cc"] >= kept["offline"]["recognized"]["cc"] - 0.05
