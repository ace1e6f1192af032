"""Unit selection (DESIGN.md §5): SQL pre-filter, target/join costs, Viterbi, concatenation."""
