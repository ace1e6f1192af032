"""Does seeding the flat start with the generic front end help? (issue 30, the last Build item)

For each case, self-labelling's boundaries against the case's own reference labels (the one rule
of ``avdb/evaluate/boundaries.py``: within 20 / 50 ms, mean error) for
  flat     — today's flat start (uniform segmentation inside the speech span),
  seeded   — the flat start segmented by the generic front end's alignment (SelfLabelConfig.seed),
  generic  — the generic front end alone (``--aligner generic``; scored even where it would refuse).

Cases:
  real — shared real speech with reference phone labels (../shared/data/real, ../shared/data/voices):
         HPRC M01 and F01 (one sentence each), MOCHA fsew0_001, XRMB jw11_tp005 (repeated "sa"), and
         mfa_michael (its reference: the Montreal Forced Aligner's phones); each talker alone (a
         one-take session) and all of them as one session ("real-pooled", five talkers);
  flite — flite's voices (slt: statistical parametric, rms: another, kal16: diphone concatenation)
         speaking 40 Harvard sentences, a session per voice, against the segment times flite reports
         (``-psdur``): voices the generic front end follows, with many takes and exact reference times;
  demo — the generated demo talker (DemoConfig(seed, speaking_rate)), every take, vs the generator's
         TextGrids.

    PYTHONPATH=. python tools/measure_seed.py real
    PYTHONPATH=. python tools/measure_seed.py flite [--voices slt,rms,kal16] [--takes 40]
    PYTHONPATH=. python tools/measure_seed.py demo [--seed 0] [--rate 1.0] [--work DIR]
    … [--json OUT.json]

Nothing is written to a store; the demo corpus goes to --work (default a temporary folder).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = next((p for p in (ROOT.parent / "shared", ROOT.parents[1] / "shared", Path("/work/shared"))
               if (p / "data" / "real").is_dir()), ROOT.parent / "shared")
REAL = SHARED / "data" / "real"
VOICES = SHARED / "data" / "voices"
LEXICON = {"sa": [["S", "AA1"]], "aligner": [["AH0", "L", "AY1", "N", "ER0"]]}
TEXTS = {"fsew0_001": "This was easy for us.", "jw11_tp005": " ".join(["sa"] * 9),
         "mfa_michael": "montreal forced aligner"}


HARVARD = [
    "The birch canoe slid on the smooth planks.", "Glue the sheet to the dark blue background.",
    "It's easy to tell the depth of a well.", "These days a chicken leg is a rare dish.",
    "Rice is often served in round bowls.", "The juice of lemons makes fine punch.",
    "The box was thrown beside the parked truck.", "The hogs were fed chopped corn and garbage.",
    "Four hours of steady work faced us.", "A large size in stockings is hard to sell.",
    "The boy was there when the sun rose.", "A rod is used to catch pink salmon.",
    "The source of the huge river is the clear spring.", "Kick the ball straight and follow through.",
    "Help the woman get back to her feet.", "A pot of tea helps to pass the evening.",
    "Smoky fires lack flame and heat.", "The soft cushion broke the man's fall.",
    "The salt breeze came across from the sea.", "The girl at the booth sold fifty bonds.",
    "The small pup gnawed a hole in the sock.", "The fish twisted and turned on the bent hook.",
    "Press the pants and sew a button on the vest.", "The swan dive was far short of perfect.",
    "The beauty of the view stunned the young boy.", "Two blue fish swam in the tank.",
    "Her purse was full of useless trash.", "The colt reared and threw the tall rider.",
    "It snowed, rained, and hailed the same morning.", "Read verse out loud for pleasure.",
    "Hoist the load to your left shoulder.", "Take the winding path to reach the lake.",
    "Note closely the size of the gas tank.", "Wipe the grease off his dirty face.",
    "Mend the coat before you go out.", "The wrist was badly strained and hung limp.",
    "The stray cat gave birth to kittens.", "The young girl gave no clear response.",
    "The meal was cooked before the bell rang.", "What joy there is in living.",
]


def flite_session(voice: str, n_takes: int, work: Path):
    """A session of flite's ``voice`` speaking the first ``n_takes`` HARVARD sentences (0.3 s of room
    noise at -60 dB before and after), with flite's own segment times as the reference."""
    import subprocess

    from avdb.corpus.audio import Audio, read_wav

    rng = np.random.default_rng(30)
    base = real_takes()[0][0]
    takes, refs = [], {}
    for i, text in enumerate(HARVARD[:n_takes]):
        wav = work / f"flite-{voice}-{i:02d}.wav"
        r = subprocess.run(["flite", "-voice", voice, "-psdur", "-t", text, "-o", str(wav)], check=True,
                           capture_output=True, text=True)
        pad = 0.3
        ref, t0 = [], pad
        for tok in r.stdout.split():
            p, end = tok.rsplit(":", 1)
            ref.append(("sil" if p == "pau" else p, t0, pad + float(end)))
            t0 = pad + float(end)
        x = read_wav(wav).samples
        n = int(pad * 16000)
        y = np.r_[np.zeros(n), x, np.zeros(n)].astype(np.float32) + rng.normal(0, 1e-3, 2 * n + len(x)).astype(np.float32)
        ref.append(("sil", t0, len(y) / 16000))
        name = f"{voice}_{i:02d}"
        takes.append(dataclasses.replace(base, name=name, audio=Audio(y, 16000, 16000), audio_path=str(wav), text=text))
        refs[name] = (ref, "")
    return session_of(takes, f"flite-{voice}"), refs


def real_takes():
    """[(take with no phones and its text, reference phones [(label, a, b)], reference phone map)]."""
    from avdb.config import ImportConfig
    from avdb.corpus.adapters.hprc import load_hprc
    from avdb.corpus.adapters.mocha import load_mocha
    from avdb.corpus.adapters.xrmb import load_xrmb
    from avdb.corpus.audio import read_wav
    from avdb.corpus.labels import read_lab, read_textgrid

    cfg = ImportConfig()
    out = []
    for f in (REAL / "hprc" / "M01_B01_S01_R01_N.mat", REAL / "hprc-F01" / "F01_B01_S01_R01_N.mat"):
        t = load_hprc([f], cfg).takes[0]
        out.append((t, [(iv.label, iv.start_s, iv.end_s) for iv in t.phones], ""))
    for load, f, fmt in ((load_mocha, REAL / "mocha" / "fsew0_001.ema", "mocha"),
                         (load_xrmb, REAL / "xrmb" / "jw11_tp005.txy", "xrmb")):
        t = dataclasses.replace(load([f], cfg).takes[0], text=TEXTS[f.stem])
        ref = [(iv.label, iv.start_s, iv.end_s) for iv in read_lab(f.with_suffix(".lab")).tier("phones")]
        out.append((t, ref, fmt))
    wav = VOICES / "mfa_michael.wav"
    tg = read_textgrid(VOICES / "mfa_michael.mfa.TextGrid")
    t = dataclasses.replace(out[0][0], name="mfa_michael", audio=read_wav(wav), audio_path=str(wav),
                            text=TEXTS["mfa_michael"])
    out.append((t, [(iv.label, iv.start_s, iv.end_s) for iv in tg.tier("phones")], ""))
    return [(dataclasses.replace(t, phones=[], words=[], label_source="aligned"), ref, fmt) for t, ref, fmt in out]


def session_of(takes, name: str):
    """A SessionData of ``takes`` (markers are not used by labelling) and its alignment plan."""
    from avdb.align.lexicon import Lexicon, transcribe
    from avdb.align.selflabel import AlignPlan
    from avdb.config import ImportConfig
    from avdb.corpus.adapters.hprc import load_hprc
    from avdb.corpus.session import SessionData

    spec = load_hprc([REAL / "hprc" / "M01_B01_S01_R01_N.mat"], ImportConfig()).spec
    spec = dataclasses.replace(spec, name=name)
    data = SessionData(spec, list(takes), name)
    transcripts = transcribe({t.name: t.text for t in takes}, Lexicon(dict(LEXICON)), tsv_path="(texts)",
                             lexicon_path="(lexicon)")
    return AlignPlan(data, tuple(transcripts), (), transcripts, ())


def label(plan, method: str):
    """{take: phones [(label, a, b)]} by ``method``, and seconds."""
    from avdb.align.seed import align_generic
    from avdb.align.selflabel import label_session, takes_to_align
    from avdb.config import SelfLabelConfig

    t0 = time.perf_counter()
    if method == "generic":
        out, refused = {}, []
        for t in takes_to_align(plan):
            g = align_generic(t, plan.transcripts)
            out[t.name] = list(g.phones)
            if not g.confidence.ok:
                refused.append(t.name)
        return out, time.perf_counter() - t0, refused
    from avdb.errors import InputError

    cfg = SelfLabelConfig(seed={"seeded": "generic"}.get(method, method))
    try:
        data, _ = label_session(plan, cfg=cfg)
    except InputError as exc:           # the coverage check refused takes: score them all the same
        if "does not cover" not in str(exc):
            raise
        refused = [w.split(" (")[0] for w in str(exc).split(": ", 2)[-1].split("; ")]
        data, _ = label_session(plan, cfg=dataclasses.replace(cfg, coverage_refuse=1.01))
        out = {t.name: [(iv.label, iv.start_s, iv.end_s) for iv in t.phones] for t in data.takes}
        return out, time.perf_counter() - t0, ["coverage refuses " + ", ".join(refused)]
    out = {t.name: [(iv.label, iv.start_s, iv.end_s) for iv in t.phones] for t in data.takes}
    return out, time.perf_counter() - t0, []


def score(labels: dict, refs: dict) -> dict:
    from avdb.evaluate.boundaries import boundary_errors, summary

    errs = [boundary_errors(labels[k], ref, reference_map=fmt)[0] for k, (ref, fmt) in refs.items() if k in labels]
    return summary(np.concatenate(errs)) if errs else summary(np.zeros(0))


METHODS = ("flat", "seeded", "auto", "generic")


def run_cases(cases: list[tuple[str, object, dict]]) -> list[dict]:
    rows = []
    for case, plan, refs in cases:
        for method in METHODS:
            try:
                labels, secs, refused = label(plan, method)
                s = score(labels, refs)
            except Exception as exc:        # a refusal is a result too
                rows.append({"case": case, "method": method, "error": f"{type(exc).__name__}: {exc}"[:300]})
                print(f"{case:14s} {method:8s} failed: {rows[-1]['error']}", flush=True)
                continue
            rows.append({"case": case, "method": method, **s, "seconds": round(secs, 2),
                         "generic_refuses": refused})
            print(f"{case:14s} {method:8s} n={s['boundaries']:5d} within 20 ms {100 * s['within_20ms']:5.1f} % "
                  f"50 ms {100 * s['within_50ms']:5.1f} % mean {s['mean_ms']:6.1f} ms  ({secs:.1f} s)"
                  + (f"  ({refused[0][:80]})" if refused and refused[0].startswith("coverage") else
                     f"  generic would refuse {len(refused)} takes" if refused else ""), flush=True)
    return rows


def real_cases():
    takes = real_takes()
    cases = []
    for t, ref, fmt in takes:
        cases.append((t.name.split("_")[0], session_of([t], t.name), {t.name: (ref, fmt)}))
    cases.append(("real-pooled", session_of([t for t, _, _ in takes], "pooled"),
                  {t.name: (ref, fmt) for t, ref, fmt in takes}))
    return cases


def demo_cases(seed: int, rate: float, work: Path):
    from avdb.align.selflabel import plan_alignment
    from avdb.corpus.demo import DemoConfig, generate_corpus
    from avdb.corpus.labels import read_textgrid
    from avdb.corpus.session import load_session

    cfg = DemoConfig(seed=seed, speaking_rate=rate)
    root = work / f"demo-s{seed}-r{rate:g}"
    folder = root / cfg.session
    if not folder.is_dir():
        generate_corpus(root, cfg)
    data = load_session(folder, require_labels=False)
    refs = {t.name: ([(iv.label, iv.start_s, iv.end_s) for iv in t.phones], "") for t in data.takes}
    bare = dataclasses.replace(data, takes=[dataclasses.replace(t, phones=[], words=[]) for t in data.takes])
    assert all(read_textgrid(folder / f"{k}.TextGrid") for k in list(refs)[:1])
    return [(f"demo s{seed} r{rate:g}", plan_alignment(bare), refs)]


def main(argv: list[str]) -> None:
    def opt(name: str, default: str) -> str:
        return argv[argv.index(name) + 1] if name in argv else default

    which = argv[0] if argv else "real"
    if which == "real":
        cases = real_cases()
    elif which == "flite":
        work = Path(opt("--work", tempfile.mkdtemp(prefix="avdb-seed-")))
        work.mkdir(parents=True, exist_ok=True)
        cases = []
        for v in opt("--voices", "slt,rms,kal16").split(","):
            plan, refs = flite_session(v, int(opt("--takes", "40")), work)
            cases.append((f"flite {v}", plan, refs))
    else:
        work = Path(opt("--work", tempfile.mkdtemp(prefix="avdb-seed-")))
        cases = demo_cases(int(opt("--seed", "0")), float(opt("--rate", "1.0")), work)
    rows = run_cases(cases)
    if "--json" in argv:
        Path(opt("--json", "")).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main(sys.argv[1:])
