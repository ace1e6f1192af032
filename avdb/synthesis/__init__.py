"""The synthesis use case (DESIGN.md §1): read the inputs, choose their labels (a file or an
aligner), build the :class:`~avdb.synthesis.synthesizer.Synthesizer` over the store, synthesize one
recording, a batch or a split, and write the outputs.

``avdb/select`` is the algorithm on arrays; this package is what a command does with it:
- ``synthesizer.py``  the warm selectors of one store (cache folder), split and file synthesis
- ``targets.py``      targets of an utterance and the output frame grid (one preparation)
- ``labels.py``       a TextGrid's phone tier as input labels, checked against the corpus
- ``batch.py``        folders and manifests, in-process, local workers or Dask
- ``output.py``       a synthesized recording written in the format its suffix names
- ``command.py``      ``avdb synth``'s three modes
"""
