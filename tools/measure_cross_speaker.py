"""Issue 23's HPRC cross-speaker measurement: one speaker's take synthesized from the other's units,
with the file's own phone labels, with generic labels from the sentence text, and from generic
recognition alone; FAP CC (Eq. 5, mean over captured FAPs) against the recorded take, and the
generic boundaries against the file's labels.

    python tools/measure_cross_speaker.py [../shared/data/real]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path


def main(real: Path) -> None:
    import numpy as np

    from avdb.align.generic import align_text, recognize
    from avdb.config import FAP_COLUMNS, replace
    from avdb.corpus.adapters.hprc import hprc_audio
    from avdb.corpus.audio import Audio
    from avdb.evaluate import boundaries
    from avdb.evaluate.metrics import cc, nanmean
    from avdb.importer import import_path
    from avdb.select.lockstep import select_batch
    from avdb.select.methods import AVDB, PAPER
    from avdb.store import init_store
    from avdb.store.corpus_ops import set_split
    from avdb.store.db import fetch_arrays
    from avdb.store.frames_io import phones_by_take
    from avdb.synthesis.synthesizer import Synthesizer
    from avdb.synthesis.targets import prepare_targets

    files = {"M01": real / "hprc" / "M01_B01_S01_R01_N.mat", "F01": real / "hprc-F01" / "F01_B01_S01_R01_N.mat"}
    text = "The birch canoe slid on the smooth planks."
    for target, source in (("F01", "M01"), ("M01", "F01")):
        store = init_store(Path(tempfile.mkdtemp()) / "h.duckdb")
        for p in files.values():
            import_path(store, p.parent, fmt="hprc")
        with store.begin() as conn:
            set_split(conn, files[source].stem, "train")
            set_split(conn, files[target].stem, "validation")
        with store.connect() as conn:
            tid = int(fetch_arrays(conn, "SELECT id FROM takes WHERE split = 'validation'")["id"][0])
            rec = fetch_arrays(conn, f"SELECT t_s, {', '.join(FAP_COLUMNS)} FROM fap_frames WHERE take_id = ? "
                               "ORDER BY frame", (tid,))
            truth = phones_by_take(conn, "t.id = ?", (tid,))[tid]
        x, sr = hprc_audio(files[target])
        import soxr

        samples = soxr.resample(np.asarray(x, np.float64), sr, 16000).astype(np.float32)
        wav = Audio(samples, 16000, sr)
        recorded = np.column_stack([rec[c] for c in FAP_COLUMNS])
        generic_t = align_text(samples, text)
        generic_r = recognize(samples, text=text)
        sets = {"file labels": truth, "generic, text": generic_t.phones, "generic, recognition": generic_r.phones}
        for sname, ph in sets.items():
            if sname != "file labels":
                e = boundaries.summary(boundaries.boundary_errors(ph, truth)[0])
                print(f"{target}: {sname} boundaries vs the file's: {e}")
        for mname, cfg in (("paper", PAPER), ("avdb", AVDB), ("avdb+mfcc_normalise", replace(AVDB, mfcc_normalise=1.0))):
            synth = Synthesizer(store, cfg, speaker="all")
            sel = synth.selector(None)
            row = []
            for sname, ph in sets.items():
                class Iv:
                    def __init__(self, p, a, b):
                        self.label, self.start_s, self.end_s = p, a, b
                targets, _ = prepare_targets(wav, [Iv(*t) for t in ph], basis=synth.basis, fps=cfg.fps)
                (res,) = select_batch(sel, [targets], [rec["t_s"]])
                row.append(f"{sname} {nanmean(cc(res.frames, recorded)):.4f}")
            print(f"{target} from {source}'s units, {mname}: " + "; ".join(row))
        print(f"{target}: recognized {generic_r.recognized!r}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[2] / "shared" / "data" / "real")
