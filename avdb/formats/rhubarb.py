"""Rhubarb Lip Sync's mouth-cue files, byte for byte as Rhubarb's own exporters write them.

JSON::

    {
      "metadata": {
        "soundFile": "/abs/path.wav",
        "duration": 1.23
      },
      "mouthCues": [
        { "start": 0.00, "end": 0.05, "value": "X" },
        …
      ]
    }

TSV: one ``SECONDS<TAB>SHAPE`` line per cue start, then the end time with ``X``. Times have two
decimals (Rhubarb counts centiseconds).
"""

from __future__ import annotations

import json
from pathlib import Path

from avdb.config import ExportConfig
from avdb.outputs import write_text


def _t(cs: int) -> str:
    return f"{cs // 100}.{cs % 100:02d}"


def rhubarb_json(cues: list[tuple[int, int, str]], *, sound_file: str, duration_cs: int) -> str:
    lines = ["{", '  "metadata": {', f'    "soundFile": {json.dumps(sound_file, ensure_ascii=False)},',
             f'    "duration": {_t(duration_cs)}', "  },", '  "mouthCues": [']
    lines.append(",\n".join(f'    {{ "start": {_t(a)}, "end": {_t(b)}, "value": "{s}" }}' for a, b, s in cues))
    lines += ["  ]", "}"]
    return "\n".join(lines) + "\n"


def rhubarb_tsv(cues: list[tuple[int, int, str]], *, duration_cs: int) -> str:
    return "".join(f"{_t(a)}\t{s}\n" for a, _, s in cues) + f"{_t(duration_cs)}\tX\n"


def cues_of(anim, cfg: ExportConfig = ExportConfig()) -> list[tuple[int, int, str]]:
    from avdb.formats.channels import mouth_channels
    from avdb.retarget.mouth import mouth_cues

    ch = mouth_channels(anim, cfg)
    return mouth_cues(anim.phones, duration_s=anim.duration_s, times=anim.times, jaw_open=ch["jaw_open"],
                      protrusion=ch["protrusion"], cfg=cfg)


def write_rhubarb(path: str | Path, anim, *, cfg: ExportConfig = ExportConfig()) -> int:
    """Write ``.rhubarb.json`` or ``.rhubarb.tsv``; returns the number of cues."""
    cues = cues_of(anim, cfg)
    duration_cs = cues[-1][1] if cues else 0
    if str(path).lower().endswith(".tsv"):
        text = rhubarb_tsv(cues, duration_cs=duration_cs)
    else:
        sound = str(Path(anim.audio_path).resolve()) if anim.audio_path else ""
        text = rhubarb_json(cues, sound_file=sound, duration_cs=duration_cs)
    write_text(path, text, encoding="utf-8")
    return len(cues)
