"""Per-phone parameters of the demo talker: duration, acoustics and lip/jaw articulation.

Acoustics: formant targets F1–F3 (Hz; diphthongs have an end target), voicing, frication band,
stop closure and burst. Articulation: jaw opening, lip rounding, spreading, closure and
labiodental contact on 0…1 scales, mapped to FAPs in ``visual.py``.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PhoneSpec:
    dur: float                              # mean duration, s
    formants: tuple[float, float, float]    # Hz (consonants: loci)
    formants_end: tuple[float, float, float] | None = None
    voiced: float = 1.0                     # voicing amplitude 0…1
    noise: float = 0.0                      # frication amplitude 0…1
    noise_hz: tuple[float, float] = (5000.0, 2000.0)   # centre, bandwidth
    stop: bool = False                      # closure then burst
    nasal: bool = False
    jaw: float = 0.3
    round: float = 0.0
    spread: float = 0.0
    close: float = 0.0                      # bilabial closure
    labiodental: float = 0.0
    dominance: float = 1.0


V = PhoneSpec
PHONES: dict[str, PhoneSpec] = {
    "iy": V(0.11, (280, 2250, 3000), jaw=0.15, spread=0.8),
    "ih": V(0.08, (400, 1950, 2550), jaw=0.25, spread=0.5),
    "eh": V(0.09, (540, 1800, 2500), jaw=0.45, spread=0.4),
    "ey": V(0.12, (480, 2000, 2600), (320, 2250, 2900), jaw=0.35, spread=0.6),
    "ae": V(0.12, (680, 1700, 2400), jaw=0.7, spread=0.3),
    "aa": V(0.12, (740, 1100, 2450), jaw=0.9),
    "ah": V(0.08, (640, 1200, 2400), jaw=0.6),
    "ao": V(0.12, (580, 850, 2400), jaw=0.65, round=0.6),
    "ow": V(0.12, (500, 900, 2350), (330, 800, 2250), jaw=0.45, round=0.8),
    "uh": V(0.08, (450, 1050, 2250), jaw=0.3, round=0.6),
    "uw": V(0.11, (310, 880, 2250), jaw=0.2, round=1.0),
    "er": V(0.11, (490, 1350, 1700), jaw=0.35, round=0.3),
    "ay": V(0.14, (720, 1150, 2450), (330, 2100, 2800), jaw=0.8, spread=0.3),
    "aw": V(0.14, (720, 1150, 2450), (350, 850, 2250), jaw=0.8, round=0.5),
    "oy": V(0.14, (560, 850, 2400), (330, 2050, 2700), jaw=0.55, round=0.7),
    "p": V(0.08, (300, 900, 2300), voiced=0.0, noise=0.5, noise_hz=(900, 1500), stop=True, jaw=0.1, close=1.0, dominance=3.0),
    "b": V(0.07, (300, 900, 2300), voiced=0.3, noise=0.4, noise_hz=(900, 1500), stop=True, jaw=0.1, close=1.0, dominance=3.0),
    "m": V(0.07, (280, 1000, 2300), nasal=True, jaw=0.1, close=1.0, dominance=3.0),
    "f": V(0.09, (350, 1100, 2400), voiced=0.0, noise=0.25, noise_hz=(5000, 5000), jaw=0.15, labiodental=1.0, dominance=2.5),
    "v": V(0.07, (350, 1100, 2400), voiced=0.6, noise=0.2, noise_hz=(5000, 5000), jaw=0.15, labiodental=1.0, dominance=2.5),
    "th": V(0.09, (350, 1400, 2600), voiced=0.0, noise=0.2, noise_hz=(6000, 4000), jaw=0.2, dominance=1.5),
    "dh": V(0.05, (350, 1400, 2600), voiced=0.6, noise=0.15, noise_hz=(6000, 4000), jaw=0.2, dominance=1.2),
    "t": V(0.07, (350, 1800, 2700), voiced=0.0, noise=0.6, noise_hz=(4500, 2000), stop=True, jaw=0.2, spread=0.2),
    "d": V(0.06, (350, 1800, 2700), voiced=0.3, noise=0.45, noise_hz=(4500, 2000), stop=True, jaw=0.2, spread=0.2),
    "n": V(0.06, (300, 1700, 2600), nasal=True, jaw=0.2),
    "s": V(0.10, (350, 1700, 2700), voiced=0.0, noise=0.7, noise_hz=(6500, 1800), jaw=0.1, spread=0.5, dominance=1.8),
    "z": V(0.08, (350, 1700, 2700), voiced=0.5, noise=0.5, noise_hz=(6500, 1800), jaw=0.1, spread=0.5, dominance=1.8),
    "l": V(0.06, (380, 1250, 2800), jaw=0.25),
    "sh": V(0.10, (350, 1900, 2500), voiced=0.0, noise=0.7, noise_hz=(3200, 1500), jaw=0.15, round=0.7, dominance=2.0),
    "zh": V(0.08, (350, 1900, 2500), voiced=0.5, noise=0.5, noise_hz=(3200, 1500), jaw=0.15, round=0.7, dominance=2.0),
    "ch": V(0.10, (350, 1900, 2500), voiced=0.0, noise=0.7, noise_hz=(3400, 1500), stop=True, jaw=0.15, round=0.6, dominance=2.0),
    "jh": V(0.08, (350, 1900, 2500), voiced=0.4, noise=0.5, noise_hz=(3400, 1500), stop=True, jaw=0.15, round=0.6, dominance=2.0),
    "r": V(0.06, (420, 1250, 1600), jaw=0.2, round=0.5, dominance=1.3),
    "y": V(0.05, (270, 2150, 3000), jaw=0.15, spread=0.5),
    "w": V(0.05, (300, 700, 2200), jaw=0.15, round=1.0, dominance=2.0),
    "k": V(0.08, (330, 2000, 2600), voiced=0.0, noise=0.55, noise_hz=(2500, 1200), stop=True, jaw=0.3),
    "g": V(0.06, (330, 2000, 2600), voiced=0.3, noise=0.45, noise_hz=(2500, 1200), stop=True, jaw=0.3),
    "ng": V(0.07, (300, 2000, 2600), nasal=True, jaw=0.3),
    "hh": V(0.06, (600, 1500, 2500), voiced=0.0, noise=0.3, noise_hz=(0, 0), jaw=0.4, dominance=0.3),
    "sil": V(0.25, (500, 1500, 2500), voiced=0.0, jaw=0.0, dominance=0.6),
}
