"""Expert controllers of the thesis: formation keeping (Ch. 3) and the DES supervisor (Ch. 5)."""
