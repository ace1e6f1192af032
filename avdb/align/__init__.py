"""A corpus-trained phone aligner and recognizer (speaker-dependent HMMs) for ``avdb synth``.

Stages: features (MFCC + Δ + ΔΔ) → per-phone 3-state left-to-right HMMs with diagonal GMM
emissions (scikit-learn), trained from the training split's own labels with Viterbi
re-estimation, plus a phone bigram → stored in the store → forced alignment (with text) or free
phone recognition (without) by avdb's own log-domain Viterbi over the composed phone graph.
"""
