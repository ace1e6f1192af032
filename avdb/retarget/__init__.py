"""Retargeting: pure functions from a FAP stream (and its phones) to the animation vocabularies
tools read: ARKit blendshape weights, Rhubarb mouth cues and Oculus visemes (DESIGN.md §10)."""
