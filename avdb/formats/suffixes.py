"""The output formats a user can ask for by suffix, in words (no imports: the CLI's help reads it)."""

OUT_HELP = ("Output; its suffix picks the format: .fap, .csv, .json (FAPs), .arkit.csv (ARKit, Live Link Face), "
            ".rhubarb.json, .rhubarb.tsv (mouth cues), .visemes.json (Oculus), .glb (glTF face), .mp4 (video).")
FPS_HELP = "Frames per second of the output [default: 75; .arkit.csv 60, .mp4 30]."
